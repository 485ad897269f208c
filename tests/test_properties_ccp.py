"""Every trace predicate holds on the reference simulator's runs of generated scenarios (R1603).

Parametrized over ``PROTOCOLS`` so protocols are covered as they land; HCP runs with its
deadlock handling on.  A failure prints the shrunk scenario and writes the run's events where
``ostlab replay`` / ``ostlab check-trace`` can read them.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import given, note

from ostlab.properties import PROPERTIES, check_all, scenarios
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import dump_scenario

FAILURES = Path(os.environ.get("OSTLAB_FAILURE_DIR", Path(__file__).resolve().parent.parent / "out" / "failures"))


#: Every protocol, and HCP with each deadlock-handling scheme (``none`` is a negative control).
VARIANTS = sorted(PROTOCOLS) + (["hcp:timeout"] if "hcp" in PROTOCOLS else [])


def options_for(variant: str) -> RunOptions:
    """The options each protocol is property-tested with (HCP: with deadlock handling)."""
    protocol, _, scheme = variant.partition(":")
    extra = (("deadlock", scheme or "priority"),) if protocol == "hcp" else ()
    return RunOptions(protocol=protocol, keyframe_interval=4, extra=extra)


def record_failure(name: str, scenario, options: RunOptions, events: list) -> Path:
    """Write a failing run's trace (MCAP through ostlab.traces when available) and say where."""
    from ostlab.commands.properties import write_events

    try:  # the run configuration ``ostlab replay`` re-runs from, once the traces work has landed
        from ostlab.recording import build_run_config
        from ostlab.runner import RunRequest

        run_config = build_run_config(RunRequest(scenario, options))
    except ImportError:
        run_config = options.to_json()
    return Path(write_events(str(FAILURES / f"{name}.mcap"), scenario, run_config, events))


#: Properties not claimed for a variant: R1332 says HCP's timeout scheme is not proven live (and
#: Hypothesis finds livelocks: three agents, objects needing 2 and 3 agents, latency 2).
NOT_CLAIMED = {"hcp:timeout": {"deadlock-freedom", "termination"}}


def assert_all_hold(name: str, scenario, options: RunOptions, variant: str = "") -> None:
    note("scenario:\n" + dump_scenario(scenario))
    sink = ListSink()
    run_scenario(scenario, options, sink)
    names = [n for n in PROPERTIES if n not in NOT_CLAIMED.get(variant, ())]
    found = {k: v for k, v in check_all(sink.events, scenario, names, options=dict(options.extra)).items() if v}
    if found:
        path = record_failure(name, scenario, options, sink.events)
        lines = [str(v) for vs in found.values() for v in vs[:3]]
        pytest.fail(f"trace written to {path}\n" + dump_scenario(scenario) + "\n".join(lines))


@pytest.mark.parametrize("protocol", VARIANTS)
@given(scenario=scenarios(max_agents=4, max_objects=4, max_width=10, max_height=6))
def test_R1603_every_property_holds_on_reference_runs(protocol, scenario):
    """R1603, R1613, R1615, R1621-R1625, R1631-R1634, R1641-R1646 on generated scenarios."""
    assert_all_hold(f"{protocol.replace(':', '-')}-properties", scenario, options_for(protocol), protocol)


@pytest.mark.parametrize("protocol", VARIANTS)
@given(scenario=scenarios(min_agents=2, max_agents=4, min_objects=2, max_objects=5, max_latency=3))
def test_R1603_properties_hold_with_longer_latency(protocol, scenario):
    assert_all_hold(f"{protocol.replace(':', '-')}-latency", scenario, options_for(protocol), protocol)


def test_R1603_the_property_set_is_the_chapter_16_set():
    assert list(PROPERTIES) == ["safety", "deadlock-freedom", "termination", "schedule-consistency",
                                "cost-balance"]


def test_R1603_a_failing_run_is_written_where_check_trace_reads_it(tmp_path, cli):
    """The failure path: the run's events are written and ``check-trace`` finds the violation."""
    import copy

    from ostlab.spec.scenario import generate_scenario
    from ostlab.spec.world import Area

    s = generate_scenario(agents=2, objects=2, seed=1, nmax=2, area=Area(6, 3))
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    events = copy.deepcopy(sink.events)
    for topic, _, rec in events:
        if topic == "object" and rec["event"] == "pickup":
            rec["agents"] = []
    global FAILURES
    saved, FAILURES = FAILURES, tmp_path
    try:
        path = record_failure("mutated", s, RunOptions(), events)
    finally:
        FAILURES = saved
    assert path.exists()
    r = cli("check-trace", str(path), "--property", "safety", "--json")
    assert r.returncode == 1, r.stderr
    import json

    data = json.loads(r.stdout)
    assert not data["holds"] and data["properties"]["safety"]["violations"][0]["rule"] == "R1631"
