"""The run level: a scenario in, an ``ostlab-trace/1`` trace out (CONFORMANCE.md R1813-R1817).

The verdict follows TLA+ trace validation: ``exact`` when the trace is equivalent to the
reference trace (``ostlab diff``), else ``valid`` when every recorded transition is one the spec's
tables allow from the recorded state on the recorded event and the run meets the schedule and
every property, else ``fail`` with the first divergence and the violations.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any, Iterable

from ..spec.errors import InputError
from ..spec.events import TOPIC_FSA
from ..spec.machines import get_protocol
from .checks import check_properties, check_rejection, compute_events_digest
from .vectors import Vector
from .wire import quote

__all__ = ["compute_events_digest", "check_transitions", "check_trace", "run_run_vector", "write_reference_trace"]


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


def check_trace(events: list[tuple[str, int, dict]], summary: dict | None, expect: dict, protocol: str,
                scenario) -> list[str]:
    """R1815: the violations that make a non-exact trace fail (empty: the trace is valid)."""
    from .agent_level import check_agent_run

    out = check_transitions(events, protocol, scenario.agents)
    if summary is None:
        out.append("the trace has no summary record")
        return out
    problem = check_agent_run(events, summary, expect, scenario.agents)
    if problem:
        out.append(problem)
    out += check_properties(events, scenario)
    return out


def write_reference_trace(scenario: Any, options: dict, path: str) -> dict:
    """R1850: run ``scenario`` with the reference engine and record the trace at ``path``."""
    from ..recording import record_run
    from ..refimpl.engine import RunOptions
    from ..runner import RunRequest
    from ..spec.scenario import parse_scenario

    from ..spec.validate import check_int

    s = parse_scenario(scenario)
    interval = check_int(options["keyframe_interval"], ("options", "keyframe_interval"), minimum=1,
                         maximum=1_000_000_000)  # R020: every input field is checked
    request = RunRequest(s, RunOptions(protocol=options["protocol"], keyframe_interval=interval))
    return record_run(request, path).summary


def _read(path: str) -> tuple[list, dict | None, Any]:
    from ..traces import open_trace

    with open_trace(path) as reader:
        if not reader.complete:
            raise InputError(f"truncated after step {reader.truncated_after} (no footer and summary)", source=path)
        return list(reader.events()), reader.summary, reader.scenario_json


def run_run_vector(session, vector: Vector) -> tuple[str, str]:
    """R1813-R1817: run one run vector and judge it exact, valid or fail."""
    from ..traces import diff_traces

    data = vector.data
    proc = session.get()
    with tempfile.TemporaryDirectory(prefix="ostlab-conform-") as tmp:
        path = os.path.join(tmp, "trace.mcap")
        reply = proc.request({**data["request"], "trace": path})
        if vector.kind == "negative":
            return check_rejection(vector, reply)
        if reply["type"] == "error":
            return "fail", f"rejected a valid scenario: {reply['code']}: {quote(reply['message'], 160)}"
        if reply["trace"] != path:
            return "fail", f"run_ok names trace {quote(reply['trace'])}, not the path the harness gave ({path})"
        if not os.path.isfile(path):
            return "fail", f"no trace file at {path} (R1813)"
        try:
            events, summary, _ = _read(path)
        except InputError as err:
            return "fail", f"trace unreadable: {err.reason} (R1816)"
        expected = str(session.corpus_root / data["expect"]["trace"]) if session.corpus_root else None
        digest = compute_events_digest(events)
        if digest == data["expect"]["digest"]:
            return "pass", "exact"
        first = ""
        if expected is not None:
            report = diff_traces(expected, path)
            if report.first is not None:
                d = report.first
                first = (f"differs from the reference trace at step {d.step}, channel {d.channel}"
                         + (f", agent {d.agent}" if d.agent is not None else "")
                         + f": {d.field}: expected {quote(d.a, 80)}, got {quote(d.b, 80)}")
        from ..spec.scenario import parse_scenario

        scenario = parse_scenario(data["request"]["scenario"], source=vector.file)
        violations = check_trace(events, summary, data["expect"], data["request"]["options"]["protocol"], scenario)
        if violations:
            return "fail", "; ".join(([first] if first else []) + violations[:3])
        return "pass", f"valid ({first or 'events differ from the reference trace'})"
