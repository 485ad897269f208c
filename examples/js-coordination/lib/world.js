// The world: scenario validation (R201-R205, R301), partition (R401-R402), sweep (R403-R405),
// motion (R102) and the step budget (R902-R903, R1350).
'use strict';

const { mutant } = require('./mutant');
const { dist } = require('./coord');

class BadInput extends Error {}
class Unsupported extends Error {}

const isPlainObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);

/** R202: booleans and floats are not integers (the wire text decides, R202/R711). */
function integer(v, where, min, max) {
  // Equivalent mutant validation-float-accepted (mutants.json): requests with a fractional number
  // are refused on their text before this runs (hasFloatToken, ostlab-coord.js).
  if (typeof v !== 'number' || !Number.isInteger(v)) {
    if (!(mutant('validation-float-accepted') && typeof v === 'number')) throw new BadInput(`${where}: must be an integer`);
  }
  if (v < min || v > max) throw new BadInput(`${where}: must be in ${min}..${max}`);
  return v;
}

function exactKeys(v, where, required, optional = []) {
  if (!isPlainObject(v)) throw new BadInput(`${where}: must be an object`);
  for (const k of required) if (!(k in v)) throw new BadInput(`${where}.${k}: is missing`);
  for (const k of Object.keys(v)) {
    if (!required.includes(k) && !optional.includes(k)) throw new BadInput(`${where}.${k}: is not a known field`);
  }
  return v;
}

const LIMITS = { side: 100000, agents: 10000, objects: 100000, latency: 1000, sensor: 100000 }; // R205

/** R401: the grid (cols, rows), cols x rows = N, whose cells are closest to square; ties: fewer columns. */
function partitionShape(n, w, h) {
  let best = null;
  for (let cols = 1; cols <= n; cols++) {
    if (n % cols) continue;
    const rows = n / cols;
    if (cols > w || rows > h) continue;
    // a = (w / cols) / (h / rows) = (w rows) / (h cols); elongation max(a, 1/a) as a fraction num/den.
    let num = BigInt(w) * BigInt(rows);
    let den = BigInt(h) * BigInt(cols);
    if (num < den) [num, den] = [den, num];
    if (best === null || num * best.den < best.num * den) best = { num, den, cols, rows };
  }
  if (best === null) throw new BadInput(`agents: ${n} agents cannot split a ${w} x ${h} area into non-empty subareas`);
  if (mutant('partition-transposed') && best.cols !== best.rows && best.rows <= w && best.cols <= h) {
    return [best.rows, best.cols];
  }
  return [best.cols, best.rows];
}

/** R402: subarea j is column j mod cols, row floor(j / cols). */
function subareas(w, h, cols, rows) {
  const out = [];
  const split = mutant('partition-remainder-first') ? Math.ceil : Math.floor; // R402: floor
  for (let r = 0; r < rows; r++) {
    const y0 = split((r * h) / rows);
    const y1 = split(((r + 1) * h) / rows) - 1;
    for (let c = 0; c < cols; c++) {
      const x0 = split((c * w) / cols);
      const x1 = split(((c + 1) * w) / cols) - 1;
      out.push({ x0, y0, x1, y1 });
    }
  }
  return out;
}

const contains = (rect, cell) => rect.x0 <= cell[0] && cell[0] <= rect.x1 && rect.y0 <= cell[1] && cell[1] <= rect.y1;

