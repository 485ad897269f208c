// The run level's world: the step (R606), the channel (R501-R504), lifting and carrying
// (R802-R805), termination (R901-R905) and the events (R1101-R1108), for any protocol whose
// agents are written against the `env` interface of ccp.js.
'use strict';

const { mutant } = require('./mutant');
const { dist } = require('./coord');
const { stepToward, keyStr } = require('./world');
const { runModule } = require('./ccp');

class Engine {
  constructor(world, proto, options) {
    this.world = world;
    this.proto = proto;
    this.options = options;
    this.events = [];
    this.step = 0;
    this.n = world.n;
    this.latency = world.latency;
    this.nextId = 0;
    this.pending = new Map(); // deliver step -> [message]
    this.sent = 0;
    this.deliveredPairs = 0;
    this.objects = world.objects.map((o) => ({ ...o, position: [o.loc[0], o.loc[1]], lifted: false, moved: false, delivered: false }));
    this.byKey = new Map(this.objects.map((o) => [keyStr(o.key), o]));
    this.committed = new Map();
    this.budget = proto.budget(world, options);
    this.agents = [];
    for (let j = 0; j < world.n; j++) {
      const a = { id: j, pos: world.starts[j], path: world.paths[j], waypoint: 0, inbox: [] };
      proto.initAgent(a, this, options);
      a.own = this.objects.filter((o) => o.owner === j).map((o) => o.key);
      a.foundKeys = new Set();
      if (!mutant('keyframe-waypoint-lazy')) this.advanceWaypoints(a);
      this.agents.push(a);
    }
    this.verdict = null;
    this.detail = {};
  }

  emit(topic, record) { this.events.push([topic, this.step, record]); }

  // -- the env interface the agents' logic sees ---------------------------------------------
  coordinationLength(m) { return this.proto.coordinationLength(this, m); }

  idOf(a, key) { return this.byKey.get(keyStr(key)).id; }

  payloadJson(payload) {
    const out = {};
    for (const [k, v] of Object.entries(payload)) out[k] = k === 'object' ? this.byKey.get(keyStr(v)).id : v;
    return out;
  }

  /** R501-R504: queue a message (to = null: broadcast to every other agent), numbered in send order. */
  send(a, kind, payload, to) {
    let recipients = to === null ? [...Array(this.n).keys()].filter((j) => j !== a.id) : to.slice();
    if (mutant('broadcast-includes-sender') && to === null) recipients = [...Array(this.n).keys()];
    let due = this.step + this.latency;
    if (mutant('latency-off-by-one')) due += 1;
    const msg = { id: this.nextId++, kind, from: a.id, to: recipients, sent_at: this.step, deliver_at: due, payload };
    if (!(mutant('one-agent-broadcast-uncounted') && recipients.length === 0)) this.sent += 1;
    if (!this.pending.has(due)) this.pending.set(due, []);
    this.pending.get(due).push(msg);
    this.emit('message_sent', { step: this.step, id: msg.id, kind, from: a.id, to: recipients, deliver_at: due, payload: this.payloadJson(payload) });
    return msg;
  }

  found(a, key) {
    a.foundKeys.add(keyStr(key));
    const o = this.byKey.get(keyStr(key));
    this.emit('object', { step: this.step, object: o.id, event: 'found', agents: [a.id], position: [o.position[0], o.position[1]] });
  }

  decision(a, rec) { this.emit('decision', { step: this.step, agent: a.id, ...rec }); }

  schedule(a, rec) { this.emit('schedule', { step: this.step, agent: a.id, ...rec }); }

  /** R803: at least n_i agents WAITING for it or MOVING with it, and still at its location. */
  canLift(a, key) {
    const o = this.byKey.get(keyStr(key));
    if (o.delivered || o.position[0] !== o.loc[0] || o.position[1] !== o.loc[1]) return false;
    const need = mutant('lift-one-short') ? o.need - 1 : o.need;
    return (this.committed.get(keyStr(key)) || 0) >= need;
  }

  join(a, key) { this.committed.set(keyStr(key), (this.committed.get(keyStr(key)) || 0) + 1); }

  unjoin(a, key) { this.committed.set(keyStr(key), this.committed.get(keyStr(key)) - 1); }

  lift(a, key) {
    const o = this.byKey.get(keyStr(key));
    if (mutant('pickup-reported-at-lift') && !o.moved) {
      o.moved = true;
      this.emit('object', { step: this.step, object: o.id, event: 'pickup', agents: [a.id], position: [o.position[0], o.position[1]] });
    }
    o.lifted = true;
  }

