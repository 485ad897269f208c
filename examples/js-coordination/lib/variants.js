// The CCP variants (SPEC.md chapter 14): ccp-coordinator (R1410-R1415) and ccp-batch
// (R1420-R1428).  Both keep CCP's search, announcements, selection rule, costs and execution.
'use strict';

const { mutant } = require('./mutant');
const C = require('./coord');
const W = require('./world');
const ccp = require('./ccp');

const { row, CCP } = ccp;
const { keyStr, keyCmp, BadInput, isPlainObject } = W;

const COORDINATOR = 0;

// ---- ccp-coordinator ---------------------------------------------------------------------
const COORD_COMM = [
  row('ANNOUNCING', 'object_found', 'ANNOUNCING', null, 'broadcast_found', 'object_found'),
  row('ANNOUNCING', 'search_complete', 'AWAITING', null, 'broadcast_search_done', 'search_complete'),
  row('AWAITING', 'all_searched', 'SELECTING', null, 'start_coordination', 'all_searched'),
  row('SELECTING', 'selections_in', 'SELECTING', 'is_coordinator', 'decide_round', 'selections_in'),
  row('SELECTING', 'result_in', 'SELECTING', 'round_pending', 'apply_result', 'result_in'),
  row('SELECTING', 'schedule_complete', 'SCHEDULED', 'no_objects_remain', 'adopt_schedule'),
];

const COORDINATOR_PROTO = {
  ...CCP,
  name: 'ccp-coordinator',
  tables: { search: ccp.SEARCH, motion: ccp.MOTION, comm: COORD_COMM },
  events: {
    ...CCP.events,
    comm: {
      ...CCP.events.comm,
      /** R1412: the coordinator decides round k at S + (2k+1) latency. */
      selections_in: (a, env) => a.resultAt !== null && !a.decided && env.step >= a.decideAt,
      /** R1413: every agent applies round k's result at S + (2k+2) latency. */
      result_in: (a, env) => a.resultAt !== null && env.step >= a.resultAt && (a.id === COORDINATOR || a.results.has(a.round)),
    },
  },
  guards: {
    ...CCP.guards,
    is_coordinator: (a) => a.id === (mutant('coordinator-is-last-agent') ? a.n - 1 : COORDINATOR),
    round_pending: (a) => a.resultAt !== null,
    no_objects_remain: (a) => a.replica.unscheduled.length === 0 && a.resultAt === null,
  },
  actions: {
    ...CCP.actions,
    decide_round(a, env, t) {
      const st = a.replica;
      const ballot = [[a.id, a.selection], ...(a.ballots.get(a.round) || [])];
      a.ballots.delete(a.round);
      ballot.sort((x, y) => (x[0] - y[0]) || keyCmp(x[1], y[1]));
      const candidates = [];
      for (const [, k] of ballot) {
        const i = a.idOf.get(keyStr(k));
        if (i !== undefined && st.unscheduled.includes(i) && !candidates.includes(i)) candidates.push(i);
      }
      const p = C.opt(st, candidates);
      const threshold = C.threshold(st, p);
      const x = C.assign(st, p);
      env.decision(a, {
        round: a.round, selections: ballot.map(([s, k]) => [s, env.idOf(a, k)]), opt: env.idOf(a, a.keyOf[p]),
        threshold, assigned: x.agents.slice(), start: x.start, finish: x.finish,
      }, t);
      env.send(a, 'result', { round: a.round, object: a.keyOf[p], agents: x.agents.slice(), start: x.start, finish: x.finish }, null);
      a.decided = true;
    },
    apply_result(a, env) {
      const st = a.replica;
      if (a.id !== COORDINATOR) {
        const r = a.results.get(a.round);
        a.results.delete(a.round);
        const i = a.idOf.get(keyStr(r.object));
        const o = st.objects[i];
        for (const j of r.agents) { st.cost[j] = r.finish; st.loc[j] = [o.dst[0], o.dst[1]]; }
        st.unscheduled = st.unscheduled.filter((x) => x !== i);
        st.assignments.push({ object: i, agents: r.agents.slice(), start: r.start, finish: r.finish });
      }
      a.round += 1;
      a.resultAt = null;
      a.decideAt = null;
      if (st.unscheduled.length > 0) a.logic.selectAndBroadcast(a, env);
    },
  },
  initAgent(a, env) {
    CCP.initAgent(a, env);
    Object.assign(a, { logic: COORDINATOR_PROTO, results: new Map(), decideAt: null, resultAt: null, decided: false, n: env.n });
  },
  fileMessage(a, msg, env) {
    if (msg.kind === 'result') a.results.set(msg.payload.round, msg.payload);
    else CCP.fileMessage(a, msg, env);
  },
  /** R903: the budget is CCP's, R902's bound as written (M x latency), whatever the rounds take. */
  budget: (world) => (mutant('coordinator-budget-2m') ? W.ccpBudget(world, 2 * world.objects.length) : CCP.budget(world)),
  /** R1412: coordinating m objects takes 2m latencies. */
  coordinationLength: (env, m) => (mutant('coordinator-one-latency-per-round') ? 1 : 2) * m * env.latency,
  /** R1411: select as CCP; send the selection to the coordinator alone (it keeps its own). */
  selectAndBroadcast(a, env) {
    a.selection = a.keyOf[C.selection(a.replica, a.id)];
    a.decideAt = env.step + env.latency;
    a.resultAt = env.step + 2 * env.latency;
    a.decided = false;
    if (a.id !== COORDINATOR) env.send(a, 'select', { round: a.round, object: a.selection }, [COORDINATOR]);
  },
};

