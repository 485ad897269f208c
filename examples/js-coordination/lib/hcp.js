// HCP, the help-based cooperation protocol (SPEC.md chapter 13, R1301-R1350): the module tables
// of R1310-R1314 and what their names mean.  Messages name objects by key (R1825).
'use strict';

const { mutant } = require('./mutant');
const { dist } = require('./coord');
const W = require('./world');
const { row } = require('./ccp');

const { keyStr, BadInput, integer } = W;

const SEARCH = [
  row('SEARCHING', 'object_found', 'SEARCHING', 'is_sweeping', 'record_found'),
  row('SEARCHING', 'search_complete', 'DONE'),
];
const MOTION = [
  row('SWEEPING', 'object_found', 'DECISION', null, 'suspend_sweep', 'object_found'),
  row('SWEEPING', 'offer_sent', 'PAUSED', null, 'pause', 'offer'),
  row('SWEEPING', 'search_complete', 'DECISION', null, null, 'search_complete'),
  row('RETURNING', 'offer_sent', 'PAUSED', null, 'pause', 'offer'),
  row('RETURNING', 'reach_resume_point', 'SWEEPING', null, 'resume_sweep'),
  row('DECISION', 'next_object', 'HELPING', 'may_take_own_object', 'take_own_object', 'next_object'),
  row('DECISION', 'back_off', 'BACKOFF', 'is_backing_off', null, 'back_off'),
  row('DECISION', 'resume_search', 'RETURNING', 'sweep_unfinished', null, 'resume_search'),
  row('DECISION', 'search_finished', 'IDLE', 'sweep_finished', null, 'search_finished'),
  row('HELPING', 'dismissed', 'DECISION', null, 'leave', 'dismissed'),
  row('HELPING', 'reach', 'WAITING', null, 'join', 'reach'),
  row('WAITING', 'dismissed', 'DECISION', null, 'leave', 'dismissed'),
  row('WAITING', 'enough_agents', 'MOVING', null, 'lift', 'enough_agents'),
  row('MOVING', 'arrive', 'DECISION', null, 'release', 'arrive'),
  row('PAUSED', 'accepted', 'HELPING', null, 'take_partner_object', 'accepted'),
  row('PAUSED', 'released', 'DECISION', null, null, 'released'),
  row('BACKOFF', 'offer_sent', 'PAUSED', null, 'pause', 'offer'),
  row('BACKOFF', 'backoff_over', 'DECISION', null, null, 'backoff_over'),
  row('IDLE', 'offer_sent', 'PAUSED', null, 'pause', 'offer'),
  row('IDLE', 'task_done', 'FINISH', null, 'finish', 'task_done'),
];
const COMM = [
  row('LISTENING', 'delivery_made', 'LISTENING', null, 'broadcast_delivered'),
  row('LISTENING', 'search_complete', 'LISTENING', 'search_unannounced', 'broadcast_search_done'),
  row('LISTENING', 'stale_offer', 'LISTENING', null, 'release_stale_offers'),
  row('LISTENING', 'task_done', 'DONE'),
  row('LISTENING', 'request_due', 'REQUESTING', null, 'broadcast_request'),
  row('LISTENING', 'offer_due', 'OFFERING', 'is_free', 'send_offer'),
  row('OFFERING', 'stale_offer', 'OFFERING', null, 'release_stale_offers'),
  row('OFFERING', 'accepted', 'PARTNER', null, 'become_partner'),
  row('OFFERING', 'released', 'LISTENING', null, 'drop_request'),
  row('PARTNER', 'stale_offer', 'PARTNER', null, 'release_stale_offers'),
  row('PARTNER', 'dismissed', 'LISTENING', null, 'quit_group'),
  row('PARTNER', 'job_over', 'LISTENING'),
  row('REQUESTING', 'job_over', 'LISTENING'),
  row('REQUESTING', 'outranked', 'LISTENING', 'is_short', 'abandon_request'),
  row('REQUESTING', 'timed_out', 'LISTENING', 'is_short', 'abandon_request'),
  row('REQUESTING', 'window_closed', 'REQUESTING', null, 'select_partners'),
  row('REQUESTING', 'late_offer', 'REQUESTING', null, 'take_late_offers'),
  row('REQUESTING', 'group_complete', 'GROUPED', null, 'close_request'),
  row('GROUPED', 'stale_offer', 'GROUPED', null, 'release_stale_offers'),
  row('GROUPED', 'job_over', 'LISTENING'),
];

