"""The corpus's coverage vectors (CONFORMANCE.md R1869-R1876): every protocol, the scenario space, and
invalid traces that test the run level's validator.

``build_corpus`` (``vectors.py``) appends what this module returns; the vectors of ``vectors.py``
keep their bytes.  Every scenario here was chosen because its reference run exercises something
the earlier vectors did not (the coverage test recomputes what each vector covers, R1876).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any, Callable

from ..spec.scenario import generate_scenario, parse_scenario, scenario_to_json
from ..spec.world import Area

__all__ = ["RUN_COVERAGE", "AGENT_COVERAGE", "INVALID_TRACES", "build_coverage_vectors", "get_world", "make_agent_vector",
           "make_run_vector", "build_named_vectors"]


def _scenario(n: int, m: int, seed: int, nmax: int, w: int, h: int, *, r: int = 1, lat: int = 1,
              base: tuple[int, int] = (0, 0), partition: tuple[int, int] | None = None, **world: Any):
    """A generated scenario; ``world`` passes ``moves``, ``start`` and ``sweep`` on (R105, R221, R222)."""
    s = generate_scenario(agents=n, objects=m, seed=seed, nmax=nmax, area=Area(w, h), base=base, sensor_range=r,
                          latency=lat, **world)
    if partition is None:
        return s
    data = scenario_to_json(s)
    data["partition"] = {"cols": partition[0], "rows": partition[1]}
    return parse_scenario(data)


#: R1873: run vectors: (name, description, protocol, protocol options, scenario arguments, keyframe interval).
RUN_COVERAGE: list[tuple[str, str, str, dict, dict, int]] = [
    ("ccp-coordinator", "ccp-coordinator (R1401-R1419): one agent computes the schedule and sends it",
     "ccp-coordinator", {}, dict(n=3, m=4, seed=1, nmax=2, w=10, h=8), 10),
    ("ccp-batch", "ccp-batch with batch size 2 (R1420-R1429): coordination in batches during the search",
     "ccp-batch", {"batch_size": 2}, dict(n=3, m=4, seed=1, nmax=2, w=10, h=8), 10),
    ("hcp-deadlock-none", "HCP without deadlock handling (R1330): requests wait for each other and the run "
     "deadlocks", "hcp", {"deadlock": "none"}, dict(n=3, m=5, seed=6, nmax=3, w=10, h=8), 20),
    ("hcp-deadlock-priority", "HCP, deadlock scheme priority (R1331): outranked requests are abandoned",
     "hcp", {"deadlock": "priority"}, dict(n=3, m=5, seed=8, nmax=3, w=10, h=8), 20),
    ("hcp-deadlock-timeout", "HCP, deadlock scheme timeout (R1332): requests time out and requesters back off",
     "hcp", {"deadlock": "timeout"}, dict(n=3, m=5, seed=13, nmax=3, w=10, h=8), 25),
    ("hcp-partner-metric", "HCP partner choice where Chebyshev and Manhattan distance rank the offers "
     "differently, with a distance tie decided by id (R1323); latency 2", "hcp", {"deadlock": "priority"},
     dict(n=4, m=5, seed=0, nmax=3, w=10, h=8, lat=2), 20),
    ("partition-2x2-range-0", "N=4 in a 2x2 partition (R401), sensor range 0 (an agent senses its own cell)",
     "ccp", {}, dict(n=4, m=5, seed=2, nmax=2, w=8, h=6, r=0), 10),
    ("partition-3x2-range-2-base", "N=6 in a 3x2 partition, sensor range 2, base at (5, 3); one agent finds "
     "several objects in one step", "ccp", {}, dict(n=6, m=8, seed=0, nmax=3, w=12, h=8, r=2, base=(5, 3)), 10),
    ("partition-5x2-latency-3", "N=10 in a 5x2 partition, latency 3, base at the far corner", "ccp", {},
     dict(n=10, m=6, seed=3, nmax=3, w=20, h=8, lat=3, base=(19, 7)), 25),
    ("explicit-partition", "an explicit 4x1 partition instead of R401's 2x2", "ccp", {},
     dict(n=4, m=5, seed=4, nmax=2, w=12, h=6, partition=(4, 1)), 10),
    ("same-step-same-cell", "two objects delivered in the same step at the same cell; selection, Opt and "
     "assignment ties decide (R704, R705)", "ccp", {}, dict(n=3, m=6, seed=52, nmax=2, w=8, h=6), 10),
    ("hcp-does-not-terminate", "HCP under timeout whose requests keep timing out: the step budget ends the run "
     "(R903, R1350; verdict did_not_terminate, the summary's detail names the stuck agents)", "hcp",
     {"deadlock": "timeout"}, dict(n=3, m=4, seed=58, nmax=3, w=6, h=6), 50),
    ("hcp-timeout-and-backoff-given", "HCP under timeout with the timeout and backoff given (R1332, R1333)",
     "hcp", {"deadlock": "timeout", "timeout": 6, "backoff": 2}, dict(n=3, m=5, seed=13, nmax=3, w=10, h=8), 25),
    ("hcp-3x2-range-2", "HCP (priority) with N=6 in a 3x2 partition and sensor range 2", "hcp",
     {"deadlock": "priority"}, dict(n=6, m=6, seed=1, nmax=3, w=12, h=8, r=2), 20),
    ("ccp-batch-size-1-latency-2", "ccp-batch with batch size 1 and latency 2: a batch per announced object",
     "ccp-batch", {"batch_size": 1}, dict(n=3, m=5, seed=2, nmax=2, w=10, h=8, lat=2), 20),
    ("ccp-batch-size-3-range-2", "ccp-batch with batch size 3, N=4 in a 2x2 partition, sensor range 2",
     "ccp-batch", {"batch_size": 3}, dict(n=4, m=7, seed=5, nmax=3, w=12, h=8, r=2), 20),
    ("ccp-coordinator-2x2-latency-3", "ccp-coordinator with N=4 in a 2x2 partition and latency 3",
     "ccp-coordinator", {}, dict(n=4, m=5, seed=2, nmax=3, w=8, h=6, lat=3), 20),
]

#: R1874: agent vectors: (name, description, scenario arguments, played agents[, protocol: ccp]).
AGENT_COVERAGE: list[tuple] = [
    ("partition-2x2-range-0", "N=4 in a 2x2 partition, sensor range 0; the implementation plays agent 3",
     dict(n=4, m=5, seed=2, nmax=2, w=8, h=6, r=0), [3]),
    ("range-2-several-found", "N=6, sensor range 2, base (5, 3): several objects found in one step; the "
     "implementation plays agents 1 and 4", dict(n=6, m=8, seed=0, nmax=3, w=12, h=8, r=2, base=(5, 3)), [1, 4]),
    ("latency-3-explicit-partition", "latency 3 and an explicit 4x1 partition; the implementation plays agent 0",
     dict(n=4, m=5, seed=4, nmax=2, w=12, h=6, lat=3, partition=(4, 1)), [0]),
    ("same-step-same-cell", "two objects delivered in one step at one cell; the implementation plays agent 2",
     dict(n=3, m=6, seed=52, nmax=2, w=8, h=6), [2]),
    ("coordinator-plays-0", "ccp-coordinator (R1410-R1415): the implementation plays the coordinator, agent 0",
     dict(n=3, m=4, seed=1, nmax=2, w=10, h=8), [0], "ccp-coordinator"),
    ("coordinator-plays-others", "ccp-coordinator, latency 2: the implementation plays agents 1 and 2, which "
     "send selections to agent 0 and apply its results", dict(n=3, m=5, seed=3, nmax=3, w=10, h=8, lat=2), [1, 2],
     "ccp-coordinator"),
    ("batch-plays-0", "ccp-batch with batch size 2 (R1420-R1428, R1880): the implementation plays agent 0",
     dict(n=3, m=4, seed=1, nmax=2, w=10, h=8), [0], "ccp-batch", {"batch_size": 2}),
    ("batch-size-1-plays-two", "ccp-batch with batch size 1 and latency 2: the implementation plays agents 1 "
     "and 2", dict(n=3, m=5, seed=2, nmax=2, w=10, h=8, lat=2), [1, 2], "ccp-batch", {"batch_size": 1}),
    # R1856: HCP under every deadlock scheme, the played agents requesting, offering and accepted as partners.
    ("hcp-none-requester-and-partner", "HCP, deadlock none (R1828): the implementation plays agents 0 and 2, which "
     "request help, offer and are accepted; a partner choice where Chebyshev and Manhattan distance differ "
     "(R1323)", dict(n=3, m=5, seed=11, nmax=3, w=10, h=8), [0, 2], "hcp", {"deadlock": "none"}),
    ("hcp-none-deadlock", "HCP, deadlock none: the run deadlocks with the implementation playing requester 0 and "
     "its partner 1; the harness's account of them decides the deadlock and its wait-for detail (R1854)",
     dict(n=3, m=5, seed=13, nmax=3, w=10, h=8), [0, 1], "hcp", {"deadlock": "none"}),
    ("hcp-priority-outranked", "HCP, deadlock priority: played agent 1 is outranked and abandons its request, "
     "backs off and requests again (R1331); played agent 0 is accepted and then dismissed",
     dict(n=4, m=5, seed=2, nmax=3, w=10, h=8), [0, 1], "hcp", {"deadlock": "priority"}),
    ("hcp-defaults-abandon-order", "HCP with no protocol options (priority, R1828's defaults), latency 2: played "
     "agent 1 abandons with partners and unanswered offers (R1326) and takes late offers",
     dict(n=4, m=8, seed=34, nmax=4, w=12, h=8, lat=2), [1, 2], "hcp"),
    ("hcp-timeout-requester-and-partner", "HCP, deadlock timeout with the default timeout and backoff computed "
     "from the world (R1828): played agent 1's requests time out and it backs off (R1332); played agent 2 is "
     "dismissed", dict(n=3, m=5, seed=24, nmax=3, w=10, h=8), [1, 2], "hcp", {"deadlock": "timeout"}),
    ("hcp-timeout-given-plays-everyone", "HCP, deadlock timeout with timeout 6 and backoff 2 given: the "
     "implementation plays every agent", dict(n=3, m=5, seed=13, nmax=3, w=10, h=8), [0, 1, 2], "hcp",
     {"deadlock": "timeout", "timeout": 6, "backoff": 2}),
    ("hcp-offer-by-stamp", "HCP (priority, no options): played agent 2 holds two requests whose stamps rank "
     "opposite to the requesters' ids and offers to the smaller stamp (R1322); it is also outranked",
     dict(n=4, m=6, seed=13, nmax=3, w=12, h=8), [2], "hcp"),
    # The run vectors' HCP scenarios with the roles hcpjs's agent-only mutants need (board 03:00).
    ("hcp-none-run-006", "HCP, deadlock none, run/006's scenario (a deadlock from step 11): the implementation "
     "plays requester 0 and the offerer 1 it accepts", dict(n=3, m=5, seed=6, nmax=3, w=10, h=8), [0, 1], "hcp",
     {"deadlock": "none"}),
    ("hcp-priority-run-007-plays-everyone", "HCP, deadlock priority, run/007's scenario: the implementation plays "
     "every agent (returning to the sweep, two answers in one step, an outranked requester)",
     dict(n=3, m=5, seed=8, nmax=3, w=10, h=8), [0, 1, 2], "hcp", {"deadlock": "priority"}),
    ("hcp-timeout-run-008-plays-2", "HCP, deadlock timeout with the defaults, run/008's scenario: the "
     "implementation plays agent 2, which finds two objects in one step and times out",
     dict(n=3, m=5, seed=13, nmax=3, w=10, h=8), [2], "hcp", {"deadlock": "timeout"}),
    ("hcp-offer-by-stamp-plays-1", "HCP with no options, run/js-001's scenario: the implementation plays agent 1, "
     "whose request priority decides (R1331)", dict(n=4, m=6, seed=13, nmax=3, w=12, h=8), [1], "hcp"),
    ("hcp-timeout-budget-plays-0", "HCP, deadlock timeout, run/015's scenario: requests for one object time out "
     "again and again (each back-off longer, R1332) until the step budget ends the run (did_not_terminate, "
     "R1350); the implementation plays agent 0", dict(n=3, m=4, seed=58, nmax=3, w=6, h=6), [0], "hcp",
     {"deadlock": "timeout"}),
]


def get_world(s) -> dict:
    """R1821, R1834: what an agent knows a priori of scenario ``s`` (the partition always given, R401;
    ``moves``, ``start`` and ``sweep`` only when they are not the defaults, as R223)."""
    cols, rows = s.partition_shape
    world = {"area": {"width": s.area.width, "height": s.area.height}, "agents": s.agents, "base": list(s.base),
             "sensor_range": s.sensor_range, "latency": s.latency, "partition": {"cols": cols, "rows": rows}}
    for name, default in (("moves", 8), ("start", "base"), ("sweep", "long")):
        if getattr(s, name) != default:
            world[name] = getattr(s, name)
    return world


def _options(protocol: str, popts: dict, kf: int) -> dict:
    out: dict[str, Any] = {"protocol": protocol, "keyframe_interval": kf}
    if popts:
        out["protocol_options"] = dict(popts)
    return out


def _record(scenario, options: dict, sink_filter: Callable | None = None, writer_patch: Callable | None = None
            ) -> tuple[bytes, list, dict]:
    """Run the reference and record its trace; ``sink_filter`` edits the event list before writing."""
    from ..recording import build_run_config
    from ..refimpl.engine import run_scenario
    from ..runner import RunRequest
    from ..spec.events import ListSink
    from ..traces import TraceWriter, open_trace
    from .run_level import get_run_options

    request = RunRequest(scenario, get_run_options(options))
    sink = ListSink()
    result = run_scenario(request.scenario, request.options, sink)
    events = list(sink.events)
    if sink_filter is not None:
        events = sink_filter(events)
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "t.mcap")
        restore = writer_patch() if writer_patch is not None else None
        try:
            writer = TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(scenario),
                                 keyframe_interval=request.options.keyframe_interval)
            for topic, step, record in events:
                writer.emit(topic, step, record)
            if restore is not None and getattr(restore, "drop_summary", False):
                writer._summary = None
            writer.close()
        finally:
            if restore is not None:
                restore()
        raw = Path(path).read_bytes()
        if sink_filter is not None or writer_patch is not None:  # an invalid trace (R1870): never decoded here,
            return raw, [], result.summary                         # its records may break R1234 on purpose
        with open_trace(path) as reader:
            decoded = list(reader.events())
    return raw, decoded, result.summary


def _expect(events: list, summary: dict) -> dict:
    scheds = [r for t, _, r in events if t == "schedule" and r["agent"] == 0]
    return {"verdict": summary["verdict"], "makespan": summary["makespan"],
            "schedule": scheds[-1]["schedule"] if scheds else None,
            "schedule_makespan": scheds[-1]["makespan"] if scheds else None}


def make_run_vector(vid: str, desc: str, protocol: str, popts: dict, sargs: dict, kf: int,
                    rules: list[str]) -> tuple[dict, bytes]:
    """R1813-R1814: one run vector recorded by the reference engine, and its trace's bytes."""
    from .checks import compute_events_digest

    s = _scenario(**sargs)
    options = _options(protocol, popts, kf)
    raw, events, summary = _record(s, options)
    return {
        "id": vid, "level": "run", "kind": "positive", "description": desc, "rules": rules,
        "requires": [f"protocol:{protocol}"],
        "request": {"type": "run", "scenario": scenario_to_json(s), "options": options},
        "files": [{"file": vid + ".mcap", "sha256": hashlib.sha256(raw).hexdigest()}],
        "expect": {"trace": vid + ".mcap", "digest": compute_events_digest(events), **_expect(events, summary)},
    }, raw