// ---- ccp-batch ---------------------------------------------------------------------------
const BATCH_COMM = [
  row('LISTENING', 'object_found', 'LISTENING', null, 'broadcast_found'),
  row('LISTENING', 'search_complete', 'LISTENING', 'search_unannounced', 'broadcast_search_done'),
  row('LISTENING', 'batch_due', 'SELECTING', null, 'start_batch'),
  row('LISTENING', 'all_scheduled', 'SCHEDULED', null, 'finish_coordination'),
  row('SELECTING', 'object_found', 'SELECTING', null, 'broadcast_found'),
  row('SELECTING', 'search_complete', 'SELECTING', 'search_unannounced', 'broadcast_search_done'),
  row('SELECTING', 'round_closed', 'SELECTING', 'objects_remain', 'close_round'),
  row('SELECTING', 'batch_complete', 'LISTENING', 'no_objects_remain', 'adopt_batch'),
];
const BATCH_MOTION = [
  row('SWEEPING', 'search_complete', 'IDLE', null, null, 'search_complete'),
  row('IDLE', 'tasks_ready', 'DECISION', null, null, 'tasks_ready'),
  row('DECISION', 'next_object', 'HELPING', 'has_next_object', 'take_next_object', 'next_object'),
  row('DECISION', 'all_finished', 'FINISH', 'all_scheduled_and_done', 'finish', 'all_finished'),
  row('DECISION', 'await_batch', 'IDLE', 'awaiting_batch', null, 'await_batch'),
  row('HELPING', 'reach', 'WAITING', null, 'join', 'reach'),
  row('WAITING', 'enough_agents', 'MOVING', null, 'lift', 'enough_agents'),
  row('MOVING', 'arrive', 'DECISION', null, 'release', 'arrive'),
];

/** R1421: the announced objects in no batch: found messages sent at or before t - latency. */
function unbatched(a, env) {
  const limit = env.step - (mutant('batch-announced-immediately') ? 0 : mutant('batch-announced-one-step') ? 1 : env.latency);
  return [...a.announced.values()].filter(([k, s]) => s <= limit && !a.batched.has(keyStr(k))).map(([k]) => k).sort(keyCmp);
}

function emitSchedule(a, env, t) {
  a.lastScheduleStep = env.step;
  env.schedule(a, {
    schedule: a.schedule.map((x) => ({ object: env.idOf(a, x.key), agents: x.agents.slice(), start: x.start, finish: x.finish })),
    makespan: Math.max(...a.bcost),
  }, t);
}