const FREE_MOTION = ['SWEEPING', 'RETURNING', 'IDLE', 'BACKOFF']; // R1322
const stampLess = (a, b) => a[0] < b[0] || (a[0] === b[0] && a[1] < b[1]);

/** R1331: a stamp is outranked when a held request has a smaller one. */
function outranked(own, a) {
  // Equivalent mutant hcp-outranked-by-equal-stamp (mutants.json): a held request is another
  // agent's (a help is broadcast to the others only, R501), so its stamp's second part, the
  // requester's id (R1321), never equals the own id: no held stamp equals the own stamp.
  const eq = mutant('hcp-outranked-by-equal-stamp');
  for (const [stamp] of a.held.values()) if (stampLess(stamp, own) || (eq && stamp[0] === own[0] && stamp[1] === own[1])) return true;
  return false;
}

/** R1340: the task is done once every found count is known and that many deliveries were counted. */
function taskDone(a, env) {
  if (a.foundCounts.size !== env.n && !mutant('hcp-task-done-partial-counts')) return false;
  let total = 0;
  for (const c of a.foundCounts.values()) total += c;
  if (mutant('hcp-no-objects-never-done') && total === 0) return false;
  return a.deliveredCount === total;
}

/** R1323: a release names the attempt of the offer it answers (the mutant: the requester's open one). */
const RELEASE_CURRENT = mutant('hcp-release-current-attempt');
const releaseAttempt = (a, attempt) => (RELEASE_CURRENT && a.request ? a.request.attempt : attempt);

function backingOff(a, env) {
  if (a.queue.length === 0) return false;
  if (a.scheme === 'priority') return !mutant('hcp-priority-no-backoff') && outranked([a.queue[0][0], a.id], a);
  if (a.scheme === 'timeout') return a.backoffUntil !== null && (mutant('hcp-backoff-until-inclusive') ? env.step <= a.backoffUntil : env.step < a.backoffUntil);
  if (mutant('hcp-none-backs-off')) return outranked([a.queue[0][0], a.id], a);
  return false;
}

/** R1323: the answer at the head of the queue, checked against the offer or partnership it answers. */
function answer(a, kind) {
  let want = null;
  if (a.offer !== null) want = a.offer;
  else if (a.job && a.job.kind === 'partner') want = [a.job.requester, a.job.attempt];
  if (a.answers.length === 0) return false;
  const [sender, got, attempt] = a.answers[0];
  if (want === null || want[0] !== sender || (want[1] !== attempt && !RELEASE_CURRENT)) throw new Error(`agent ${a.id}: ${got} from ${sender} attempt ${attempt} matches nothing`);
  return got === kind;
}

function releaseStale(a, env) {
  for (const [sender, attempt] of a.offersIn) env.send(a, 'release', { attempt: releaseAttempt(a, attempt) }, [sender]);
  a.offersIn = [];
}

