// The run level (CONFORMANCE.md R1813-R1817) and the agent level (R1820-R1827).
'use strict';

const fs = require('fs');
const path = require('path');
const { mutant } = require('./mutant');
const W = require('./world');
const { Engine } = require('./engine');
const { writeTrace } = require('./trace');
const { PROTOCOLS } = require('./protocols');
const { AgentSession } = require('./agent');

const { BadInput, Unsupported, isPlainObject, integer, exactKeys } = W;

// R1804, R1879, R1880, R1828: the protocols of the run level, and those the agent level plays.
const AGENT_PROTOCOLS = ['ccp', 'ccp-coordinator', 'ccp-batch', 'hcp'];
const FEATURES = [...Object.keys(PROTOCOLS).map((p) => `protocol:${p}`), ...AGENT_PROTOCOLS.map((p) => `agent:${p}`)];

/** R1813, R1302, R1403: the run options: a known protocol, a keyframe interval, the protocol's options. */
function parseOptions(o) {
  if (!isPlainObject(o)) throw new BadInput('options: must be an object');
  if (!(o.protocol in PROTOCOLS)) throw new Unsupported(`options.protocol: ${JSON.stringify(o.protocol)} is not a protocol this implementation knows`);
  const proto = PROTOCOLS[o.protocol];
  const known = ['protocol', 'keyframe_interval', 'protocol_options'];
  for (const k of Object.keys(o)) if (!known.includes(k)) throw new BadInput(`options.${k}: is not a known field`);
  const kf = 'keyframe_interval' in o ? integer(o.keyframe_interval, 'options.keyframe_interval', 1, 1e9) : 100;
  const extra = 'protocol_options' in o && o.protocol_options !== null ? o.protocol_options : {};
  if (!isPlainObject(extra)) throw new BadInput('options.protocol_options: must be an object');
  const popts = proto.parseOptions ? proto.parseOptions(extra) : (() => {
    for (const k of Object.keys(extra)) throw new BadInput(`options.protocol_options.${k}: ${o.protocol} takes no options (R1403)`);
    return {};
  })();
  const budget = null;
  return { protocol: o.protocol, keyframe_interval: kf, options: popts, budget };
}

/** R1813: run the scenario to its verdict and write the trace at the given path. */
async function run(req) {
  exactKeys(req, 'request', ['id', 'type', 'scenario', 'options', 'trace']);
  const world = W.parseScenario(req.scenario);
  const options = parseOptions(req.options);
  if (typeof req.trace !== 'string' || !path.isAbsolute(req.trace)) throw new BadInput('trace: must be an absolute path');
  const proto = PROTOCOLS[options.protocol];
  const engine = new Engine(world, proto, options);
  if (options.budget !== null) engine.budget = options.budget;
  const summary = engine.run();
  const runConfig = {
    format: 'ostlab-trace/2',
    scenario: 'scenario.json',
    protocol: options.protocol,
    // TRACE.md R1205: the options exactly as given, a default given included (the mutant leaves defaults out).
    options: { protocol: options.protocol, keyframe_interval: options.keyframe_interval, budget: options.budget,
      options: mutant('run-config-drops-defaults') ? Object.fromEntries(Object.entries(options.options)
        .filter(([k, v]) => !((k === 'deadlock' && v === 'priority') || (k === 'batch_size' && v === 4)))) : options.options },
    engine: 'js-coordination',
    seed: req.scenario.seed === undefined ? null : req.scenario.seed,
    spec_version: '2.0.0',
    ostlab_version: 'js-coordination 2.0.0',
  };
  await writeTrace(req.trace, { runConfig, scenario: req.scenario, keyframeInterval: options.keyframe_interval, events: engine.events, summary });
  return { trace: mutant('run-reply-other-path') ? `${req.trace}.x` : req.trace };
}

const sessions = new Map();

/** R1821-R1825: the agent level's requests, one session per (session, agent). */
function agent(req) {
  const sid = `${req.session}/${req.agent}`;
  if (req.type === 'agent_start') {
    exactKeys(req, 'request', ['id', 'type', 'session', 'agent', 'protocol', 'world'], ['protocol_options']);
    if (!AGENT_PROTOCOLS.includes(req.protocol) && !mutant('agent-unknown-protocol-accepted')) {
      throw new Unsupported(`protocol: ${JSON.stringify(req.protocol)} is not a protocol this implementation knows`);
    }
    const proto = PROTOCOLS[req.protocol] || PROTOCOLS.ccp;
    if (req.protocol_options !== undefined) {
      if (!isPlainObject(req.protocol_options)) throw new BadInput('protocol_options: must be an object');
      // R1828: an unknown scheme, an option that does not apply or a bad value is bad_input.
      if (proto.parseOptions && !(req.protocol === 'hcp' && mutant('agent-hcp-options-unchecked'))) proto.parseOptions(req.protocol_options);
      else if (Object.keys(req.protocol_options).length) throw new BadInput(`protocol_options: ${req.protocol} takes no options (R1403)`);
    }
    sessions.set(sid, new AgentSession(req, proto));
    return {};
  }
  const s = sessions.get(sid);
  if (!s) throw new BadInput(`session ${req.session} agent ${req.agent}: was not started`);
  if (req.type === 'agent_end') { sessions.delete(sid); return {}; }
  if (req.type === 'agent_step') return s.handleStep(req);
  return s.handleSettle(req);
}

module.exports = { run, agent, FEATURES, parseOptions };
