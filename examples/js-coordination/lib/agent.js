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
    this.hcp = proto.name === 'hcp';
    // R1828: absent options take SPEC.md R1302/R1332's defaults, computed from the world alone.
    if (this.hcp && mutant('agent-hcp-default-scheme-none') && !('deadlock' in this.options)) this.options = { ...this.options, deadlock: 'none' };
    if (this.hcp && mutant('agent-hcp-timeout-options-ignored')) this.options = { deadlock: this.options.deadlock };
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
   * decides); ccp-batch decides during the search, so its records name objects by key (R1880), and
   * HCP needs no ids anywhere: every object on its wire is a key (R1829). */
  idOf(a, key) { return this.proto.name === 'ccp-batch' || this.proto.name === 'hcp' ? key : a.idOf.get(keyStr(key)); }

  /** R1825, R1829: a message the row's action sends; HCP's broadcasts are `to: null`, objects keys. */
  send(a, kind, payload, to) {
    if (!this.current.send) this.current.send = [];
    let wire = payload;
    let recipients = to === null ? null : to.slice();
    if (this.hcp) {
      if (to === null && mutant('agent-hcp-broadcast-listed')) recipients = [...Array(this.n).keys()].filter((j) => j !== a.id);
      if (kind === 'offer' && mutant('agent-hcp-offer-broadcast')) recipients = null;
      if ('object' in payload && mutant('agent-hcp-object-by-location')) wire = { ...payload, object: [payload.object[0], payload.object[1]] };
      if (kind === 'search_done' && mutant('agent-hcp-search-done-position')) wire = { ...payload, position: [a.pos[0], a.pos[1]] };
    }
    this.current.send.push({ kind, to: recipients, payload: wire });
  }

  found(a, key) {
    a.foundKeys.add(keyStr(key));
    if (!this.current.found) this.current.found = [];
    // R1830: `found` lists the keys in key order (record_found takes them in that order).
    if (this.hcp && mutant('agent-hcp-found-descending')) this.current.found.unshift(key);
    else this.current.found.push(key);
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

  /** R1824, R1852: the cell the agent moves toward in phase (d). */
  move() {
    const a = this.a;
    const m = a.modules.motion;
    const act = this.proto.activities[m];
    if (act === 'sweep') return a.waypoint < a.path.length ? a.path[a.waypoint] : null;
    if (act === 'go_to_object' && mutant('agent-move-null-when-helping')) return null;
    if (act === 'go_to_object' || act === 'return_to_object') return [a.target[0], a.target[1]];
    if (act === 'carry') return [a.target[2], a.target[3]];
    if (act === 'return_to_sweep') return mutant('agent-hcp-returning-toward-waypoint') && a.waypoint < a.path.length ? a.path[a.waypoint] : this.proto.returnPoint(a);
    return null;
  }

  /** R1822: phase (b) for this agent: sense, file the inbox, run search, motion and comm. */
  handleStep(req) {
    const a = this.a;
    this.step = req.step;
    a.pos = [req.position[0], req.position[1]];
    // R1852: a waypoint is visited only by the sweep: at the start of a step whose previous move
    // phase found the agent SWEEPING (the motion state a step starts with is the previous step's last).
    if (a.modules.motion === 'SWEEPING' || (this.hcp && mutant('agent-hcp-waypoints-visited-anywhere'))) this.advanceWaypoints(a);
    this.here = req.here;
    this.joined = false;
    const r = mutant('agent-sensor-range-short') ? this.r - 1 : this.r;
    a.sensed = this.proto.senses(a)
      ? req.sensed.map((s) => s.object).filter((k) => (mutant('agent-senses-other-subareas') || W.contains(this.rect, [k[0], k[1]])) && !a.foundKeys.has(keyStr(k))
        && Math.max(Math.abs(k[0] - a.pos[0]), Math.abs(k[1] - a.pos[1])) <= r).sort(keyCmp)
      : [];
    // R1829: the inbox is in delivery order, HCP's arrival order (R1313).
    const inbox = this.hcp && mutant('agent-hcp-inbox-newest-first') ? req.inbox.slice().reverse() : req.inbox;
    for (const msg of inbox) this.proto.fileMessage(a, msg, this);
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
