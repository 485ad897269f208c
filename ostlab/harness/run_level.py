"""The run level: a scenario in, an ``ostlab-trace/2`` trace out (``/1`` accepted) (CONFORMANCE.md R1813-R1817,
R1864).

A positive vector passes only ``exact``: the trace's events, free differences aside (R1837), are the
reference trace's, and its file keeps the writer's rules (R1868).  Any other trace fails with the first
divergence (as ``ostlab diff`` reports it) and the rules of R1863 it breaks, checked in the manner of
TLA+ trace validation: every recorded transition one the spec's tables allow from the recorded state,
the schedule, every property and the stream rules.  Those checks alone say whether a trace is *valid*
(``ostlab check-trace``'s property ``valid``), which is reported, never a pass.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Iterable

from ..spec.errors import InputError
from ..spec.events import TOPIC_FSA
from ..spec.machines import get_protocol
from .checks import check_properties, check_rejection, compute_events_digest, explain_content, judge_events
from .wire import quote

__all__ = ["compute_events_digest", "check_transitions", "check_trace", "run_run_vector", "write_reference_trace",
           "get_run_options", "judge_trace_events", "judge_run_trace", "check_trace_valid", "get_validity_request"]


def check_transitions(events: Iterable[tuple[str, int, dict]], protocol: str, n_agents: int) -> list[str]:
    """R1815: every recorded ``fsa`` event starts in the recorded state of its module and is a row of
    the spec's table for that module (module ``agent``: the global FSA); returns the violations."""
    p = get_protocol(protocol)
    machines = {m.name: m for m in p.modules}
    machines["agent"] = p.global_machine
    state = {(j, name): m.initial for j in range(n_agents) for name, m in machines.items()}
    out: list[str] = []
    for topic, step, r in events:
        if topic != TOPIC_FSA:
            continue
        key = (r.get("agent"), r.get("module"))
        if key not in state:
            out.append(f"step {step}: fsa event for unknown agent/module {quote(r)}")
            continue
        m = machines[key[1]]
        if r["from"] != state[key]:
            out.append(f"step {step}, agent {key[0]}: {key[1]} transition from {r['from']} but the recorded "
                       f"state is {state[key]}")
        elif not m.allows(r["from"], r["event"], r["to"]):
            out.append(f"step {step}, agent {key[0]}: {key[1]} {r['from']} --{r['event']}--> {r['to']} "
                       f"is not a row of the spec's table")
        state[key] = r["to"]
        if len(out) >= 10:
            break
    return out


def get_run_options(options: dict):
    """R1869: the reference run options of a run request's ``options`` (protocol, keyframe interval and
    the protocol's options of SPEC.md R1302, R1403)."""
    from ..refimpl.engine import RunOptions
    from ..spec.options import parse_protocol_options

    extra = parse_protocol_options(options["protocol"], dict(options.get("protocol_options") or {}))
    return RunOptions(protocol=options["protocol"], keyframe_interval=options["keyframe_interval"], extra=extra)


def check_trace(events: list[tuple[str, int, dict]], summary: dict | None, expect: dict, protocol: str,
                scenario, options: dict | None = None, path: str | None = None) -> list[str]:
    """R1815, R1863: the rules a trace breaks, checked on its own (empty: the trace is *valid*; R1864)."""
    from ..refimpl.engine import Engine
    from .agent_level import check_agent_run
    from .stream import check_record_shapes, check_stream, check_trace_file

    options = options or {"protocol": protocol, "keyframe_interval": 100}
    run_options = get_run_options(options)
    reference = Engine(scenario, run_options)  # never run: its budget and step-0 configuration (R903, R1106)
    out = check_trace_file(path, scenario=scenario, protocol=protocol, interval=run_options.keyframe_interval,
                           protocol_options=options.get("protocol_options") or {}) if path is not None else []
    shapes = check_record_shapes(events)
    if shapes:  # the other checks read the records' fields (R1204 first)
        return out + shapes
    try:
        out += check_transitions(events, protocol, scenario.agents)
        out += check_stream(events, summary, scenario, protocol, run_options.keyframe_interval, reference.budget,
                            reference.keyframe(), dict(run_options.extra))
        if not any(t == "summary" for t, _, _ in events):
            return out
        problem = check_agent_run(events, summary or events[-1][2], expect, scenario.agents)
        if problem:
            out.append(problem)
        out += check_properties(events, scenario, finished=expect.get("verdict") == "finished")
    except Exception as err:  # noqa: BLE001 - a trace the checks cannot read fails; it never crashes the harness
        out.append(f"R1863: the trace's events cannot be checked ({type(err).__name__}: {' '.join(str(err).split())[:160]})")
    return out


