// The coordination algorithm (SPEC.md R701-R706, paper section 3.1) on a replica, shared by the
// three levels: the schedule level runs it as a function, the run and agent levels round by round.
// Objects and agents are indices 0..M-1 / 0..N-1; "smaller index" is "smaller id" (R301, R707).
'use strict';

const { mutant } = require('./mutant');

/** R103, R106: the distance in the world's metric: Chebyshev (8 moves) or Manhattan (4 moves). */
function dist(a, b, moves = 8) {
  if (moves === 4 && !mutant('moves-ignored')) return Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]);
  if (mutant('metric-manhattan')) return Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]);
  return Math.max(Math.abs(a[0] - b[0]), Math.abs(a[1] - b[1]));
}

const lexLess = (a, b) => a[0] < b[0] || (a[0] === b[0] && a[1] < b[1]);
const lexCmp = (a, b) => (lexLess(a, b) ? -1 : lexLess(b, a) ? 1 : 0);

/** A replica (R702): objects [{loc, dst, need}], per agent cost CA_j and location loc_j. */
function makeReplica(objects, costs, locations, moves = 8) {
  return {
    moves,
    objects,
    cost: costs.slice(),
    loc: locations.map((c) => [c[0], c[1]]),
    unscheduled: objects.map((_, i) => i),
    assignments: [],
  };
}

/** R703: C_ij = CA_j + dist(loc_j, l_i). */
function reach(st, i, j) {
  return st.cost[j] + dist(st.loc[j], st.objects[i].loc, st.moves);
}

/** R704 (1): agent j's selection: the unscheduled object with the smallest (C_ij, i). */
function selection(st, j) {
  let best = null;
  for (const i of st.unscheduled) {
    const key = [reach(st, i, j), i];
    if (best === null || lexLess(key, best) || (mutant('selection-tie-highest') && key[0] === best[0])) best = key;
  }
  return best === null ? null : best[1];
}

/** The agents ranked by (C_ij, j) for object i (R704 (2), R705 (3)). */
function ranked(st, i) {
  const keys = st.cost.map((_, j) => [reach(st, i, j), j]);
  if (mutant('assigned-tie-highest')) return keys.sort((x, y) => (x[0] - y[0]) || (y[1] - x[1]));
  return keys.sort(lexCmp);
}

/** R704 (2): M_i, the n_i-th smallest C_ij over all agents. */
function threshold(st, i) {
  const r = ranked(st, i);
  if (mutant('threshold-first')) return r[0][0];
  return r[st.objects[i].need - 1][0];
}

/** R704 (2): Opt, the candidate with the smallest (M_i, i). */
function opt(st, candidates) {
  let best = null;
  for (const i of candidates) {
    const key = [threshold(st, i), i];
    if (best === null || lexLess(key, best) || (mutant('opt-tie-highest') && key[0] === best[0])) best = key;
  }
  return best === null ? null : best[1];
}

/** R705 (3): assign Opt p to its n_p cheapest agents; they are free at its destination at finish. */
function assign(st, p) {
  const o = st.objects[p];
  const start = threshold(st, p);
  let finish = start + dist(o.loc, o.dst, st.moves);
  if (mutant('finish-no-carry')) finish = start + 1;
  const agents = ranked(st, p).slice(0, o.need).map((x) => x[1]).sort((a, b) => a - b);
  for (const j of agents) {
    st.cost[j] = finish;
    if (!mutant('relocation-skipped')) st.loc[j] = [o.dst[0], o.dst[1]];
  }
  st.unscheduled = st.unscheduled.filter((i) => i !== p);
  const entry = { object: p, agents, start, finish };
  st.assignments.push(entry);
  return entry;
}

/** R706: the schedule's makespan, max_j CA_j. */
function makespan(st) {
  if (mutant('empty-makespan-zero') && st.assignments.length === 0) return 0;
  if (mutant('makespan-min')) return Math.min(...st.cost);
  return Math.max(...st.cost);
}

/** R704-R706 as a function: every agent's selection, Opt, assignment, until all are scheduled. */
function solve(st) {
  while (st.unscheduled.length > 0) {
    const selected = [];
    for (let j = 0; j < st.cost.length; j++) {
      const s = selection(st, j);
      if (!selected.includes(s)) selected.push(s);
    }
    assign(st, opt(st, selected));
  }
  return st;
}

module.exports = { dist, lexLess, lexCmp, makeReplica, reach, selection, ranked, threshold, opt, assign, makespan, solve };
