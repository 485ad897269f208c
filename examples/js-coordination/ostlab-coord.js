#!/usr/bin/env node
// An independent implementation of the CCP coordination algorithm (paper section 3.1) behind the
// ostlab-conform/1 wire protocol, schedule level only.  Written from spec/SPEC.md's coordination
// rules (R701-R712) and spec/CONFORMANCE.md; it shares no code with ostlab.  Plain node, no npm.
//
//   ostlab conform --level schedule -- node examples/js-coordination/ostlab-coord.js
'use strict';

const readline = require('readline');

const PROTOCOL = 'ostlab-conform/1';
const LIMITS = { objects: 100000, agents: 10000, coordinate: 1e9, cost: 1e12 }; // R711

class BadInput extends Error {}

// ---- validation (R711; negative vectors R1812) ---------------------------------------------
function isPlainObject(v) { return v !== null && typeof v === 'object' && !Array.isArray(v); }

function exactKeys(v, where, keys) {
  if (!isPlainObject(v)) throw new BadInput(`${where}: must be an object`);
  for (const k of keys) if (!(k in v)) throw new BadInput(`${where}.${k}: is missing`);
  for (const k of Object.keys(v)) if (!keys.includes(k)) throw new BadInput(`${where}.${k}: is not a known field`);
  return v;
}

function integer(v, where, min, max) {
  if (typeof v !== 'number' || !Number.isInteger(v)) throw new BadInput(`${where}: must be an integer`);
  if (v < min || v > max) throw new BadInput(`${where}: must be in ${min}..${max}`);
  return v;
}

function cell(v, where) {
  if (!Array.isArray(v) || v.length !== 2) throw new BadInput(`${where}: must be [x, y]`);
  return [integer(v[0], `${where}[0]`, 0, LIMITS.coordinate), integer(v[1], `${where}[1]`, 0, LIMITS.coordinate)];
}

function parseProblem(p) {
  exactKeys(p, 'problem', ['objects', 'agents']);
  if (!Array.isArray(p.agents) || p.agents.length === 0 || p.agents.length > LIMITS.agents) {
    throw new BadInput('agents: must be a non-empty array');
  }
  if (!Array.isArray(p.objects) || p.objects.length > LIMITS.objects) throw new BadInput('objects: must be an array');
  const agents = [];
  const agentIds = new Set();
  p.agents.forEach((a, k) => {
    const w = `agents[${k}]`;
    exactKeys(a, w, ['id', 'location', 'cost']);
    const id = integer(a.id, `${w}.id`, 0, Number.MAX_SAFE_INTEGER);
    if (agentIds.has(id)) throw new BadInput(`${w}.id: repeats`);
    agentIds.add(id);
    agents.push({ id, loc: cell(a.location, `${w}.location`), cost: integer(a.cost, `${w}.cost`, 0, LIMITS.cost) });
  });
  const objects = [];
  const objectIds = new Set();
  const attributes = new Set();
  p.objects.forEach((o, k) => {
    const w = `objects[${k}]`;
    exactKeys(o, w, ['id', 'location', 'destination', 'agents_needed']);
    const id = integer(o.id, `${w}.id`, 0, Number.MAX_SAFE_INTEGER);
    if (objectIds.has(id)) throw new BadInput(`${w}.id: repeats`);
    objectIds.add(id);
    const loc = cell(o.location, `${w}.location`);
    const dst = cell(o.destination, `${w}.destination`);
    const need = integer(o.agents_needed, `${w}.agents_needed`, 1, Number.MAX_SAFE_INTEGER);
    if (need > agents.length) throw new BadInput(`${w}.agents_needed: more than the ${agents.length} agents`);
    const attr = `${loc},${dst},${need}`; // R301: an object is its attributes
    if (attributes.has(attr)) throw new BadInput(`${w}: duplicates another object`);
    attributes.add(attr);
    objects.push({ id, loc, dst, need });
  });
  agents.sort((a, b) => a.id - b.id);
  objects.sort((a, b) => a.id - b.id);
  return { agents, objects };
}

