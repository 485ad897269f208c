// CCP (SPEC.md R610-R613, R701-R706, R801-R806): the module tables and what their names mean.
// One agent's logic reads only its own knowledge and what its environment `env` shows it (R502):
// the run level's world (engine.js) and the agent level's requests (agent.js) are two such
// environments.  Object identities are attribute keys [lx, ly, dx, dy, n] (R301).
'use strict';

const { mutant } = require('./mutant');
const C = require('./coord');
const { keyCmp, keyStr } = require('./world');

// Rows (source, event, target, guard, action, realizes), tried in table order (R603).
const row = (source, event, target, guard = null, action = null, realizes = null) => ({ source, event, target, guard, action, realizes });

const SEARCH = [
  row('SEARCHING', 'object_found', 'SEARCHING', null, 'record_found'),
  row('SEARCHING', 'search_complete', 'DONE'),
];
const COMM = [
  row('ANNOUNCING', 'object_found', 'ANNOUNCING', null, 'broadcast_found', 'object_found'),
  row('ANNOUNCING', 'search_complete', 'AWAITING', null, 'broadcast_search_done', 'search_complete'),
  row('AWAITING', 'all_searched', 'SELECTING', null, 'start_coordination', 'all_searched'),
  row('SELECTING', 'schedule_complete', 'SCHEDULED', 'no_objects_remain', 'adopt_schedule'),
  row('SELECTING', 'round_closed', 'SELECTING', 'objects_remain', 'close_round', 'round_closed'),
];
const MOTION = [
  row('SWEEPING', 'search_complete', 'IDLE'),
  row('IDLE', 'schedule_complete', 'DECISION', null, null, 'schedule_complete'),
  row('DECISION', 'next_object', 'HELPING', 'has_next_object', 'take_next_object', 'next_object'),
  row('DECISION', 'all_finished', 'FINISH', 'no_next_object', 'finish', 'all_finished'),
  row('HELPING', 'reach', 'WAITING', null, 'join', 'reach'),
  row('WAITING', 'enough_agents', 'MOVING', null, 'lift', 'enough_agents'),
  row('MOVING', 'arrive', 'DECISION', null, 'release', 'arrive'),
];
const MOTION_FINAL = ['FINISH'];
const ACTIVITIES = { SWEEPING: 'sweep', HELPING: 'go_to_object', MOVING: 'carry' };

/** R613: the global state is a projection of the module states. */
function project(m) {
  if (['FINISH', 'DECISION', 'HELPING', 'WAITING', 'MOVING'].includes(m.motion)) return m.motion;
  if (m.comm === 'SELECTING') return 'SELECTING';
  if (m.comm === 'SCHEDULED' && m.motion === 'IDLE') return 'SELECTING';
  return 'SEARCHING';
}

/** R502: what an agent knows at the start: its id, N, the latency, its sweep; no objects. */
function initAgent(a) {
  Object.assign(a, {
    logic: CCP,
    modules: { search: 'SEARCHING', motion: 'SWEEPING', comm: 'ANNOUNCING' },
    target: null,
    taskIndex: 0,
    finishStep: null,
    sensed: [],
    known: new Map(), // keyStr -> key
    foundOwn: 0,
    toAnnounce: [],
    roster: new Map(), // agent -> [search end step, position]
    searchEnd: null,
    coordStart: null,
    deadline: null,
    round: 0,
    ballots: new Map(), // round -> [[sender, key]]
    selection: null,
    replica: null,
    keyOf: [],
    idOf: new Map(),
    tasks: [],
    schedule: [],
  });
}

/** R606 (b): file one delivered message into the agent's tables (payload objects are keys). */
function fileMessage(a, msg) {
  const p = msg.payload;
  if (msg.kind === 'found') {
    a.known.set(keyStr(p.object), p.object);
  } else if (msg.kind === 'search_done') {
    a.roster.set(msg.from, [p.step, p.position]);
  } else if (msg.kind === 'select') {
    if (!a.ballots.has(p.round)) a.ballots.set(p.round, []);
    a.ballots.get(p.round).push([msg.from, p.object]);
  }
}

function coordinationLength(ctx, m) { return m * ctx.latency; }

function selectAndBroadcast(a, env) {
  a.selection = a.keyOf[C.selection(a.replica, a.id)];
  a.deadline = env.step + (mutant('round-two-latencies') ? 2 : 1) * env.latency;
  env.send(a, 'select', { round: a.round, object: a.selection }, null);
}