/** R403, R222: the boustrophedon waypoints of one subarea (lanes along its longer side, or its shorter). */
function sweepPath(rect, r, sweep = 'long') {
  const long = mutant('sweep-along-short-side') ? (rect.x1 - rect.x0) < (rect.y1 - rect.y0) : (rect.x1 - rect.x0) >= (rect.y1 - rect.y0);
  // R222: 'short' exchanges the sides; on a tie the lanes run along y.
  const alongX = sweep === 'short' && !mutant('sweep-short-ignored') ? (rect.x1 - rect.x0) < (rect.y1 - rect.y0) : long;
  const [aLo, aHi, bLo, bHi] = alongX ? [rect.x0, rect.x1, rect.y0, rect.y1] : [rect.y0, rect.y1, rect.x0, rect.x1];
  const start = Math.min(aLo + r, aHi);
  const end = Math.max(aHi - r, start);
  const lanes = [];
  let c = bLo + r;
  for (;;) {
    lanes.push(Math.min(c, bHi));
    if (mutant('sweep-last-lane-extra') ? c + r > bHi : c + r >= bHi) break;
    c += mutant('sweep-lane-spacing') ? 2 * r + 2 : 2 * r + 1;
  }
  const path = [];
  lanes.forEach((b, k) => {
    const ends = k % 2 === 0 ? [start, end] : [end, start];
    for (const a of ends) {
      const cell = alongX ? [a, b] : [b, a];
      if (path.length === 0 || path[path.length - 1][0] !== cell[0] || path[path.length - 1][1] !== cell[1]) path.push(cell);
    }
  });
  return path;
}

/** R102, R107: one step from p toward t: diagonal (8 moves), or along x first, then y (4 moves). */
function stepToward(p, t, moves = 8) {
  if (mutant('move-axis-first') || (moves === 4 && !mutant('moves4-diagonal'))) {
    if (p[0] !== t[0]) return [p[0] + Math.sign(t[0] - p[0]), p[1]];
    return [p[0], p[1] + Math.sign(t[1] - p[1])];
  }
  return [p[0] + Math.sign(t[0] - p[0]), p[1] + Math.sign(t[1] - p[1])];
}

function pathLength(start, path, moves = 8) {
  let total = 0;
  let pos = start;
  for (const c of path) { total += dist(pos, c, moves); pos = c; }
  return total;
}

/** R105, R221, R222 (CONFORMANCE R1834): a scenario's or a world's metric, start and sweep. */
function worldOptions(v, where) {
  const moves = 'moves' in v ? v.moves : 8;
  const start = 'start' in v ? v.start : 'base';
  const sweep = 'sweep' in v ? v.sweep : 'long';
  if (moves !== 8 && moves !== 4) throw new BadInput(`${where}.moves: must be 8 or 4`);
  if (start !== 'base' && start !== 'subarea') throw new BadInput(`${where}.start: must be "base" or "subarea"`);
  if (sweep !== 'long' && sweep !== 'short') throw new BadInput(`${where}.sweep: must be "long" or "short"`);
  return { moves, start, sweep };
}

/** R221: agent j's cell at step 0: the base, or with start "subarea" its sweep's first waypoint. */
function startCell(base, path, start) {
  if (start === 'subarea' && path.length && !mutant('start-ignored')) return [path[0][0], path[0][1]];
  return [base[0], base[1]];
}

/** R110: the area's diameter in the metric: max(W, H) - 1 (8 moves) or W + H - 2 (4 moves). */
function diameter(world) {
  return dist([0, 0], [world.w - 1, world.h - 1], world.moves || 8);
}

const keyLess = (a, b) => { for (let k = 0; k < 5; k++) { if (a[k] !== b[k]) return a[k] < b[k]; } return false; };
const keyCmp = (a, b) => (keyLess(a, b) ? -1 : keyLess(b, a) ? 1 : 0);
const keyStr = (k) => k.join(',');