def build_named_vectors(levels: tuple[str, ...], group: str, runs: list[tuple], agents: list[tuple],
                        run_rules: list[str], agent_rules: list[str]) -> tuple[list[dict], dict[str, bytes]]:
    """(vectors, blobs) ``run/<group>-NNN-<name>`` and ``agent/<group>-NNN-<name>`` for the levels asked; each
    run entry is ``(name, description, protocol, protocol options, scenario arguments, keyframe interval[,
    rules])``, each agent entry the same with the played agents instead of the interval."""
    vectors: list[dict] = []
    blobs: dict[str, bytes] = {}
    if "run" in levels:
        for k, (name, desc, protocol, popts, sargs, kf, *rules) in enumerate(runs, start=1):
            vid = f"run/{group}-{k:03d}-{name}"
            vector, blobs[vid + ".mcap"] = make_run_vector(vid, desc, protocol, popts, sargs, kf,
                                                           run_rules + [r for more in rules for r in more])
            vectors.append(vector)
    if "agent" in levels:
        vectors += [make_agent_vector(f"agent/{group}-{k:03d}-{name}", desc, protocol, popts, sargs, played,
                                      agent_rules + [r for more in rules for r in more])
                    for k, (name, desc, protocol, popts, sargs, played, *rules) in enumerate(agents, start=1)]
    return vectors, blobs