const EVENTS = {
  search: {
    object_found: (a) => a.sensed.length > 0,
    search_complete: (a) => a.waypoint >= a.path.length,
  },
  comm: {
    object_found: (a) => a.toAnnounce.length > 0,
    search_complete: (a) => a.modules.search === 'DONE',
    all_searched: (a, env) => {
      if (a.roster.size < env.n) return false;
      let last = 0;
      for (const [t] of a.roster.values()) last = Math.max(last, t);
      return env.step >= last + (mutant('coordination-start-early') ? 0 : env.latency);
    },
    schedule_complete: () => true,
    round_closed: (a, env) => a.deadline !== null && env.step >= a.deadline,
  },
  motion: {
    search_complete: (a) => a.modules.search === 'DONE',
    schedule_complete: (a) => a.modules.comm === 'SCHEDULED',
    next_object: () => true,
    all_finished: () => true,
    reach: (a) => a.pos[0] === a.target[0] && a.pos[1] === a.target[1],
    enough_agents: (a, env) => env.canLift(a, a.target),
    arrive: (a) => a.pos[0] === a.target[2] && a.pos[1] === a.target[3],
  },
};

const GUARDS = {
  objects_remain: (a) => a.replica.unscheduled.length > 0,
  no_objects_remain: (a) => a.replica.unscheduled.length === 0,
  has_next_object: (a) => a.taskIndex < a.tasks.length,
  no_next_object: (a) => a.taskIndex >= a.tasks.length,
};

const ACTIONS = {
  record_found(a, env, t) {
    // R404: every newly sensed object, in key order, in one firing; one `found` event each.
    const found = a.sensed.slice().sort(keyCmp);
    const take = mutant('sensing-one-per-step') ? found.slice(0, 1) : found;
    for (const key of take) {
      a.known.set(keyStr(key), key);
      a.foundOwn += 1;
      a.toAnnounce.push(key);
      env.found(a, key, t);
    }
    a.sensed = [];
    if (take.length < found.length) a.missedSense = found.slice(take.length);
  },
  broadcast_found(a, env) {
    const keys = a.toAnnounce.slice().sort(keyCmp);
    if (mutant('found-broadcast-reverse')) keys.reverse();
    for (const key of keys) env.send(a, 'found', { object: key }, null);
    a.toAnnounce = [];
  },
  broadcast_search_done(a, env) {
    a.searchEnd = env.step;
    a.roster.set(a.id, [env.step, [a.pos[0], a.pos[1]]]);
    const found = mutant('search-done-found-zero') ? 0 : a.foundOwn;
    const position = mutant('search-done-position-base') ? a.path.length ? a.path[0] : a.pos : a.pos;
    env.send(a, 'search_done', { step: env.step, position: [position[0], position[1]], found }, null);
  },
  start_coordination(a, env) {
    const keys = [...a.known.values()].sort(keyCmp);
    a.coordStart = env.step;
    a.keyOf = keys;
    a.idOf = new Map(keys.map((k, i) => [keyStr(k), i]));
    let base = a.coordStart + env.coordinationLength(keys.length);
    if (mutant('initial-cost-no-rounds')) base = a.coordStart;
    const objects = keys.map((k) => ({ loc: [k[0], k[1]], dst: [k[2], k[3]], need: k[4] }));
    const costs = [];
    const locs = [];
    for (let j = 0; j < env.n; j++) {
      costs.push(base);
      locs.push(a.roster.get(j)[1]);
    }
    a.replica = C.makeReplica(objects, costs, locs, env.world.moves);
    a.round = 0;
    if (keys.length > 0) a.logic.selectAndBroadcast(a, env);
  },
  close_round(a, env, t) {
    const st = a.replica;
    const ballot = [[a.id, a.selection], ...(a.ballots.get(a.round) || [])];
    const arrived = ballot.slice(); // own selection first, then the selects as delivered
    a.ballots.delete(a.round);
    ballot.sort((x, y) => (x[0] - y[0]) || keyCmp(x[1], y[1]));
    let candidates = [];
    for (const [, k] of ballot) {
      const i = a.idOf.get(keyStr(k));
      if (i !== undefined && st.unscheduled.includes(i) && !candidates.includes(i)) candidates.push(i);
    }
    if (mutant('ballot-own-only')) candidates = [a.idOf.get(keyStr(a.selection))];
    const p = C.opt(st, candidates);
    const threshold = C.threshold(st, p);
    const entry = C.assign(st, p);
    const early = mutant('event-decision-after-select') && st.unscheduled.length > 0;
    if (early) { a.round += 1; a.logic.selectAndBroadcast(a, env); a.round -= 1; }
    env.decision(a, {
      round: a.round,
      selections: (mutant('selections-arrival-order') ? arrived : ballot).map(([s, k]) => [s, env.idOf(a, k)]),
      opt: env.idOf(a, a.keyOf[p]),
      threshold,
      assigned: entry.agents.slice(),
      start: entry.start,
      finish: entry.finish,
      ...(a.logic.decisionExtra ? a.logic.decisionExtra(a, env) : {}),
    }, t);
    a.round += 1;
    if (!early) a.deadline = null;
    if (st.unscheduled.length > 0 && !early) a.logic.selectAndBroadcast(a, env);
  },
  adopt_schedule(a, env, t) {
    const st = a.replica;
    a.schedule = st.assignments.map((x) => ({ key: a.keyOf[x.object], agents: x.agents, start: x.start, finish: x.finish }));
    a.tasks = a.schedule.filter((x) => x.agents.includes(a.id)).map((x) => x.key);
    if (mutant('task-order-reversed')) a.tasks.reverse();
    env.schedule(a, {
      schedule: a.schedule.map((x) => ({ object: env.idOf(a, x.key), agents: x.agents.slice(), start: x.start, finish: x.finish })),
      makespan: C.makespan(st),
    }, t);
  },
  take_next_object(a, env, t) {
    a.target = a.tasks[a.taskIndex];
    if (t) t.object = a.target;
  },
  finish(a, env) { a.finishStep = env.step; },
  join(a, env) { env.join(a, a.target); },
  lift(a, env) { env.lift(a, a.target); },
  release(a, env) {
    env.release(a, a.target);
    a.taskIndex += 1;
    a.target = null;
  },
};