  /** R804: the first release reports `delivered` with the carriers. */
  release(a, key) {
    const o = this.byKey.get(keyStr(key));
    if (!o.delivered) {
      o.delivered = true;
      const carriers = this.agents.filter((x) => x.target !== null && keyStr(x.target) === keyStr(key) && x.modules.motion === 'MOVING').map((x) => x.id);
      this.emit('object', { step: this.step, object: o.id, event: 'delivered', agents: carriers, position: [o.position[0], o.position[1]] });
    }
    this.committed.set(keyStr(key), this.committed.get(keyStr(key)) - 1);
  }

  // -- the step --------------------------------------------------------------------------
  advanceWaypoints(a) {
    while (a.waypoint < a.path.length && a.pos[0] === a.path[a.waypoint][0] && a.pos[1] === a.path[a.waypoint][1]) {
      a.waypoint += 1;
      // Equivalent mutant (mutants.json): consecutive waypoints of a sweep are distinct (R403 removes
      // duplicates), so an agent on one cell passes at most one waypoint: the loop never runs twice.
      if (mutant('waypoint-skip-once')) break;
    }
  }

  fire(a) {
    return (r, before, after, t) => {
      const rec = { step: this.step, agent: a.id, module: t.module, from: r.source, event: r.event, to: r.target };
      if (t.module === 'motion' && !mutant('fsa-target-missing')) rec.target = a.target === null ? null : this.idOf(a, a.target);
      this.emit('fsa', rec);
      if (r.realizes !== null) {
        this.emit('fsa', { step: this.step, agent: a.id, module: 'agent', from: before, event: r.realizes, to: after });
      }
    };
  }

  runModule(a, module) { return runModule(this.proto, a, module, this, this.fire(a)); }

  keyframe() {
    return {
      step: this.step,
      agents: this.agents.map((a) => (this.proto.agentView ? this.proto.agentView(a, this) : {
        id: a.id, position: [a.pos[0], a.pos[1]], state: this.proto.project(a.modules),
        modules: Object.fromEntries(Object.entries(a.modules).sort()),
        target: a.target === null ? null : this.idOf(a, a.target),
        task_index: a.taskIndex, waypoint: a.waypoint,
      })),
      // Equivalent mutant keyframe-carried-when-moved (mutants.json): a lifted object has always
      // moved by the next step's start (R203, R606 (d)), where keyframes are taken.
      objects: this.objects.map((o) => ({ id: o.id, position: [o.position[0], o.position[1]], status: o.delivered ? 'delivered' : (mutant('keyframe-carried-when-moved') ? o.moved : o.lifted) ? 'carried' : 'waiting' })),
    };
  }

  /** R504: the due messages in number order, each to its recipients in ascending id order. */
  deliver() {
    for (const a of this.agents) a.inbox = [];
    const due = this.pending.get(this.step) || [];
    this.pending.delete(this.step);
    if (mutant('delivery-newest-first')) due.reverse();
    for (const msg of due) {
      for (const r of msg.to) {
        this.agents[r].inbox.push(msg);
        this.deliveredPairs += 1;
        this.emit('message_delivered', { step: this.step, id: msg.id, kind: msg.kind, from: msg.from, to: r });
      }
    }
  }

  /** R404 / R606 (b): sense the own subarea's unfound objects within range, then file the inbox. */
  beginStep(a) {
    const r = mutant('sensor-range-short') ? this.world.r - 1 : this.world.r;
    a.sensed = this.proto.senses(a) ? a.own.filter((k) => !a.foundKeys.has(keyStr(k)) && dist(a.pos, [k[0], k[1]]) <= r) : [];
    for (const msg of a.inbox) this.proto.fileMessage(a, msg, this);
  }

  moveAgent(a, target) { a.pos = stepToward(a.pos, target, this.world.moves); }

  /** R606 (d), R804: every agent performs its motion state's activity; carried objects follow. */
  movePhase() {
    const moved = new Map();
    for (const a of this.agents) {
      const act = this.proto.activities[a.modules.motion];
      if (!act) continue;
      this.proto.activity(act, a, this);
      if (act === 'carry') {
        const k = keyStr(a.target);
        if (!moved.has(k)) moved.set(k, []);
        moved.get(k).push(a.id);
      }
    }
    for (const [k, carriers] of moved) {
      const o = this.byKey.get(k);
      const cells = new Set(carriers.map((c) => keyStr(this.agents[c].pos)));
      if (cells.size !== 1 || carriers.length < o.need || o.delivered) throw new Error(`object ${o.id} moved with carriers ${carriers} (R805)`);
      if (!o.moved) {
        o.moved = true;
        this.emit('object', { step: this.step, object: o.id, event: 'pickup', agents: carriers, position: [o.position[0], o.position[1]] });
      }
      const p = this.agents[carriers[0]].pos;
      o.position = [p[0], p[1]];
    }
  }