#: R1839: run configuration options under which a trace is no answer to a run request (faults, R1869).
NOT_A_RUN_REQUEST = ("faults", "reliable", "recover", "heartbeat")


def get_validity_request(run_config: dict | None) -> dict | None:
    """R1839: the run request a trace answers, rebuilt from its run configuration (TRACE.md R1205, R1216),
    or None when it answers none the run level knows (faults, a model checker's path, an engine budget).

    >>> get_validity_request({"protocol": "hcp", "options": {"protocol": "hcp", "keyframe_interval": 10,
    ...                       "budget": None, "options": {"deadlock": "none"}}})["options"]
    {'protocol': 'hcp', 'keyframe_interval': 10, 'protocol_options': {'deadlock': 'none'}}
    """
    options = (run_config or {}).get("options")
    if not isinstance(options, dict) or not isinstance(options.get("options"), dict):
        return None
    given = options["options"]
    if any(k in given or k in options for k in NOT_A_RUN_REQUEST) or options.get("budget") is not None:
        return None
    if not isinstance(options.get("keyframe_interval"), int) or options.get("protocol") is None:
        return None
    out = {"protocol": options["protocol"], "keyframe_interval": options["keyframe_interval"]}
    if given:
        out["protocol_options"] = dict(given)
    return {"type": "run", "options": out}


def check_trace_valid(path: str | None, events: list, summary: dict | None, scenario, run_config: dict | None
                      ) -> list[str] | None:
    """R1839: the rules of R1863 a complete trace breaks, judged on the trace alone (held to its own summary's
    verdict and makespan and agent 0's last schedule); None when the trace answers no run request the run
    level knows (faulty runs, the model checker's traces)."""
    request = get_validity_request(run_config)
    if request is None or summary is None:
        return None
    schedules = [r for t, _, r in events if t == "schedule" and r.get("agent") == 0]
    expect = {"verdict": summary.get("verdict"), "makespan": summary.get("makespan"),
              "schedule": schedules[-1]["schedule"] if schedules else None,
              "schedule_makespan": schedules[-1]["makespan"] if schedules else None}
    options = request["options"]
    try:
        return check_trace(events, summary, expect, options["protocol"], scenario, options, path)
    except InputError as err:
        return [f"R1869: the run configuration is no run request: {err.one_line()}"]


def write_reference_trace(scenario: Any, options: dict, path: str) -> dict:
    """R1850: run ``scenario`` with the reference engine and record the trace at ``path``."""
    from ..recording import record_run
    from ..runner import RunRequest
    from ..spec.scenario import parse_scenario
    from ..spec.validate import check_int

    s = parse_scenario(scenario)
    check_int(options["keyframe_interval"], ("options", "keyframe_interval"), minimum=1,
              maximum=1_000_000_000)  # R020: every input field is checked
    return record_run(RunRequest(s, get_run_options(options)), path).summary