const BATCH_PROTO = {
  ...CCP,
  name: 'ccp-batch',
  tables: { search: ccp.SEARCH, motion: BATCH_MOTION, comm: BATCH_COMM },
  motionFinal: ['FINISH'],
  /** R1425: the motion module decides; IDLE is "awaiting coordination". */
  project(m) {
    if (['FINISH', 'DECISION', 'HELPING', 'WAITING', 'MOVING'].includes(m.motion)) return m.motion;
    if (m.motion === 'IDLE') return 'SELECTING';
    return 'SEARCHING';
  },
  events: {
    search: CCP.events.search,
    comm: {
      ...CCP.events.comm,
      /** R1421, R1423: K announced objects wait, or the search is over and any object waits. */
      batch_due(a, env) {
        const u = unbatched(a, env);
        if (CCP.events.comm.all_searched(a, env)) return mutant('final-batch-waits-for-k') ? u.length >= a.batchSize : u.length > 0;
        return mutant('batch-trigger-strict') ? u.length > a.batchSize : u.length >= a.batchSize;
      },
      all_scheduled: (a, env) => CCP.events.comm.all_searched(a, env) && unbatched(a, env).length === 0,
      batch_complete: () => true,
    },
    motion: {
      ...CCP.events.motion,
      tasks_ready: (a) => a.taskIndex < a.tasks.length || a.modules.comm === 'SCHEDULED',
      await_batch: () => true,
    },
  },
  guards: {
    ...CCP.guards,
    search_unannounced: (a) => a.searchEnd === null,
    all_scheduled_and_done: (a) => a.taskIndex >= a.tasks.length && a.modules.comm === 'SCHEDULED',
    awaiting_batch: (a) => a.taskIndex >= a.tasks.length && a.modules.comm !== 'SCHEDULED',
  },
  actions: {
    ...CCP.actions,
    broadcast_found(a, env, t) {
      for (const k of a.toAnnounce) a.announced.set(keyStr(k), [k, env.step]);
      CCP.actions.broadcast_found(a, env, t);
    },
    /** R1422: the batch's replica: CA_j = max(CA_j, B + m latency); locations carry over. */
    start_batch(a, env) {
      const keys = unbatched(a, env);
      const start = env.step;
      const end = start + keys.length * env.latency;
      if (!mutant('batch-cost-not-raised')) for (let j = 0; j < a.bcost.length; j++) a.bcost[j] = Math.max(a.bcost[j], end);
      for (const k of keys) a.batched.add(keyStr(k));
      a.batches.push([start, keys.length]);
      if (a.coordStart === null) a.coordStart = start;
      a.keyOf = keys;
      a.idOf = new Map(keys.map((k, i) => [keyStr(k), i]));
      a.replica = { objects: keys.map((k) => ({ loc: [k[0], k[1]], dst: [k[2], k[3]], need: k[4] })), cost: a.bcost, loc: a.bloc,
        unscheduled: keys.map((_, i) => i), assignments: [], moves: env.world.moves };
      a.logic.selectAndBroadcast(a, env);
    },
    /** R1424: the batch's assignments extend the schedule and the agent's own tasks. */
    adopt_batch(a, env, t) {
      const part = a.replica.assignments.map((x) => ({ key: a.keyOf[x.object], agents: x.agents, start: x.start, finish: x.finish }));
      a.schedule = a.schedule.concat(part);
      a.tasks = a.tasks.concat(part.filter((x) => x.agents.includes(a.id)).map((x) => x.key));
      emitSchedule(a, env, t);
      a.coordEnd = env.step;
    },
    /** R1423: coordination is over; the complete schedule is reported once more. */
    finish_coordination(a, env, t) {
      if (a.coordStart === null) {
        a.coordStart = mutant('batch-no-batch-start-null') ? null : env.step;
        a.coordEnd = env.step;
        for (let j = 0; j < a.bcost.length; j++) a.bcost[j] = Math.max(a.bcost[j], env.step);
      }
      if (!(mutant('batch-final-schedule-merged') && a.lastScheduleStep === env.step)) emitSchedule(a, env, t);
    },
  },
  initAgent(a, env, options) {
    CCP.initAgent(a, env);
    const w = env.world;
    a.modules.comm = 'LISTENING'; // R1420: the batch comm module's initial state
    Object.assign(a, {
      logic: BATCH_PROTO,
      batchSize: (options.options || options).batch_size || (mutant('batch-default-size-five') ? 5 : 4),
      announced: new Map(), // keyStr -> [key, step its found message was sent] (R1421)
      batched: new Set(),
      batches: [],
      coordEnd: null,
      // R1422: before any batch, CA_j = T_j and loc_j = the last waypoint of j's sweep.
      bcost: w.paths.map((p, j) => W.pathLength(w.starts[j], p, w.moves)),
      bloc: w.paths.map((p) => (p.length ? [p[p.length - 1][0], p[p.length - 1][1]] : [w.base[0], w.base[1]])),
    });
  },
  fileMessage(a, msg, env) {
    CCP.fileMessage(a, msg, env);
    if (msg.kind === 'found') a.announced.set(keyStr(msg.payload.object), [msg.payload.object, msg.sent_at]);
  },
  /** R1428: a decision names its batch: index, start step, objects by id. */
  decisionExtra(a, env) {
    const [start] = a.batches[a.batches.length - 1];
    return { batch: { index: a.batches.length - (mutant('batch-index-from-1') ? 0 : 1), start, objects: a.keyOf.map((k) => env.idOf(a, k)) } };
  },
  parseOptions(extra) {
    for (const k of Object.keys(extra)) if (k !== 'batch_size') throw new BadInput(`options.protocol_options.${k}: ccp-batch takes only batch_size (R1403)`);
    if ('batch_size' in extra) W.integer(extra.batch_size, 'options.protocol_options.batch_size', 1, 1e9);
    return { ...extra };
  },
  isActive(a, env) {
    // Equivalent mutant batch-activity-ccp-clauses (mutants.json, CONFORMANCE R1889): without faults the
    // agent with the latest sweep end sweeps until T_max, its search_done is in flight until S, and at S
    // coordination goes on: no fault-free step has every agent inactive by one reading and not the other.
    if (!mutant('batch-activity-ccp-clauses') && a.modules.comm === 'LISTENING' && (a.roster.size === env.n || a.announced.size > 0)) return true;
    return CCP.isActive(a, env);
  },
  runSummary(env) {
    const a0 = env.agents[0];
    const ends = env.agents.map((a) => a.searchEnd);
    return {
      search_time: ends.every((e) => e !== null) ? Math.max(...ends) : null,
      coordination_start: a0.coordStart,
      coordination_end: a0.coordEnd,
      batches: a0.batches.length,
      largest_batch: a0.batches.reduce((m, [, n]) => Math.max(m, n), 0),
      batch_size: a0.batchSize,
    };
  },
};

module.exports = { COORDINATOR_PROTO, BATCH_PROTO, isPlainObject };