const EVENTS = {
  search: {
    object_found: (a) => a.sensed.length > 0,
    search_complete: (a) => a.waypoint >= a.path.length,
  },
  motion: {
    object_found: (a) => a.queue.length > 0,
    offer_sent: (a) => a.modules.comm === 'OFFERING',
    search_complete: (a) => a.modules.search === 'DONE',
    reach_resume_point: (a) => a.pos[0] === a.resume[0] && a.pos[1] === a.resume[1],
    next_object: () => true,
    back_off: () => true,
    resume_search: () => true,
    search_finished: () => true,
    dismissed: (a) => a.job === null,
    reach: (a) => a.pos[0] === a.target[0] && a.pos[1] === a.target[1],
    enough_agents: (a, env) => env.canLift(a, a.target),
    arrive: (a) => a.pos[0] === a.target[2] && a.pos[1] === a.target[3],
    accepted: (a) => a.job !== null && a.job.kind === 'partner',
    released: (a) => a.modules.comm !== 'OFFERING' && a.job === null,
    backoff_over: (a, env) => !backingOff(a, env),
    task_done: (a, env) => taskDone(a, env),
  },
  comm: {
    delivery_made: (a) => a.unreported.length > 0,
    search_complete: (a) => a.modules.search === 'DONE',
    stale_offer: (a) => a.offersIn.length > 0 && (!mutant('hcp-stale-released-only-listening') || a.modules.comm === 'LISTENING'),
    task_done: (a) => a.modules.motion === 'FINISH',
    request_due: (a) => a.job !== null && a.job.kind === 'own' && a.request === null && a.job.key[4] > (mutant('hcp-request-for-single') ? 0 : 1),
    offer_due: (a) => a.held.size > 0,
    accepted: (a) => answer(a, 'accept'),
    released: (a) => answer(a, 'release'),
    dismissed: (a) => answer(a, 'release'),
    job_over: (a) => (a.modules.comm === 'GROUPED' || a.modules.comm === 'REQUESTING' ? a.request === null : a.job === null || a.job.kind !== 'partner'),
    outranked: (a) => a.scheme === 'priority' && !mutant('hcp-priority-never-abandons') && outranked(a.request.stamp, a),
    timed_out: (a, env) => a.scheme === 'timeout' && (mutant('hcp-timeout-strict') ? env.step > a.request.sent + a.timeout : env.step >= a.request.sent + a.timeout),
    window_closed: (a, env) => !a.request.windowDone && env.step >= a.request.windowEnd,
    late_offer: (a) => a.request.windowDone && a.offersIn.length > 0,
    group_complete: (a) => a.request.windowDone && a.request.partners.length === a.request.need,
  },
};

const GUARDS = {
  is_sweeping: (a) => a.modules.motion === 'SWEEPING',
  may_take_own_object: (a, env) => a.queue.length > 0 && !backingOff(a, env),
  is_backing_off: (a, env) => a.queue.length > 0 && backingOff(a, env),
  sweep_unfinished: (a) => a.queue.length === 0 && a.waypoint < a.path.length,
  sweep_finished: (a) => a.queue.length === 0 && a.waypoint >= a.path.length,
  search_unannounced: (a) => a.searchEnd === null,
  is_free: (a) => FREE_MOTION.includes(a.modules.motion) || (mutant('hcp-offer-while-waiting') && a.modules.motion === 'WAITING'),
  is_short: (a) => a.request.partners.length < a.request.need,
};