def _run_vectors(first: int) -> tuple[list[dict], dict[str, bytes]]:
    out, blobs = [], {}
    for k, (name, desc, protocol, popts, sargs, kf) in enumerate(RUN_COVERAGE, start=first):
        vid = f"run/{k:03d}-{name}"
        vector, blobs[vid + ".mcap"] = make_run_vector(vid, desc, protocol, popts, sargs, kf,
                                                       ["R1813", "R1814", "R1873"])
        out.append(vector)
    return out, blobs


def _agent_vectors(first: int) -> list[dict]:
    out = [make_agent_vector(f"agent/{k:03d}-{name}", desc, rest[0] if rest else "ccp",
                             rest[1] if len(rest) > 1 else {}, sargs, played,
                             ["R1820", "R1828", "R1855", "R1856"] if rest and rest[0] == "hcp"
                             else ["R1820", "R1827", "R1874"])
           for k, (name, desc, sargs, played, *rest) in enumerate(AGENT_COVERAGE, start=first)]
    s = generate_scenario(agents=2, objects=1, seed=0, nmax=1, area=Area(6, 4))
    out.append({"id": "negative/agent-002-hcp-unknown-deadlock-scheme", "level": "agent", "kind": "negative",
                "description": "an HCP agent with a deadlock scheme SPEC.md R1302 does not have is refused",
                "rules": ["R1812", "R1828"], "requires": ["protocol:hcp", "agent:hcp"],
                "request": {"type": "agent_start", "session": 0, "agent": 0, "protocol": "hcp", "world": get_world(s),
                            "protocol_options": {"deadlock": "no-such-scheme"}},
                "expect": {"error": "bad_input"}})
    return out