/** R201-R205, R301: a validated scenario with object ids by attribute rank and the derived world. */
function parseScenario(s) {
  if (!isPlainObject(s)) throw new BadInput('scenario: must be an object');
  if (typeof s.format !== 'string' || s.format !== 'ostlab-scenario/1') throw new BadInput('scenario.format: must be "ostlab-scenario/1"');
  exactKeys(s, 'scenario', ['format', 'agents', 'objects'], ['area', 'base', 'sensor_range', 'latency', 'partition', 'seed', 'nmax', 'moves', 'start', 'sweep']);
  const { moves, start, sweep } = worldOptions(s, 'scenario');
  const n = integer(s.agents, 'agents', 1, LIMITS.agents);
  let w = 500;
  let h = 200;
  if ('area' in s) {
    exactKeys(s.area, 'area', ['width', 'height']);
    w = integer(s.area.width, 'area.width', 1, LIMITS.side);
    h = integer(s.area.height, 'area.height', 1, LIMITS.side);
  }
  const last = mutant('validation-last-cell-refused') ? 2 : 1; // R101: x < W, y < H
  const cell = (v, where) => {
    if (!Array.isArray(v) || v.length !== 2) throw new BadInput(`${where}: must be [x, y]`);
    return [integer(v[0], `${where}[0]`, 0, w - last), integer(v[1], `${where}[1]`, 0, h - last)];
  };
  const base = 'base' in s ? cell(s.base, 'base') : [0, 0];
  const r = 'sensor_range' in s ? integer(s.sensor_range, 'sensor_range', 0, LIMITS.sensor) : 1;
  const latency = 'latency' in s ? integer(s.latency, 'latency', 1, LIMITS.latency) : 1;
  for (const k of ['seed', 'nmax']) if (k in s && s[k] !== null) integer(s[k], k, 0, Number.MAX_SAFE_INTEGER);
  let cols;
  let rows;
  if ('partition' in s && s.partition !== null) {
    exactKeys(s.partition, 'partition', ['cols', 'rows']);
    cols = integer(s.partition.cols, 'partition.cols', 1, LIMITS.agents);
    rows = integer(s.partition.rows, 'partition.rows', 1, LIMITS.agents);
    if (cols * rows !== n) throw new BadInput(`partition: ${cols} x ${rows} is not ${n} subareas`);
    if (cols > w || rows > h) throw new BadInput('partition: a subarea would be empty');
  } else {
    [cols, rows] = partitionShape(n, w, h);
  }
  if (!Array.isArray(s.objects) || s.objects.length > LIMITS.objects) throw new BadInput('objects: must be an array');
  const keys = [];
  const seen = new Set();
  s.objects.forEach((o, k) => {
    const where = `objects[${k}]`;
    exactKeys(o, where, ['location', 'destination', 'agents_needed']);
    const l = cell(o.location, `${where}.location`);
    const d = cell(o.destination, `${where}.destination`);
    const need = integer(o.agents_needed, `${where}.agents_needed`, 1, Number.MAX_SAFE_INTEGER);
    if (!mutant('validation-zero-carry') && l[0] === d[0] && l[1] === d[1]) throw new BadInput(`${where}: location equals destination (R203)`);
    if (need > n && !mutant('validation-need-unchecked')) throw new BadInput(`${where}.agents_needed: ${need} is more than the ${n} agents (R204)`);
    const key = [l[0], l[1], d[0], d[1], need];
    if (seen.has(keyStr(key))) throw new BadInput(`${where}: has the attributes of another object (R301)`);
    seen.add(keyStr(key));
    keys.push(key);
  });
  keys.sort(keyCmp); // R301: ids are the ranks of the attribute tuples
  const rects = subareas(w, h, cols, rows);
  const objects = keys.map((key, id) => ({
    id, key, loc: [key[0], key[1]], dst: [key[2], key[3]], need: key[4],
    owner: rects.findIndex((rc) => contains(rc, [key[0], key[1]])),
  }));
  const paths = rects.map((rc) => sweepPath(rc, r, sweep));
  const starts = paths.map((p) => startCell(base, p, start));
  const searchEnds = paths.map((p, j) => pathLength(starts[j], p, moves));
  return { n, w, h, base, r, latency, moves, start, sweep, starts, cols, rows, rects, objects, paths, searchEnds, raw: s };
}

/** R902-R903: CCP's step budget, 2 x (S + M latency + 2 M D) + 64. */
function ccpBudget(world, rounds, factor = 2) {
  const D = diameter(world);
  const m = world.objects.length;
  const S = Math.max(...world.searchEnds) + world.latency;
  return factor * (S + rounds * world.latency + 2 * m * D) + 64;
}

module.exports = {
  BadInput, Unsupported, isPlainObject, integer, exactKeys, partitionShape, subareas, contains, sweepPath,
  stepToward, pathLength, keyCmp, keyLess, keyStr, parseScenario, ccpBudget, worldOptions, startCell, diameter,
};
