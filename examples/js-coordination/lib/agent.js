// The agent level (CONFORMANCE.md R1820-R1827): one robot whose modules run on what the harness
// tells it (R1821-R1822) and whose transitions go back as data (R1825).  The protocol logic is the
// run level's (ccp.js); only the environment differs: sends, found objects, decisions and the
// schedule are attached to the transition that made them, and the world's effects (join, lift,
// release) are the harness's.
'use strict';

const { mutant } = require('./mutant');
const W = require('./world');
const { runModule } = require('./ccp');

const { BadInput, exactKeys, integer, keyStr, keyCmp } = W;

class AgentSession {
  constructor(req, proto) {
    const w = req.world;
    exactKeys(w, 'world', ['area', 'agents', 'base', 'sensor_range', 'latency', 'partition'], ['moves', 'start', 'sweep']);
    const { moves, start, sweep } = W.worldOptions(w, 'world'); // R1834
    this.proto = proto;
    this.n = integer(w.agents, 'world.agents', 1, 10000);
    this.latency = integer(w.latency, 'world.latency', 1, 1000);
    this.r = integer(w.sensor_range, 'world.sensor_range', 0, 100000);
    const rects = W.subareas(w.area.width, w.area.height, w.partition.cols, w.partition.rows);
    const id = integer(req.agent, 'agent', 0, this.n - 1);
    this.rect = rects[id];
    const paths = rects.map((rc) => W.sweepPath(rc, this.r, sweep));
    const starts = paths.map((p) => W.startCell(w.base, p, start));
    this.world = { n: this.n, w: w.area.width, h: w.area.height, base: w.base, r: this.r, latency: this.latency, moves, start, sweep, starts, rects, paths };
    this.options = req.protocol_options || {};
    const a = { id, pos: starts[id], path: this.world.paths[id], waypoint: 0, inbox: [] };
    proto.initAgent(a, this, this.options);
    a.foundKeys = new Set();
    this.a = a;
    this.advanceWaypoints(a);
    this.here = [];
    this.step = 0;
    this.current = null;
    this.joined = false;
  }

  // -- the env interface -------------------------------------------------------------------
  coordinationLength(m) { return this.proto.coordinationLength(this, m); }

  /** R301 ids where the agent can know them (CCP, ccp-coordinator: it knows every object when it
   * decides); ccp-batch decides during the search, so its records name objects by key (R1880). */
  idOf(a, key) { return this.proto.name === 'ccp-batch' ? key : a.idOf.get(keyStr(key)); }

  send(a, kind, payload, to) {
    if (!this.current.send) this.current.send = [];
    this.current.send.push({ kind, to: to === null ? null : to.slice(), payload });
  }

  found(a, key) {
    a.foundKeys.add(keyStr(key));
    if (!this.current.found) this.current.found = [];
    this.current.found.push(key);
  }

  decision(a, rec) { this.current.decision = rec; }

  schedule(a, rec) { this.current.schedule = rec; }

  /** R803 in the harness's world, counting this reply's own join (R1825). */
  canLift(a, key) {
    const h = this.here.find((x) => keyStr(x.object) === keyStr(key));
    if (!h || !h.at_location) return false;
    return h.committed + (this.joined && !mutant('agent-own-join-uncounted') ? 1 : 0) >= key[4];
  }

  join() { this.joined = true; }

  unjoin() { this.joined = false; }

  lift() {}

  release() {}

  moveAgent() {}

  advanceWaypoints(a) {
    while (a.waypoint < a.path.length && a.pos[0] === a.path[a.waypoint][0] && a.pos[1] === a.path[a.waypoint][1]) a.waypoint += 1;
  }

  // -- the requests ------------------------------------------------------------------------
  run(module, out) {
    const a = this.a;
    const onFire = (r, before, after, t) => { out.push(t); };
    return runModule(this.proto, a, module, this, onFire);
  }

  /** R1824: the cell the agent moves toward in phase (d). */
  move() {
    const a = this.a;
    const m = a.modules.motion;
    const act = this.proto.activities[m];
    if (act === 'sweep') return a.waypoint < a.path.length ? a.path[a.waypoint] : null;
    if (act === 'go_to_object' && mutant('agent-move-null-when-helping')) return null;
    if (act === 'go_to_object' || act === 'return_to_object') return [a.target[0], a.target[1]];
    if (act === 'carry') return [a.target[2], a.target[3]];
    if (act === 'return_to_sweep') return this.proto.returnPoint(a);
    return null;
  }

  /** R1822: phase (b) for this agent: sense, file the inbox, run search, motion and comm. */
  handleStep(req) {
    const a = this.a;
    this.step = req.step;
    a.pos = [req.position[0], req.position[1]];
    if (a.modules.motion === 'SWEEPING') this.advanceWaypoints(a);
    this.here = req.here;
    this.joined = false;
    const r = mutant('agent-sensor-range-short') ? this.r - 1 : this.r;
    a.sensed = this.proto.senses(a)
      ? req.sensed.map((s) => s.object).filter((k) => (mutant('agent-senses-other-subareas') || W.contains(this.rect, [k[0], k[1]])) && !a.foundKeys.has(keyStr(k))
        && Math.max(Math.abs(k[0] - a.pos[0]), Math.abs(k[1] - a.pos[1])) <= r).sort(keyCmp)
      : [];
    for (const msg of req.inbox) this.proto.fileMessage(a, msg, this);
    const out = [];
    for (const m of this.proto.modules) this.run(m, out);
    return { transitions: out, move: this.move() };
  }

  /** R1823: one settle run of the motion module. */
  handleSettle(req) {
    const a = this.a;
    this.step = req.step;
    a.pos = [req.position[0], req.position[1]];
    this.here = req.here;
    this.joined = false;
    const out = [];
    this.run('motion', out);
    return { transitions: out, move: this.move() };
  }
}

module.exports = { AgentSession, BadInput };