const ACTIONS = {
  record_found(a, env) {
    for (const key of a.sensed) {
      a.queue.push([env.step, key]);
      a.ownObjects.push(key);
      a.found += 1;
      env.found(a, key);
    }
    a.sensed = [];
  },
  suspend_sweep(a) { a.resume = [a.pos[0], a.pos[1]]; },
  pause(a) { if (a.modules.motion === 'SWEEPING' || (mutant('hcp-resume-point-overwritten') && a.modules.motion === 'RETURNING')) a.resume = [a.pos[0], a.pos[1]]; },
  resume_sweep(a) { a.resume = null; },
  take_own_object(a, env, t) {
    const key = a.queue[0][1];
    a.job = { kind: 'own', key, requester: a.id, attempt: null };
    a.target = key;
    if (t) t.object = key;
  },
  take_partner_object(a, env, t) {
    a.target = a.job.key;
    // R1830: the row carries the key of the accept that made the agent a partner (agent level).
    if (t && !mutant('agent-hcp-accepted-object-missing')) t.object = a.target;
  },
  leave(a, env) {
    if (a.modules.motion === 'WAITING') env.unjoin(a, a.target);
    a.target = null;
  },
  join(a, env) { env.join(a, a.target); },
  lift(a, env) { env.lift(a, a.target); },
  release(a, env) {
    env.release(a, a.target);
    if (a.job.kind !== 'own' && mutant('hcp-partner-broadcasts-delivered')) a.unreported.push(a.target);
    if (a.job.kind === 'own') {
      a.queue.shift();
      a.deliveredCount += 1;
      a.unreported.push(a.target);
      a.request = null;
    }
    a.job = null;
    a.target = null;
  },
  finish(a, env) { a.finishStep = env.step; },
  broadcast_delivered(a, env) {
    for (const key of a.unreported) env.send(a, 'delivered', { object: key }, null);
    a.unreported = [];
  },
  broadcast_search_done(a, env) {
    a.searchEnd = env.step;
    a.foundCounts.set(a.id, a.found);
    if (!(mutant('hcp-search-done-skipped-when-empty') && a.found === 0)) env.send(a, 'search_done', { step: env.step, found: a.found }, null);
  },
  release_stale_offers(a, env) { releaseStale(a, env); },
  /** R1320-R1321: broadcast help {object, stamp, attempt}; the window closes 2 latencies later. */
  broadcast_request(a, env) {
    const key = a.job.key;
    const attempt = a.nextAttempt;
    a.nextAttempt += 1;
    const stamp = [mutant('hcp-stamp-request-step') ? env.step : a.queue[0][0], a.id];
    a.job.attempt = attempt;
    a.request = { attempt, stamp, sent: env.step, windowEnd: env.step + (mutant('hcp-window-one-latency') ? 1 : 2) * env.latency, windowDone: false,
      need: key[4] - 1, partners: [] };
    env.send(a, 'help', { object: key, stamp, attempt }, null);
  },
  /** R1322: offer to the held request with the smallest (stamp, requester). */
  send_offer(a, env) {
    let best = null;
    for (const [r, [stamp]] of a.held) {
      if (best === null) { best = [r, stamp]; continue; }
      const tieHigh = mutant('hcp-stamp-step-tie-reversed') && stamp[0] === best[1][0] && stamp[1] !== best[1][1];
      const better = mutant('hcp-offer-lowest-requester') ? r < best[0] : tieHigh ? stamp[1] > best[1][1] : (stampLess(stamp, best[1]) || (stamp[0] === best[1][0] && stamp[1] === best[1][1] && r < best[0]));
      if (better) best = [r, stamp];
    }
    const attempt = a.held.get(best[0])[1];
    a.offer = [best[0], attempt];
    const at = mutant('hcp-offer-position-resume') && a.resume !== null ? a.resume : a.pos;
    env.send(a, 'offer', { attempt, position: [at[0], at[1]] }, [best[0]]);
  },
  become_partner(a) {
    const [sender, , attempt, key] = a.answers.shift();
    a.offer = null;
    a.job = { kind: 'partner', key, requester: sender, attempt };
  },
  drop_request(a) {
    const [sender, , attempt] = a.answers.shift();
    a.offer = null;
    if (a.held.has(sender) && a.held.get(sender)[1] === attempt) a.held.delete(sender);
  },
  quit_group(a) { a.answers.shift(); a.job = null; },
  /** R1331-R1332, R1326: release the partners, then the unanswered offers, then broadcast closed. */
  abandon_request(a, env) {
    const r = a.request;
    const order = mutant('hcp-abandon-offers-first');
    if (order) releaseStale(a, env);
    for (const p of r.partners) env.send(a, 'release', { attempt: r.attempt }, [p]);
    if (!order) releaseStale(a, env);
    env.send(a, 'closed', { attempt: r.attempt }, null);
    const key = a.job.key;
    if (a.scheme === 'timeout') {
      const k = mutant('hcp-backoff-count-fixed') ? 1 : (a.timeouts.get(keyStr(key)) || 0) + 1;
      a.timeouts.set(keyStr(key), k);
      a.backoffUntil = env.step + a.backoff * (mutant('hcp-backoff-ignores-id') ? k : a.id + k); // R1332
    }
    a.request = null;
    a.job = null;
  },
  /** R1323, R1326: accept the need offerers closest to the object (ties: smaller id), release the rest. */
  select_partners(a, env) {
    const r = a.request;
    const key = a.job.key;
    // R1321: an offer delivered in the window's last step is current (the mutant leaves it for later).
    const lastLate = mutant('hcp-window-last-step-offers-late');
    const taken = a.offersIn.filter((o) => !(lastLate && o[3] === env.step));
    const current = taken.filter(([, att]) => att === r.attempt).map(([s, , pos]) => [s, pos]);
    const stale = taken.filter(([, att]) => att !== r.attempt).map(([s, att]) => [s, att]);
    const metric = mutant('hcp-partner-metric-manhattan') ? (p, q) => Math.abs(p[0] - q[0]) + Math.abs(p[1] - q[1]) : (p, q) => dist(p, q, env.world.moves);
    const byArrival = mutant('hcp-partner-arrival-order');
    const ranked = current.map(([s, pos]) => [metric(pos, [key[0], key[1]]), s]).sort((x, y) => byArrival ? 0 : (x[0] - y[0]) || (mutant('hcp-partner-tie-highest') ? y[1] - x[1] : x[1] - y[1]));
    const chosen = ranked.slice(0, r.need).map((x) => x[1]);
    if (!mutant('hcp-accepts-by-distance-order')) chosen.sort((x, y) => x - y);
    const rest = ranked.slice(r.need).map((x) => x[1]).sort((x, y) => (mutant('hcp-rest-released-descending') ? y - x : x - y));
    for (const s of chosen) env.send(a, 'accept', { attempt: r.attempt, object: key }, [s]);
    for (const s of rest) env.send(a, 'release', { attempt: r.attempt }, [s]);
    for (const [s, att] of stale) env.send(a, 'release', { attempt: releaseAttempt(a, att) }, [s]);
    r.partners = chosen;
    r.windowDone = true;
    a.offersIn = a.offersIn.filter((o) => !taken.includes(o));
  },
  take_late_offers(a, env) {
    const r = a.request;
    const key = a.job.key;
    for (const [s, att] of a.offersIn) {
      if (att === r.attempt && r.partners.length < r.need && !mutant('hcp-late-offers-released')) {
        r.partners.push(s);
        env.send(a, 'accept', { attempt: att, object: key }, [s]);
      } else {
        env.send(a, 'release', { attempt: releaseAttempt(a, att) }, [s]);
      }
    }
    a.offersIn = [];
  },
  close_request(a, env) { if (!mutant('hcp-closed-not-sent')) env.send(a, 'closed', { attempt: a.request.attempt }, null); },
};