def _read(path: str) -> tuple[list, dict | None, Any]:
    from ..traces import open_trace

    import orjson

    with open_trace(path) as reader:
        if not reader.complete:
            raise InputError(f"truncated after step {reader.truncated_after} (no footer and summary)", source=path)
        # TRACE.md R1234: the harness judges each record's shape itself (check_record_shapes: R1204, naming the
        # event), before any other check reads a field, so it decodes the records without the reader's check
        events = []
        for topic, step, raw in reader.raw_events():
            try:
                events.append((topic, step, orjson.loads(raw)))
            except orjson.JSONDecodeError:
                raise InputError(f"corrupt: a {topic} message at step {step} is not valid JSON", source=path) from None
        return events, reader.summary, reader.scenario_json


def judge_trace_events(path: str, request: dict, expect: dict) -> list[str]:
    """R1864, R1870: every violation of the trace at ``path`` as an answer to run ``request`` (empty: it
    breaks no rule); an unreadable trace is one violation (R1816)."""
    from ..spec.scenario import parse_scenario

    try:
        events, summary, _ = _read(path)
    except InputError as err:
        return [f"R1816: trace unreadable: {err.reason}"]
    scenario = parse_scenario(request["scenario"])
    options = request["options"]
    return check_trace(events, summary, expect, options["protocol"], scenario, options, path)


def run_run_vector(session, vector: Any) -> tuple[str, str]:
    """R1813-R1817, R1864: run one run vector; it passes only when its trace is exact."""
    from .stream import check_trace_file

    data = vector.data
    proc = session.get()
    with tempfile.TemporaryDirectory(prefix="ostlab-conform-") as tmp:
        path = os.path.join(tmp, "trace.mcap")
        reply = proc.request({**data["request"], "trace": path})
        if vector.kind == "negative":
            return check_rejection(vector, reply, proc.last_request)
        if reply["type"] == "error":
            return "fail", explain_content("rejected a valid scenario", proc.last_request, "a run_ok reply", reply)
        if reply["trace"] != path:
            return "fail", f"run_ok names trace {quote(reply['trace'])}, not the path the harness gave ({path})"
        if not os.path.isfile(path):
            return "fail", f"no trace file at {path} (R1813)"
        return judge_run_trace(path, data, session.corpus_root, proc.last_request, reply, source=vector.file)


def judge_run_trace(path: str, data: dict, corpus_root=None, request: dict | None = None, reply: dict | None = None,
                    source: str | None = None) -> tuple[str, str]:
    """R1864, R1815: judge the trace at ``path`` as the answer to run vector ``data``: ``pass`` only when it is
    exact; else ``fail`` with the first divergence from the reference trace (under ``corpus_root``) and the
    rules of R1863 it breaks."""
    from ..spec.scenario import parse_scenario
    from .stream import check_trace_file

    try:
        events, summary, _ = _read(path)
    except InputError as err:
        return "fail", f"trace unreadable: {err.reason} (R1816)"
    scenario = parse_scenario(data["request"]["scenario"], source=source)
    options = data["request"]["options"]
    expected = data["expect"]

    def reference() -> list:
        return [] if corpus_root is None else _read(str(Path(corpus_root) / expected["trace"]))[0]

    first = judge_events(events, expected["digest"], options["protocol"], reference)
    if first is None:
        file_problems = check_trace_file(path, scenario=scenario, protocol=options["protocol"],
                                         interval=options["keyframe_interval"],
                                         protocol_options=options.get("protocol_options") or {})
        if not file_problems:
            return "pass", "exact"
        return "fail", explain_content("; ".join(["the events are the reference's"] + file_problems[:3]),
                                       request, "a trace file written by TRACE.md's rules", reply)
    violations = check_trace(events, summary, expected, options["protocol"], scenario, options, path)
    broken = "; ".join(violations[:3]) if violations else \
        "it breaks no rule the run level checks on its own (R1863), but every event is determined (R1864)"
    return "fail", explain_content(f"differs from the reference trace at {first}; {broken}", request,
                                   f"a trace whose events are those of {expected['trace']} (digest "
                                   f"{expected['digest'][:12]}..., R1864)", reply)