// ---- the algorithm (R703-R706) ------------------------------------------------------------
const dist = (a, b) => Math.max(Math.abs(a[0] - b[0]), Math.abs(a[1] - b[1])); // Chebyshev
const lexLess = (a, b) => a[0] < b[0] || (a[0] === b[0] && a[1] < b[1]);

function schedule(problem) {
  const CA = new Map(problem.agents.map((a) => [a.id, a.cost]));
  const LOC = new Map(problem.agents.map((a) => [a.id, a.loc]));
  const ids = problem.agents.map((a) => a.id);
  const byId = new Map(problem.objects.map((o) => [o.id, o]));
  let open = problem.objects.map((o) => o.id);
  const reach = (i, j) => CA.get(j) + dist(LOC.get(j), byId.get(i).loc); // C_ij
  const ranked = (i) => ids.map((j) => [reach(i, j), j]).sort((x, y) => (lexLess(x, y) ? -1 : lexLess(y, x) ? 1 : 0));
  const out = [];
  while (open.length > 0) {
    // Each agent selects its cheapest unscheduled object, lowest id on a tie.
    const selected = new Set();
    for (const j of ids) {
      let best = null;
      for (const i of open) {
        const key = [reach(i, j), i];
        if (best === null || lexLess(key, best)) best = key;
      }
      selected.add(best[1]);
    }
    // Opt: the selected object whose n_i-th smallest reach cost M_i is least, lowest id on a tie.
    let opt = null;
    for (const i of selected) {
      const key = [ranked(i)[byId.get(i).need - 1][0], i];
      if (opt === null || lexLess(key, opt)) opt = key;
    }
    const p = byId.get(opt[1]);
    const start = opt[0];
    const finish = start + dist(p.loc, p.dst);
    const chosen = ranked(p.id).slice(0, p.need).map((x) => x[1]).sort((a, b) => a - b);
    for (const j of chosen) { CA.set(j, finish); LOC.set(j, p.dst); }
    open = open.filter((i) => i !== p.id);
    out.push({ object: p.id, agents: chosen, start, finish });
  }
  return { schedule: out, makespan: Math.max(...CA.values()) };
}

// ---- the wire protocol (R1801-R1806, R1811) -----------------------------------------------
function answer(req, fractional = false) {
  const id = isPlainObject(req) && Number.isInteger(req.id) ? req.id : 0;
  const error = (code, message) => ({ in_reply_to: id, type: 'error', code, message });
  if (!isPlainObject(req)) return error('bad_input', 'a request is a JSON object');
  try {
    switch (req.type) {
      case 'init':
        if (req.protocol !== PROTOCOL) return error('unsupported', `this implementation speaks ${PROTOCOL}`);
        return { in_reply_to: id, type: 'init_ok', protocol: PROTOCOL,
                 implementation: { name: 'js-coordination', version: '1.0.0' }, levels: ['schedule'], features: [] };
      case 'schedule':
        // R005: every number of a schedule request is an integer, judged on the wire text: JSON.parse
        // reads 1.0 as 1, so a number token with '.', 'e' or 'E' is refused before parsing decides.
        if (fractional) return error('bad_input', 'a number written with a fraction or an exponent is not an integer (R005)');
        return { in_reply_to: id, type: 'schedule_ok', ...schedule(parseProblem(req.problem)) };
      case 'shutdown':
        return { in_reply_to: id, type: 'shutdown_ok' };
      default:
        return error('unsupported', `request type ${JSON.stringify(req.type)} is not implemented`);
    }
  } catch (e) {
    if (e instanceof BadInput) return error('bad_input', e.message);
    return error('internal', String(e && e.message ? e.message : e));
  }
}

const rl = readline.createInterface({ input: process.stdin, terminal: false });
rl.on('line', (line) => {
  if (line.trim() === '') return;
  let req;
  try { req = JSON.parse(line); } catch (e) { req = undefined; }
  const reply = req === undefined
    ? { in_reply_to: 0, type: 'error', code: 'bad_input', message: 'request is not JSON' }
    : answer(req, /[0-9][.eE]/.test(line.replace(/"(?:[^"\\]|\\.)*"/g, '""')));
  process.stdout.write(JSON.stringify(reply) + '\n');
  if (req && req.type === 'shutdown') rl.close();
});