def make_agent_vector(vid: str, desc: str, protocol: str, popts: dict, sargs: dict, played: list[int],
                      rules: list[str]) -> dict:
    """R1820, R1827: one agent vector, its expectations from the reference run of the whole scenario."""
    from ..refimpl.engine import run_scenario
    from ..spec.events import ListSink
    from .run_level import get_run_options

    s = _scenario(**sargs)
    sink = ListSink()
    result = run_scenario(s, get_run_options(_options(protocol, popts, 100)), sink)
    from .checks import compute_events_digest

    requires = ["protocol:ccp"] if protocol == "ccp" else [f"protocol:{protocol}", f"agent:{protocol}"]
    return {
        "id": vid, "level": "agent", "kind": "positive", "description": desc,
        "rules": rules, "requires": requires, "protocol": protocol,
        "scenario": scenario_to_json(s), "world": get_world(s), "agents": played,
        "expect": {**_expect(sink.events, result.summary), "digest": compute_events_digest(sink.events)},
        **({"protocol_options": dict(popts)} if popts else {}),
    }


def _negative_run_vectors(first: int) -> list[dict]:
    """R1817, R1875: more scenarios a run must refuse."""
    good = scenario_to_json(generate_scenario(agents=2, objects=2, seed=1, nmax=2, area=Area(8, 4)))
    twin = json.loads(json.dumps(good))
    twin["objects"].append(dict(twin["objects"][0]))
    bad_option = _options("hcp", {"deadlock": "sometimes"}, 10)
    cases = [
        ("duplicate-object-attributes", "two objects with the same attributes (location, destination, n) are "
         "one object (R301)", twin, _options("ccp", {}, 10), "bad_input"),
        ("unknown-protocol-option", "an HCP deadlock scheme that does not exist (R1302)", good, bad_option,
         "bad_input"),
    ]
    return [{"id": f"negative/run-{k:03d}-{name}", "level": "run", "kind": "negative", "description": desc,
             "rules": ["R1812", "R1875"], "requires": [f"protocol:{opts['protocol']}"],
             "request": {"type": "run", "scenario": scen, "options": opts}, "expect": {"error": code}}
            for k, (name, desc, scen, opts, code) in enumerate(cases, start=first)]


# -- invalid traces (R1870-R1872) ------------------------------------------------------------------

def _edit_first(events: list, pred: Callable[[int, tuple], bool], edit: Callable[[list, int], None]) -> list:
    out = list(events)
    for i, e in enumerate(out):
        if pred(i, e):
            edit(out, i)
            return out
    raise AssertionError("no event to edit")  # the base run lacks what the invalid trace needs


def _late_delivery(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, deliver_at=r["deliver_at"] + 1))
    return _edit_first(ev, lambda i, e: e[0] == "message_sent", edit)


def _swapped_deliveries(ev: list) -> list:
    def edit(out, i):
        out[i], out[i + 1] = out[i + 1], out[i]
    return _edit_first(ev, lambda i, e: e[0] == "message_delivered" and i + 1 < len(ev)
                       and ev[i + 1][0] == "message_delivered" and ev[i + 1][1] == e[1]
                       and ev[i + 1][2]["id"] != e[2]["id"], edit)


def _renumbered(ev: list) -> list:
    ids = {}
    out = []
    for t, s, r in ev:
        if t == "message_sent":
            ids[r["id"]] = r["id"] + 1
            r = dict(r, id=r["id"] + 1)
        elif t == "message_delivered":
            r = dict(r, id=ids[r["id"]])
        out.append((t, s, r))
    return out


def _missing_keyframe(ev: list) -> list:
    return _edit_first(ev, lambda i, e: e[0] == "keyframe" and e[1] > 0, lambda out, i: out.pop(i))


def _moved_agent_in_keyframe(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        agents = [dict(a) for a in r["agents"]]
        x, y = agents[1]["position"]
        agents[1]["position"] = [x + 1 if x == 0 else x - 1, y]
        out[i] = (t, s, dict(r, agents=agents))
    return _edit_first(ev, lambda i, e: e[0] == "keyframe" and e[1] > 0, edit)


def _no_summary(ev: list) -> list:
    return [e for e in ev if e[0] != "summary"]


def _summary_counts_messages(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, messages={"sent": r["messages"]["sent"], "delivered": r["messages"]["sent"]}))
    return _edit_first(ev, lambda i, e: e[0] == "summary", edit)


