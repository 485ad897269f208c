#!/usr/bin/env node
// An independent implementation of the Object-Sorting Task's protocols behind the
// ostlab-conform/2 wire protocol (spec/CONFORMANCE.md), at the three levels: `schedule` (the
// coordination algorithm, SPEC.md R701-R712), `run` (a whole scenario to an ostlab-trace/2 file,
// SPEC.md chapters 4-11 and TRACE.md) and `agent` (one robot in lockstep with the harness's world,
// CONFORMANCE.md R1820-R1827).  Written from the documents; it shares no code with ostlab.
//
//   ostlab conform -- node examples/js-coordination/ostlab-coord.js
//
// OSTLAB_MUTANT=<id> plants one bug of mutants.json (lib/mutant.js); unset, nothing is planted.
'use strict';

const readline = require('readline');
const C = require('./lib/coord');
const { BadInput, Unsupported } = require('./lib/world');
const { mutant } = require('./lib/mutant');
const levels = require('./lib/levels');

const PROTOCOL = 'ostlab-conform/2';
const SPEC_VERSION = '2.0.0'; // SPEC.md R2409: the version this implementation targets
const LIMITS = { objects: 100000, agents: 10000, coordinate: 1e9, cost: 1e12 }; // R711

// ---- validation (R711; negative vectors R1812) ---------------------------------------------
function isPlainObject(v) { return v !== null && typeof v === 'object' && !Array.isArray(v); }

function exactKeys(v, where, keys, optional = []) {
  if (!isPlainObject(v)) throw new BadInput(`${where}: must be an object`);
  for (const k of keys) if (!(k in v)) throw new BadInput(`${where}.${k}: is missing`);
  for (const k of Object.keys(v)) if (!keys.includes(k) && !optional.includes(k) && !mutant('validation-unknown-field-accepted')) throw new BadInput(`${where}.${k}: is not a known field`);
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
  exactKeys(p, 'problem', ['objects', 'agents'], ['moves']);
  const moves = 'moves' in p && !mutant('problem-moves-ignored') ? p.moves : 8; // R713
  if (moves !== 8 && moves !== 4) throw new BadInput('moves: must be 8 or 4');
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
    if (attributes.has(attr) && !mutant('validation-duplicates-accepted')) throw new BadInput(`${w}: duplicates another object`);
    attributes.add(attr);
    objects.push({ id, loc, dst, need });
  });
  agents.sort((a, b) => a.id - b.id);
  objects.sort((a, b) => a.id - b.id);
  return { agents, objects, moves };
}

// ---- the algorithm (R703-R706), on the shared replica code of lib/coord.js -----------------
function schedule(problem) {
  const st = C.makeReplica(
    problem.objects.map((o) => ({ loc: o.loc, dst: o.dst, need: o.need })),
    problem.agents.map((a) => (mutant('initial-cost-ignored') ? 0 : a.cost)),
    problem.agents.map((a) => a.loc),
    problem.moves,
  );
  C.solve(st);
  return {
    schedule: st.assignments.map((x) => ({ object: problem.objects[x.object].id, agents: x.agents.map((j) => problem.agents[j].id), start: x.start, finish: x.finish })),
    makespan: C.makespan(st),
  };
}

// ---- the wire protocol (R1801-R1806, R1811, R1813, R1820-R1825) ---------------------------
async function answer(req) {
  const id = isPlainObject(req) && Number.isInteger(req.id) ? req.id : 0;
  const error = (code, message) => ({ in_reply_to: id, type: 'error', code, message: String(message).slice(0, 4000) });
  if (!isPlainObject(req)) return error('bad_input', 'a request is a JSON object');
  try {
    switch (req.type) {
      case 'init':
        if (req.protocol !== PROTOCOL) return error('unsupported', `this implementation speaks ${PROTOCOL}`);
        return { in_reply_to: id, type: 'init_ok', protocol: PROTOCOL, spec_version: SPEC_VERSION,
                 implementation: { name: 'js-coordination', version: '2.0.0' },
                 levels: ['schedule', 'run', 'agent'], features: levels.FEATURES };
      case 'schedule':
        return { in_reply_to: id, type: 'schedule_ok', ...schedule(parseProblem(req.problem)) };
      case 'run':
        return { in_reply_to: id, type: 'run_ok', ...(await levels.run(req)) };
      case 'agent_start':
      case 'agent_step':
      case 'agent_settle':
      case 'agent_end':
        return { in_reply_to: id, type: `${req.type}_ok`, ...levels.agent(req) };
      case 'shutdown':
        return { in_reply_to: id, type: 'shutdown_ok' };
      default:
        return error('unsupported', `request type ${JSON.stringify(req.type)} is not implemented`);
    }
  } catch (e) {
    if (e instanceof BadInput) return error('bad_input', e.message);
    if (e instanceof Unsupported) return error('unsupported', e.message);
    return error('internal', e && e.stack ? e.stack.split('\n').slice(0, 3).join(' | ') : String(e));
  }
}

/** R005: a float is not an integer, judged on the wire text itself, so `1.0` is refused like `1.5`. */
function hasFloatToken(line) {
  let inString = false;
  for (let i = 0; i < line.length; i++) {
    const c = line[i];
    if (inString) {
      if (c === '\\') i += 1;
      else if (c === '"') inString = false;
    } else if (c === '"') {
      inString = true;
    } else if ((c === '.' || c === 'e' || c === 'E') && i > 0 && /[0-9]/.test(line[i - 1])) {
      return true;
    }
  }
  return false;
}

// Requests are answered one at a time, in order (R1805): each waits for the previous reply.
const rl = readline.createInterface({ input: process.stdin, terminal: false });
let chain = Promise.resolve();
rl.on('line', (line) => {
  chain = chain.then(async () => {
    if (line.trim() === '') return;
    let req;
    try { req = JSON.parse(line); } catch (e) { req = undefined; }
    const reply = req === undefined
      ? { in_reply_to: 0, type: 'error', code: 'bad_input', message: 'request is not JSON' }
      : ['schedule', 'run', 'agent_start'].includes(req && req.type) && hasFloatToken(line) && !mutant('validation-float-text-accepted')
        ? { in_reply_to: Number.isInteger(req.id) ? req.id : 0, type: 'error', code: 'bad_input', message: 'a number written with a fraction or an exponent is not an integer (R005)' }
        : await answer(req);
    process.stdout.write(JSON.stringify(reply) + '\n');
    if (req && req.type === 'shutdown') rl.close();
  });
});
