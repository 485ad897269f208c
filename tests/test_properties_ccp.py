"""Every trace predicate holds on the reference simulator's runs of generated scenarios (R1603).

Parametrized over ``PROTOCOLS`` so protocols are covered as they land; HCP runs with its
deadlock handling on.  A failure prints the shrunk scenario and writes the run's events where
``ostlab replay`` / ``ostlab check-trace`` can read them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hypothesis import given, note

from ostlab.properties import PROPERTIES, check_all, scenarios
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.machines import PROTOCOLS
from ostlab.spec.scenario import dump_scenario, scenario_to_json

FAILURES = Path(os.environ.get("OSTLAB_FAILURE_DIR", Path(__file__).resolve().parent.parent / "out" / "failures"))


def options_for(protocol: str) -> RunOptions:
    """The options each protocol is property-tested with (HCP: with deadlock handling)."""
    extra = (("deadlock", "priority"),) if protocol == "hcp" else ()
    return RunOptions(protocol=protocol, keyframe_interval=4, extra=extra)


def record_failure(name: str, scenario, options: RunOptions, events: list) -> Path:
    """Write a failing run's trace (with the traces writer when it exists) and say where."""
    FAILURES.mkdir(parents=True, exist_ok=True)
    try:
        from ostlab.traces import write_trace  # the traces package's writer, once it lands
    except ImportError:
        write_trace = None
    if write_trace is not None:
        path = FAILURES / f"{name}.mcap"
        write_trace(path, scenario, options, events)
    else:
        path = FAILURES / f"{name}.jsonl"
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(json.dumps({"scenario": scenario_to_json(scenario),
                                 "options": options.to_json()}, sort_keys=True) + "\n")
            for topic, step, rec in events:
                fh.write(json.dumps([topic, step, rec], sort_keys=True) + "\n")
    return path


def assert_all_hold(name: str, scenario, options: RunOptions) -> None:
    note("scenario:\n" + dump_scenario(scenario))
    sink = ListSink()
    run_scenario(scenario, options, sink)
    found = {k: v for k, v in check_all(sink.events, scenario).items() if v}
    if found:
        path = record_failure(name, scenario, options, sink.events)
        lines = [str(v) for vs in found.values() for v in vs[:3]]
        pytest.fail(f"trace written to {path}\n" + dump_scenario(scenario) + "\n".join(lines))


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
@given(scenario=scenarios(max_agents=4, max_objects=4, max_width=10, max_height=6))
def test_R1603_every_property_holds_on_reference_runs(protocol, scenario):
    """R1603, R1613, R1615, R1621-R1625, R1631-R1634, R1641-R1646 on generated scenarios."""
    assert_all_hold(f"{protocol}-properties", scenario, options_for(protocol))


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
@given(scenario=scenarios(min_agents=2, max_agents=4, min_objects=2, max_objects=5, max_latency=3))
def test_R1603_properties_hold_with_longer_latency(protocol, scenario):
    assert_all_hold(f"{protocol}-latency", scenario, options_for(protocol))


def test_R1603_the_property_set_is_the_chapter_16_set():
    assert list(PROPERTIES) == ["safety", "deadlock-freedom", "termination", "schedule-consistency",
                                "cost-balance"]