/** R603: run one module of one agent to its fixpoint; `onFire(row, before, after, t)` reports each firing. */
function runModule(proto, a, module, env, onFire) {
  const rows = proto.tables[module];
  let fired = 0;
  for (;;) {
    let hit = null;
    for (const r of rows) {
      if (r.source !== a.modules[module]) continue;
      const ev = proto.events[module][r.event];
      if (ev(a, env) && (r.guard === null || proto.guards[r.guard](a, env))) { hit = r; break; }
    }
    if (hit === null) return fired;
    const before = proto.project(a.modules);
    const t = { module, from: hit.source, event: hit.event, to: hit.target };
    env.current = t;
    if (hit.action !== null) proto.actions[hit.action](a, env, t);
    a.modules[module] = hit.target;
    onFire(hit, before, proto.project(a.modules), t);
    fired += 1;
    if (fired > 64) throw new Error(`agent ${a.id} ${module} fired more than 64 transitions in one step (R603)`);
  }
}

const CCP = {
  name: 'ccp',
  tables: { search: SEARCH, motion: MOTION, comm: COMM },
  modules: ['search', 'motion', 'comm'],
  events: EVENTS,
  guards: GUARDS,
  actions: ACTIONS,
  project,
  initAgent,
  fileMessage,
  motionFinal: MOTION_FINAL,
  activities: ACTIVITIES,
  coordinationLength,
  selectAndBroadcast,
  /** R905: an agent that moves or awaits a timer can still change the configuration. */
  isActive(a, env) {
    const { motion, comm } = a.modules;
    if (['SWEEPING', 'HELPING', 'MOVING'].includes(motion)) return true;
    if (comm === 'SELECTING') return true;
    if ((comm === 'ANNOUNCING' || comm === 'AWAITING') && a.roster.size === env.n) return true;
    return false;
  },
  budget: (world) => require('./world').ccpBudget(world, world.objects.length, mutant('budget-factor-one') ? 1 : 2),
  senses: (a) => a.modules.search === 'SEARCHING',
  /** R604, R403-R405: the motion state's activity moves the agent one cell in the move phase. */
  activity(act, a, env) {
    if (act === 'sweep') {
      if (a.waypoint < a.path.length) {
        env.moveAgent(a, a.path[a.waypoint]);
        env.advanceWaypoints(a);
      }
    } else if (act === 'go_to_object') {
      env.moveAgent(a, [a.target[0], a.target[1]]);
    } else if (act === 'carry') {
      env.moveAgent(a, [a.target[2], a.target[3]]);
    }
  },
  /** R1107: search_time = max T_j, coordination_start = S, coordination_end = S + rounds x latency. */
  runSummary(env) {
    const ends = env.agents.map((a) => a.searchEnd);
    const starts = env.agents.map((a) => a.coordStart);
    const same = starts.length > 0 && starts[0] !== null && starts.every((s) => s === starts[0]);
    return {
      search_time: ends.every((e) => e !== null) ? (mutant('summary-search-time-min') ? Math.min(...ends) : Math.max(...ends)) : null,
      coordination_start: same ? starts[0] : null,
      coordination_end: same ? starts[0] + env.coordinationLength(env.agents[0].keyOf.length) : null,
    };
  },
  agentSummary(a, env) {
    const objects = a.tasks.map((k) => env.idOf(a, k));
    if (mutant('summary-objects-by-id')) objects.sort((x, y) => x - y);
    return { objects, search_end: a.searchEnd };
  },
};

module.exports = { CCP, runModule, row, project, initAgent, fileMessage, EVENTS, GUARDS, ACTIONS, SEARCH, COMM, MOTION, selectAndBroadcast };