  doStep() {
    const k = this.options.keyframe_interval;
    const due = k && this.step % (mutant('keyframe-interval-double') ? 2 * k : k) === 0;
    const late = mutant('keyframe-after-delivery');
    if (due && !late) this.emit('keyframe', this.keyframe());
    this.deliver();
    if (due && late) this.emit('keyframe', this.keyframe());
    for (const a of this.agents) {
      this.beginStep(a);
      const order = mutant('module-order-comm-first') ? ['search', 'comm', 'motion'] : this.proto.modules;
      for (const m of order) this.runModule(a, m);
    }
    // R606 (c), R1823: settle; restart from the lowest id as soon as one agent's motion fires.
    for (let guard = 0; ; guard++) {
      let any = false;
      for (const a of this.agents) {
        if (this.runModule(a, 'motion') > 0) { any = true; if (!mutant('settle-whole-pass')) break; }
      }
      if (!any || mutant('settle-single-pass')) break;
      if (guard > 64 * this.n + 64) throw new Error('the settle phase did not reach a fixpoint');
    }
    this.movePhase();
    this.step += 1;
  }

  /** R901-R905: whether the run ends before the current step; if so, its verdict. */
  isOver() {
    if (this.agents.every((a) => this.proto.motionFinal.includes(a.modules.motion))) {
      const undelivered = this.objects.filter((o) => !o.delivered).map((o) => o.id);
      this.verdict = undelivered.length ? 'stranded' : 'finished';
      this.detail = undelivered.length ? { undelivered } : {};
      return true;
    }
    if (mutant('budget-inclusive') ? this.step >= this.budget : this.step > this.budget) {
      this.verdict = 'did_not_terminate';
      this.detail = { stuck: this.agents.filter((a) => !this.proto.motionFinal.includes(a.modules.motion)).map((a) => ({ agent: a.id, state: this.proto.project(a.modules), modules: { ...a.modules } })) };
      return true;
    }
    const d = this.proto.detectDeadlock ? this.proto.detectDeadlock(this) : this.detectDeadlock();
    if (d !== null) {
      this.verdict = 'deadlock';
      this.detail = d;
      return true;
    }
    return false;
  }

  /** R905: no message in flight and no unfinished agent active. */
  detectDeadlock() {
    if (this.pending.size > 0 || this.step === 0) return null;
    const live = this.agents.filter((a) => !this.proto.motionFinal.includes(a.modules.motion));
    if (live.length === 0 || live.some((a) => this.proto.isActive(a, this))) return null;
    return { waiting: live.map((a) => ({ agent: a.id, state: this.proto.project(a.modules), target: a.target === null ? null : this.idOf(a, a.target) })) };
  }

  run() {
    while (!this.isOver()) this.doStep();
    const k = this.options.keyframe_interval;
    if (mutant('keyframe-at-run-end') && k && this.step % k === 0) this.emit('keyframe', this.keyframe());
    const summary = this.summary();
    this.emit('summary', summary);
    return summary;
  }

  /** R1107: the summary record. */
  summary() {
    const agents = this.agents.map((a) => ({ id: a.id, cost: a.finishStep, state: this.proto.project(a.modules), ...this.proto.agentSummary(a, this) }));
    const costs = this.agents.filter((a) => a.finishStep !== null).map((a) => a.finishStep);
    const out = {
      verdict: this.verdict,
      terminated: this.verdict === 'finished',
      makespan: this.verdict === 'finished' ? (mutant('summary-makespan-min') ? Math.min(...costs) : Math.max(...costs)) : null,
      steps: mutant('summary-steps-last-step') ? this.step - 1 : this.step,
      budget: this.budget,
      protocol: this.options.protocol,
      objects: this.objects.length,
      delivered: this.objects.filter((o) => o.delivered).length,
      messages: { sent: this.sent, delivered: mutant('summary-delivered-counts-messages') ? this.sent : this.deliveredPairs },
      agents,
      ...this.proto.runSummary(this),
    };
    if (Object.keys(this.detail).length > 0) out.detail = this.detail;
    return out;
  }
}

module.exports = { Engine };