/** networkx's find_cycle(G, source): depth-first along out-edges in insertion order. */
function findCycle(adj, source) {
  const path = [source];
  const onPath = new Set([source]);
  const iters = [0];
  const done = new Set();
  while (path.length > 0) {
    const u = path[path.length - 1];
    const out = adj.get(u) || [];
    const k = iters[iters.length - 1];
    if (k >= out.length) { done.add(u); onPath.delete(u); path.pop(); iters.pop(); continue; }
    iters[iters.length - 1] += 1;
    const v = out[k];
    if (onPath.has(v)) return path.slice(path.indexOf(v));
    if (!done.has(v)) { path.push(v); onPath.add(v); iters.push(0); }
  }
  return null;
}

const HCP = {
  name: 'hcp',
  tables: { search: SEARCH, motion: MOTION, comm: COMM },
  modules: ['search', 'motion', 'comm'],
  events: EVENTS,
  guards: GUARDS,
  actions: ACTIONS,
  motionFinal: ['FINISH'],
  activities: { SWEEPING: 'sweep', RETURNING: 'return_to_sweep', HELPING: 'go_to_object', MOVING: 'carry' },
  /** R1314: the motion state, renamed where they differ. */
  project(m) {
    if (m.motion === 'SWEEPING' || m.motion === 'RETURNING') return 'SEARCHING';
    if (m.motion === 'PAUSED') return 'OFFERING';
    return m.motion;
  },
  coordinationLength: () => 0,
  initAgent(a, env, options) {
    const o = options.options || options;
    const D = W.diameter(env.world);
    Object.assign(a, {
      logic: HCP,
      modules: { search: 'SEARCHING', motion: 'SWEEPING', comm: 'LISTENING' },
      target: null, taskIndex: 0, finishStep: null, sensed: [],
      scheme: o.deadlock || 'priority',
      timeout: o.timeout || 2 * D + (mutant('hcp-timeout-default-short') ? 2 : 4) * env.world.latency, // R1332
      backoff: o.backoff || (mutant('hcp-default-backoff-fixed') ? 4 : 4 * env.world.latency), // R1332
      found: 0, queue: [], resume: null, job: null, request: null, nextAttempt: 0, timeouts: new Map(), backoffUntil: null,
      held: new Map(), offer: null, answers: [], offersIn: [], unreported: [], foundCounts: new Map(), deliveredCount: 0,
      searchEnd: null, ownObjects: [],
    });
  },
  fileMessage(a, msg) {
    const p = msg.payload;
    if (msg.kind === 'help') a.held.set(msg.from, [[p.stamp[0], p.stamp[1]], p.attempt]);
    else if (msg.kind === 'closed') { if (a.held.has(msg.from) && a.held.get(msg.from)[1] === p.attempt && !mutant('hcp-held-kept-on-closed')) a.held.delete(msg.from); }
    else if (msg.kind === 'offer') a.offersIn.push([msg.from, p.attempt, [p.position[0], p.position[1]], msg.deliver_at]);
    else if (msg.kind === 'accept' || msg.kind === 'release') {
      a.answers.push([msg.from, msg.kind, p.attempt, p.object === undefined ? null : p.object]);
      // Equivalent mutant hcp-release-drops-at-filing (mutants.json, CONFORMANCE R1889): a release answering
      // an offer reaches an OFFERING agent whose comm turn processes it this step; only its PAUSED motion
      // module runs between, which reads no held request; a dismissing release comes with its closed.
      if (mutant('hcp-release-drops-at-filing') && msg.kind === 'release' && a.held.has(msg.from) && a.held.get(msg.from)[1] === p.attempt) a.held.delete(msg.from);
    }
    else if (msg.kind === 'delivered') a.deliveredCount += 1;
    else if (msg.kind === 'search_done') a.foundCounts.set(msg.from, p.found);
  },
  senses: (a) => a.modules.motion === 'SWEEPING',
  activity(act, a, env) {
    if (act === 'sweep') {
      if (a.waypoint < a.path.length) { env.moveAgent(a, a.path[a.waypoint]); env.advanceWaypoints(a); }
    } else if (act === 'return_to_sweep') env.moveAgent(a, a.resume);
    else if (act === 'go_to_object') env.moveAgent(a, [a.target[0], a.target[1]]);
    else if (act === 'carry') env.moveAgent(a, [a.target[2], a.target[3]]);
  },
  returnPoint: (a) => a.resume,
  /** R1350: 2 x (T + M (3D + 4L + W + B (N + M)) + L) + 64, W and B only under timeout. */
  budget(world, options) {
    const o = options.options || {};
    const scheme = o.deadlock || 'priority';
    const D = W.diameter(world);
    const lat = world.latency;
    const m = world.objects.length;
    const Wt = scheme === 'timeout' ? (o.timeout || 2 * D + 4 * lat) : 0;
    const B = scheme === 'timeout' ? (o.backoff || 4 * lat) : 0;
    const T = Math.max(...world.searchEnds);
    return 2 * (T + m * (3 * D + 4 * lat + Wt + B * (world.n + m)) + lat) + 64;
  },
  parseOptions(extra) {
    for (const k of Object.keys(extra)) if (!['deadlock', 'timeout', 'backoff'].includes(k)) throw new BadInput(`options.protocol_options.${k}: hcp takes deadlock, timeout and backoff (R1302)`);
    if ('deadlock' in extra && !['none', 'priority', 'timeout'].includes(extra.deadlock)) throw new BadInput('options.protocol_options.deadlock: must be none, priority or timeout (R1302)');
    for (const k of ['timeout', 'backoff']) {
      if (k in extra) {
        if (extra.deadlock !== 'timeout') throw new BadInput(`options.protocol_options.${k}: applies only with deadlock = timeout (R1302)`);
        integer(extra[k], `options.protocol_options.${k}`, 1, 1e9);
      }
    }
    return { ...extra };
  },
  agentView(a, env) {
    return {
      id: a.id, position: [a.pos[0], a.pos[1]], state: HCP.project(a.modules),
      modules: Object.fromEntries(Object.entries(a.modules).sort()),
      target: a.target === null ? null : env.idOf(a, a.target),
      // Equivalent mutant hcp-keyframe-queue-by-id (mutants.json): a queue only ever holds objects
      // found in one step, which are in key order = id order (R1304, R301).
      queue: (mutant('hcp-keyframe-queue-by-id') ? a.queue.slice().sort((x, y) => env.idOf(a, x[1]) - env.idOf(a, y[1])) : a.queue).map(([, k]) => env.idOf(a, k)), waypoint: a.waypoint,
    };
  },
  agentSummary(a, env) { return { objects: a.ownObjects.map((k) => env.idOf(a, k)), search_end: a.searchEnd }; },
  runSummary(env) {
    const ends = env.agents.map((a) => a.searchEnd);
    return { search_time: ends.every((e) => e !== null) ? Math.max(...ends) : null, coordination_start: null, coordination_end: null,
      deadlock_scheme: env.agents[0].scheme };
  },
  /** R1335: who can still change the configuration. */
  isActive(a, env) {
    const { motion, comm } = a.modules;
    if (['SWEEPING', 'RETURNING', 'HELPING', 'MOVING'].includes(motion)) return true;
    if (comm === 'REQUESTING' && (!a.request.windowDone || a.scheme === 'timeout')) return true;
    if (motion === 'BACKOFF' && a.scheme === 'timeout') return true;
    if (motion === 'IDLE' && taskDone(a, env)) return true;
    if (comm === 'LISTENING' && a.held.size > 0 && FREE_MOTION.includes(motion)) return true;
    return false;
  },
  /** R1335: nothing in flight and no agent active: the wait-for graph and its cycle. */
  detectDeadlock(env) {
    if ((env.pending.size > 0 && !mutant('hcp-deadlock-ignores-in-flight')) || env.step === 0) return null;
    const live = env.agents.filter((a) => a.modules.motion !== 'FINISH');
    if (live.length === 0 || live.some((a) => HCP.isActive(a, env))) return null;
    const groups = new Map();
    const blockedBy = new Map();
    for (const a of live) {
      if (a.modules.comm === 'REQUESTING') { groups.set(a.id, new Set([a.id, ...a.request.partners])); blockedBy.set(a.id, a.id); }
      else if (a.modules.comm === 'PARTNER') blockedBy.set(a.id, a.job.requester);
    }
    const adj = new Map();
    const edges = [];
    const reqs = [...groups.keys()].sort((x, y) => x - y);
    for (const r of reqs) adj.set(r, []);
    for (const r of reqs) {
      for (const agent of [...blockedBy.keys()].sort((x, y) => x - y)) {
        const z = blockedBy.get(agent);
        if (!groups.get(r).has(agent) && z !== r && !adj.get(r).includes(z)) {
          adj.get(r).push(z);
          if (!adj.has(z)) adj.set(z, []);
          edges.push([r, z]);
        }
      }
    }
    if (mutant('hcp-cycle-successors-by-id')) for (const out of adj.values()) out.sort((x, y) => x - y); // R1335: by group
    let cycle = null;
    for (const start of [...adj.keys()].sort((x, y) => x - y)) {
      const c = findCycle(adj, start);
      // R1335: the search may close a cycle that does not start at its smallest agent (run/settle-003:
      // from 2 it goes to 4, then 3, and closes [4, 3]); the report rotates it.
      if (c) { const k = mutant('hcp-deadlock-cycle-unrotated') ? 0 : c.indexOf(Math.min(...c)); cycle = c.slice(k).concat(c.slice(0, k)); break; }
    }
    edges.sort((x, y) => (x[0] - y[0]) || (x[1] - y[1]));
    return { cycle, wait_for: edges, waiting: live.map((a) => ({ agent: a.id, state: HCP.project(a.modules), target: a.target === null ? null : env.idOf(a, a.target) })) };
  },
};

module.exports = { HCP };