def _summary_objects_reversed(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        agents = [dict(a) for a in r["agents"]]
        j = next(k for k, a in enumerate(agents) if len(a["objects"]) > 1)
        agents[j]["objects"] = agents[j]["objects"][::-1]
        out[i] = (t, s, dict(r, agents=agents))
    return _edit_first(ev, lambda i, e: e[0] == "summary", edit)


def _delivery_after_turns(ev: list) -> list:
    """The last delivery of a step reported after the agents' first event of that step."""
    def edit(out, i):
        out[i], out[i + 1] = out[i + 1], out[i]
    return _edit_first(ev, lambda i, e: e[0] == "message_delivered" and i + 1 < len(ev)
                       and ev[i + 1][0] not in ("message_delivered", "keyframe") and ev[i + 1][1] == e[1], edit)


def _agents_out_of_order(ev: list) -> list:
    """Agent 1's first comm row of a step reported before agent 0's (phase (b) runs agents in id order)."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "fsa" and r["agent"] == 0 and r["module"] == "comm":
            j = next((k for k in range(i + 1, len(out)) if out[k][1] == s and out[k][0] == "fsa"
                      and out[k][2]["agent"] == 1 and out[k][2]["module"] == "comm"), None)
            if j is not None:
                out.insert(i, out.pop(j))
                return out
    raise AssertionError("no step where agents 0 and 1 both fire comm rows")


def _missing_realization(ev: list) -> list:
    def edit(out, i):
        out.pop(i)
    return _edit_first(ev, lambda i, e: e[0] == "fsa" and e[2]["module"] == "agent" and e[1] > 0, edit)


def _wrong_selection_payload(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, payload=dict(r["payload"], object=(r["payload"]["object"] + 1) % 4)))
    return _edit_first(ev, lambda i, e: e[0] == "message_sent" and e[2]["kind"] == "select", edit)


def _target_changed_on_reach(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, target=(r["target"] + 1) % 4))
    return _edit_first(ev, lambda i, e: e[0] == "fsa" and e[2]["module"] == "motion" and e[2]["event"] == "reach",
                       edit)


def _delivered_beside(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        x, y = r["position"]
        out[i] = (t, s, dict(r, position=[x + 1 if x == 0 else x - 1, y]))
    return _edit_first(ev, lambda i, e: e[0] == "object" and e[2]["event"] == "delivered", edit)


def _schedule_not_the_decisions(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        sched = [dict(x) for x in r["schedule"]]
        sched[0]["start"] += 1
        out[i] = (t, s, dict(r, schedule=sched))
    return _edit_first(ev, lambda i, e: e[0] == "schedule", edit)


def _record_step_differs(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, step=s + 1))
    return _edit_first(ev, lambda i, e: e[0] == "object" and e[2]["event"] == "pickup", edit)


def _fsa_without_from(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, {k: v for k, v in r.items() if k != "from"})
    return _edit_first(ev, lambda i, e: e[0] == "fsa" and e[1] > 0, edit)


class _Patch:
    def __init__(self, undo: Callable[[], None], drop_summary: bool = False):
        self.undo = undo
        self.drop_summary = drop_summary

    def __call__(self) -> None:
        self.undo()


def _patch_writer(attr: str, value: Any) -> Callable[[], _Patch]:
    def apply() -> _Patch:
        from ..traces import writer

        old = getattr(writer, attr)
        setattr(writer, attr, value)
        return _Patch(lambda: setattr(writer, attr, old))
    return apply


def _run_config_options(options: dict) -> Callable[[], _Patch]:
    """A writer whose run configuration records ``options`` as the protocol options given (R1205)."""
    def apply() -> _Patch:
        from ..traces import writer

        old = writer.TraceWriter.__init__

        def init(self, path, *, run_config, **kw):
            config = dict(run_config, options=dict(run_config["options"], options=dict(options)))
            old(self, path, run_config=config, **kw)
        writer.TraceWriter.__init__ = init
        return _Patch(lambda: setattr(writer.TraceWriter, "__init__", old))
    return apply


def _library_is_a_version() -> _Patch:
    from ..traces import writer

    writer.TraceWriter.library = "mcap-python 1.2.3"
    return _Patch(lambda: setattr(writer.TraceWriter, "library", None))


def _no_summary_metadata() -> _Patch:
    return _Patch(lambda: None, drop_summary=True)


def _channels_reversed() -> _Patch:
    from ..traces import writer

    return _patch_writer("TOPICS", tuple(reversed(writer.TOPICS)))()


def _other_scenario_writer(base_args: dict) -> Callable[[], _Patch]:
    def apply() -> _Patch:
        from ..traces import writer

        old = writer.TraceWriter.__init__
        other = scenario_to_json(_scenario(**dict(base_args, seed=base_args["seed"] + 1)))

        def init(self, path, *, run_config, scenario_json, keyframe_interval, **kw):
            old(self, path, run_config=run_config, scenario_json=other, keyframe_interval=keyframe_interval, **kw)
        writer.TraceWriter.__init__ = init
        return _Patch(lambda: setattr(writer.TraceWriter, "__init__", old))
    return apply


#: The run the invalid traces are made from: N=3 with joint lifts, keyframes every 5 steps.
INVALID_BASE = dict(n=3, m=4, seed=11, nmax=3, w=12, h=8)
INVALID_KF = 5

#: R1870: (name, the rule it breaks, description, event edit, writer patch).
INVALID_TRACES: list[tuple[str, str, str, Callable | None, Callable | None]] = [
    ("late-delivery", "R503", "a message due one step late (deliver_at = step + latency + 1)", _late_delivery, None),
    ("deliveries-out-of-order", "R504", "two deliveries of one step in the wrong number order", _swapped_deliveries,
     None),
    ("messages-numbered-from-1", "R504", "messages numbered from 1 instead of 0", _renumbered, None),
    ("missing-keyframe", "R1106", "the keyframe of step 5 is missing", _missing_keyframe, None),
    ("keyframe-agent-moved", "R1106", "a keyframe puts agent 1 one cell off where the events lead it",
     _moved_agent_in_keyframe, None),
    ("no-summary", "R1107", "the run ends without a summary", _no_summary, None),
    ("summary-counts-messages-delivered", "R1107", "summary messages.delivered counts messages, not (message, "
     "recipient) pairs", _summary_counts_messages, None),
    ("summary-objects-reversed", "R1107", "an agent's summary objects in reverse schedule order",
     _summary_objects_reversed, None),
    ("delivery-after-a-transition", "R1108", "a delivery reported after a module transition of its step",
     _delivery_after_turns, None),
    ("agents-out-of-order", "R1108", "agent 1's comm row reported before agent 0's in phase (b)",
     _agents_out_of_order, None),
    ("missing-global-transition", "R605", "a realizing row without its agent transition", _missing_realization,
     None),
    ("select-names-another-object", "R501", "a select message names another object than its sender's "
     "decision lists", _wrong_selection_payload, None),
    ("target-changes-on-reach", "R1102", "a motion reach row records another target", _target_changed_on_reach,
     None),
    ("delivered-beside-the-destination", "R1104", "a delivery recorded one cell off the destination",
     _delivered_beside, None),
    ("schedule-not-the-decisions", "R1105", "a schedule record whose first entry starts a step later than the "
     "decision that made it", _schedule_not_the_decisions, None),
    ("record-step-differs", "R1101", "a pickup record whose step field is not the step it is logged in",
     _record_step_differs, None),
    ("fsa-without-from", "R1204", "an fsa record without its from field (it breaks spec/schemas/fsa.json)",
     _fsa_without_from, None),
    ("run-config-options-not-the-requests", "R1205", "the run configuration records a protocol option the request "
     "did not give", None, _run_config_options({"batch_size": 4})),
    ("channels-in-another-order", "R1204", "the channels registered in reverse order (ids no longer fixed by the "
     "topic)", None, _channels_reversed),
    ("no-summary-metadata", "R1207", "the summary event is there but not the ostlab.summary metadata", None,
     _no_summary_metadata),
    ("library-is-a-version", "R1202", "the header's library string names a library version",
     None, _library_is_a_version),
    ("other-scenario-attached", "R1205", "the scenario.json attachment is another scenario than the one sent", None,
     _other_scenario_writer(INVALID_BASE)),
]


#: R1870: the HCP run some invalid traces are made from (deadlock scheme priority, partners by metric).
INVALID_BASE_HCP = dict(n=4, m=5, seed=0, nmax=3, w=10, h=8, lat=2)


def _wrong_stamp(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        stamp = list(r["payload"]["stamp"])
        out[i] = (t, s, dict(r, payload=dict(r["payload"], stamp=[stamp[0] + 1, stamp[1]])))
    return _edit_first(ev, lambda i, e: e[0] == "message_sent" and e[2]["kind"] == "help", edit)


#: R1870: invalid traces of the HCP base: (name, rule, description, event edit, writer patch).
INVALID_TRACES_HCP: list[tuple[str, str, str, Callable | None, Callable | None]] = [
    ("help-stamp-off-by-one", "R1321", "a help request stamped one step after its object was found", _wrong_stamp,
     None),
]


def _found_a_step_late(ev: list) -> list:
    """The first find after step 0 reported in the next step (after that step's deliveries)."""
    out = list(ev)
    i = next(i for i, e in enumerate(out) if e[0] == "object" and e[2]["event"] == "found" and e[1] > 0)
    t, s, r = out.pop(i)
    nxt = [k for k in range(i, len(out)) if out[k][1] == s + 1]
    j = next((k for k in nxt if out[k][0] not in ("keyframe", "message_delivered")), nxt[-1] + 1 if nxt else
             next(k for k in range(i, len(out)) if out[k][1] > s))
    out.insert(j, (t, s + 1, dict(r, step=s + 1)))
    return out


def _select_before_decision(ev: list) -> list:
    """An agent's first decision that is followed by its next round's select, reported after that select."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "decision":
            j = next((k for k in range(i + 1, len(out)) if out[k][1] == s and out[k][0] == "message_sent"
                      and out[k][2]["kind"] == "select" and out[k][2]["from"] == r["agent"]), None)
            if j is not None:
                out.insert(j, out.pop(i))
                return out
    raise AssertionError("no decision followed by a select")


def _found_by_another_agent(ev: list) -> list:
    def edit(out, i):
        t, s, r = out[i]
        out[i] = (t, s, dict(r, agents=[(r["agents"][0] + 1) % 3]))
    return _edit_first(ev, lambda i, e: e[0] == "object" and e[2]["event"] == "found", edit)


def _found_after_its_row(ev: list) -> list:
    """The first search row that finds objects reported before its ``object found`` records instead of
    after them (R617: a row's records come before its fsa record), its agent transition with it."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "fsa" and r["module"] == "search" and r["event"] == "object_found":
            k = i
            while out[k - 1][0] == "object" and out[k - 1][2]["event"] == "found":
                k -= 1
            end = i + 2 if i + 1 < len(out) and out[i + 1][0] == "fsa" and out[i + 1][2]["module"] == "agent" else i + 1
            return out[:k] + out[i:end] + out[k:i] + out[end:]
    raise AssertionError("no search row finds an object")


def _finish_without_counts(ev: list) -> list:
    """The search_done deliveries to the first agent that finishes (motion ``task_done``) left out, so
    it finishes without knowing every agent's found count (R1341, CONFORMANCE R1896)."""
    first = next(r for t, _, r in ev if t == "fsa" and r["module"] == "motion" and r["event"] == "task_done")
    j = first["agent"]
    out = [e for e in ev if not (e[0] == "message_delivered" and e[2]["to"] == j and e[2]["kind"] == "search_done")]
    if len(out) == len(ev):
        raise AssertionError("no search_done is delivered to the first finisher")
    return out


def _lift_deferred(ev: list) -> list:
    """The first lift of phase (b) (an enough_agents row right after its agent's reach) moved, with its
    agent transition, to the end of the step's settle phase (as if the agent had not counted itself)."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "fsa" and r["module"] == "motion" and r["event"] == "enough_agents" and i >= 2 and \
                out[i - 2][0] == "fsa" and out[i - 2][2]["event"] == "reach" and out[i - 2][2]["agent"] == r["agent"]:
            rest = out[:i] + out[i + 2:]
            k = next(k for k in range(i, len(rest) + 1) if k == len(rest) or rest[k][1] != s or
                     (rest[k][0] == "object" and rest[k][2]["event"] == "pickup"))
            if not any(e[0] == "fsa" for e in rest[i:k]):
                continue  # nothing fires after it in its step: the deferred lift would look the same
            return rest[:k] + out[i:i + 2] + rest[k:]
    raise AssertionError("no lift right after a reach")


def _settle_whole_pass(ev: list) -> list:
    """A settle-phase lift of a lower agent reported after a higher agent's settle rows (a whole pass)."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if not (t == "fsa" and r["module"] == "motion" and r["event"] == "enough_agents" and i >= 1):
            continue
        p = out[i - 1]
        if not (p[1] == s and p[0] == "fsa" and p[2]["module"] == "agent" and p[2]["agent"] > r["agent"]):
            continue  # a lift right after a higher agent's settle turn: the restart to a lower id
        k = i + 2
        while k < len(out) and out[k][1] == s and out[k][0] == "fsa" and out[k][2]["agent"] == r["agent"]:
            k += 1
        m = k
        while m < len(out) and out[m][1] == s and out[m][0] == "fsa" and out[m][2]["module"] in ("motion", "agent") \
                and out[m][2]["agent"] > r["agent"]:
            m += 1
        if m > k:
            return out[:i] + out[k:m] + out[i:k] + out[m:]
    raise AssertionError("no settle-phase lift followed by a higher agent's settle rows")


#: R1870: invalid traces added after the HCP base's, on INVALID_BASE again (numbering continues).
INVALID_TRACES_MORE: list[tuple[str, str, str, Callable | None, Callable | None]] = [
    ("object-found-a-step-late", "R404", "an object within range found one step after the agent stands there",
     _found_a_step_late, None),
    ("select-before-decision", "R1108", "a round's decision reported after the next round's select",
     _select_before_decision, None),
]


#: R1870: an HCP priority run with an abandonment (run/007's scenario), for R1331's invalid trace.
INVALID_BASE_HCP_PRIORITY = dict(n=3, m=5, seed=8, nmax=3, w=10, h=8)


def _never_abandons(ev: list) -> list:
    """The first ``outranked`` comm row left out: the outranked requester stays REQUESTING that step."""
    return _edit_first(ev, lambda i, e: e[0] == "fsa" and e[2]["module"] == "comm" and e[2]["event"] == "outranked",
                       lambda out, i: out.pop(i))


#: R1870: an HCP priority run whose abandonment releases a partner and an offer (run/js-002's scenario).
INVALID_BASE_HCP_ABANDON = dict(n=4, m=8, seed=34, nmax=4, w=12, h=8, lat=2)


def _swap_sends(out: list, a: int, b: int, after: int) -> list:
    """The sends at ``a`` and ``b`` swapped (message ids kept in order), their deliveries after ``after`` renamed."""
    ra, rb = out[a][2], out[b][2]
    out[a] = (out[a][0], out[a][1], dict(rb, id=ra["id"]))
    out[b] = (out[b][0], out[b][1], dict(ra, id=rb["id"]))
    deliveries = {ra["id"]: rb["id"], rb["id"]: ra["id"]}
    for k in range(after + 1, len(out)):
        t2, s2, r2 = out[k]
        if t2 == "message_delivered" and r2["id"] in deliveries:
            out[k] = (t2, s2, dict(r2, id=deliveries[r2["id"]]))
    return out


def _abandon_releases_swapped(ev: list) -> list:
    """The first abandonment that sends two releases sends them in the other order (ids kept in order)."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "fsa" and r["module"] == "comm" and r["event"] in ("outranked", "timed_out"):
            rel = [k for k in range(i - 3, i) if k >= 0 and out[k][0] == "message_sent" and out[k][2]["kind"] ==
                   "release" and out[k][2]["from"] == r["agent"]]
            if len(rel) >= 2:
                return _swap_sends(out, rel[-2], rel[-1], i)
    raise AssertionError("no abandonment with two releases")


def _window_close_release_first(ev: list) -> list:
    """The first window close that accepts and releases sends its first release before its first accept."""
    out = list(ev)
    for i, (t, s, r) in enumerate(out):
        if t == "fsa" and r["module"] == "comm" and r["event"] == "window_closed":
            k = i
            while k > 0 and out[k - 1][0] == "message_sent" and out[k - 1][2]["from"] == r["agent"]:
                k -= 1
            kinds = [out[x][2]["kind"] for x in range(k, i)]
            if "accept" in kinds and "release" in kinds:
                return _swap_sends(out, k + kinds.index("accept"), k + kinds.index("release"), i)
    raise AssertionError("no window close that accepts and releases")


#: R1870: invalid traces of the HCP priority base.
INVALID_TRACES_HCP_PRIORITY: list[tuple[str, str, str, Callable | None, Callable | None]] = [
    ("outranked-requester-does-not-abandon", "R1331", "under priority, a requester short of partners that holds a "
     "request with a smaller stamp does not abandon in its comm turn", _never_abandons, None),
]


def _invalid_vectors() -> tuple[list[dict], dict[str, bytes]]:
    from .checks import compute_events_digest
    from .run_level import judge_trace_events

    bases = [("invalid/run-000-reference", INVALID_BASE, _options("ccp", {}, INVALID_KF), INVALID_TRACES),
             ("invalid/run-000-reference-hcp", INVALID_BASE_HCP, _options("hcp", {"deadlock": "priority"}, 10),
              INVALID_TRACES_HCP),
             ("invalid/run-000-reference", INVALID_BASE, _options("ccp", {}, INVALID_KF), INVALID_TRACES_MORE),
             ("invalid/run-000-reference-hcp-priority", INVALID_BASE_HCP_PRIORITY,
              _options("hcp", {"deadlock": "priority"}, 20), INVALID_TRACES_HCP_PRIORITY),
             ("invalid/run-000-reference-hcp-abandon", INVALID_BASE_HCP_ABANDON,
              _options("hcp", {"deadlock": "priority"}, 10), [
                  ("abandon-releases-offers-first", "R1326", "an abandonment releases an unanswered offer before "
                   "its accepted partner", _abandon_releases_swapped, None)]),
             ("invalid/run-000-reference", INVALID_BASE, _options("ccp", {}, INVALID_KF), [
                 ("object-found-in-another-subarea", "R404", "an object found by an agent whose subarea does not "
                  "hold it", _found_by_another_agent, None),
                 ("lift-deferred-to-the-settle-phase", "R803", "an agent that reaches an object enough agents have "
                  "joined (itself counted) lifts only in the settle phase", _lift_deferred, None)]),
             ("invalid/run-000-reference-hcp", INVALID_BASE_HCP, _options("hcp", {"deadlock": "priority"}, 10), [
                 ("settle-whole-pass", "R606", "the settle phase goes on to a higher agent while a lower one can "
                  "lift, instead of restarting from the lowest id", _settle_whole_pass, None)]),
             ("invalid/run-000-reference", INVALID_BASE, _options("ccp", {}, INVALID_KF), [
                 ("found-after-its-row", "R617", "a search row's object found records reported after the row's "
                  "fsa record instead of before it (CONFORMANCE R1836)", _found_after_its_row, None)]),
             ("invalid/run-000-reference-hcp", INVALID_BASE_HCP, _options("hcp", {"deadlock": "priority"}, 10), [
                 ("finish-without-every-count", "R1341", "an HCP agent finishes (task_done) although the search_done "
                  "messages of the other agents were never delivered to it (CONFORMANCE R1896)",
                  _finish_without_counts, None)]),
             ("invalid/run-000-reference-hcp", INVALID_BASE_HCP, _options("hcp", {"deadlock": "priority"}, 10), [
                 ("window-close-releases-first", "R1326", "an HCP requester closing its offer window sends a release "
                  "before the accept of the closest offer (CONFORMANCE R1895)", _window_close_release_first, None)]),
             ("invalid/run-000-reference-hcp", INVALID_BASE_HCP, _options("hcp", {"deadlock": "priority"}, 10), [
                 ("run-config-drops-a-default-given", "R1205", "the request gives the default deadlock scheme "
                  "explicitly and the run configuration leaves it out: options.options is exactly what was given, "
                  "defaults included (CONFORMANCE R1868)", None, _run_config_options({}))])]
    out, blobs, k = [], {}, 0
    for base_id, sargs, options, cases in bases:
        s = _scenario(**sargs)
        ref_raw, ref_events, ref_summary = _record(s, options)
        blobs[base_id + ".mcap"] = ref_raw
        request = {"type": "run", "scenario": scenario_to_json(s), "options": options}
        expect_base = {"trace": base_id + ".mcap", "digest": compute_events_digest(ref_events),
                       **_expect(ref_events, ref_summary)}
        for name, rule, desc, edit, patch in cases:
            k += 1
            vid = f"invalid/run-{k:03d}-{name}"
            raw, _, _ = _record(s, options, edit, patch)
            blobs[vid + ".mcap"] = raw
            with tempfile.TemporaryDirectory() as tmp:
                path = str(Path(tmp) / "t.mcap")
                Path(path).write_bytes(raw)
                violations = judge_trace_events(path, request, expect_base)
            mine = [v for v in violations if v.startswith(rule + ":")]
            if not mine:
                raise AssertionError(f"{vid}: the validator does not catch it as {rule}: {violations[:3]}")
            out.append({"id": vid, "level": "run", "kind": "invalid", "description": desc, "rules": [rule, "R1870"],
                        "request": request,
                        "files": [{"file": vid + ".mcap", "sha256": hashlib.sha256(raw).hexdigest()},
                                  {"file": base_id + ".mcap", "sha256": hashlib.sha256(ref_raw).hexdigest()}],
                        "expect": {**expect_base, "rule": rule, "reason": mine[0], "invalid_trace": vid + ".mcap"}})
    return out, blobs


def build_coverage_vectors(first_run: int, first_agent: int, first_negative_run: int
                           ) -> tuple[list[dict], list[dict], dict[str, bytes]]:
    """R1873-R1875: (vectors, invalid traces, blobs) appended to the corpus; numbering continues the
    existing vectors'.  Built once per process (the result is deterministic, R1842); callers get copies."""
    vectors, invalid, blobs = _build(first_run, first_agent, first_negative_run)
    return copy.deepcopy(vectors), copy.deepcopy(invalid), dict(blobs)


@functools.lru_cache(maxsize=2)
def _build(first_run: int, first_agent: int, first_negative_run: int) -> tuple[list, list, dict]:
    run, blobs = _run_vectors(first_run)
    invalid, iblobs = _invalid_vectors()
    blobs.update(iblobs)
    vectors = run + _negative_run_vectors(first_negative_run) + _agent_vectors(first_agent)
    return vectors, invalid, blobs
