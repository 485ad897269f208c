"""Benchmark: property-test families (examples per second) and the model checker (states per second).

Families: drawing scenarios; the chapter 16 predicates on reference runs of generated scenarios,
per protocol; each predicate alone on the paper's default run (N = 10, M = 20); the stateful
CCPProtocolModel walk; and ``explore`` on the CI configurations of R1709. Targets (Choice):
a property-test family at >= 20 examples/s keeps a 25-example ``ci`` test near one second;
the checker at >= 2,000 states/s explores every CI configuration in seconds.
"""

from __future__ import annotations

import argparse
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ..properties import PROPERTIES, CCPModel, build_instance, check_all, explore, scenarios
from ..refimpl.engine import RunOptions, run_scenario
from ..spec.events import ListSink
from ..spec.machines import PROTOCOLS
from ..spec.scenario import get_default_scenario
from ._util import print_table

EXAMPLES_TARGET = 20.0
STATES_TARGET = 2000.0
CI_CONFIGS = [(1, 2, 1), (2, 2, 1), (2, 2, 2), (2, 3, 2), (3, 2, 1), (3, 3, 1), (3, 2, 2)]


def _examples_per_second(strategy, body, n: int) -> tuple[int, float]:
    count = [0]

    @settings(max_examples=n, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def run(x):
        count[0] += 1
        body(x)

    t0 = time.perf_counter()
    run()
    return count[0], time.perf_counter() - t0


def _options(protocol: str) -> RunOptions:
    return RunOptions(protocol=protocol, keyframe_interval=4,
                      extra=(("deadlock", "priority"),) if protocol == "hcp" else ())


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(prog="ostlab bench properties")
    ap.add_argument("--examples", type=int, default=50, help="Examples per property-test family.")
    ap.add_argument("--quick", action="store_true", help="Fewer examples and checker configurations.")
    args = ap.parse_args(argv)
    n = 10 if args.quick else args.examples
    rows = []
    gen = scenarios(max_agents=4, max_objects=4, max_width=10, max_height=6)
    count, secs = _examples_per_second(gen, lambda s: None, n)
    rows.append({"family": "draw scenarios", "examples": count, "seconds": secs, "per_s": count / secs,
                 "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})
    for protocol in sorted(PROTOCOLS):
        def body(s, protocol=protocol):
            sink = ListSink()
            run_scenario(s, _options(protocol), sink)
            bad = {k: v for k, v in check_all(sink.events, s).items() if v}
            if bad:
                raise AssertionError(f"{protocol}: {bad}")
        count, secs = _examples_per_second(gen, body, n)
        rows.append({"family": f"run + all predicates: {protocol}", "examples": count, "seconds": secs,
                     "per_s": count / secs, "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})

    def walk(seed: int) -> None:  # the stateful family: random interleavings to the end
        import numpy as np

        rng = np.random.Generator(np.random.PCG64(seed))
        s = build_instance(3, 3, seed=seed % 20, latency=2)
        model = CCPModel(s, max_delay=2)
        state = model.initial()
        while model.is_terminal(state) is False:
            acts = model.actions(state)
            state, bad = model.apply(state, acts[int(rng.integers(len(acts)))])
            if bad is not None:
                raise AssertionError(bad)

    count, secs = _examples_per_second(st.integers(0, 10_000), walk, n)
    rows.append({"family": "stateful walk: CCPProtocolModel", "examples": count, "seconds": secs,
                 "per_s": count / secs, "target_per_s": EXAMPLES_TARGET, "ratio": count / secs / EXAMPLES_TARGET})
    print("property-test families")
    print_table(rows, list(rows[0]))

    s = get_default_scenario()
    sink = ListSink()
    run_scenario(s, RunOptions(), sink)
    prow = []
    for name, fn in PROPERTIES.items():
        t0 = time.perf_counter()
        found = fn(sink.events, s)
        secs = time.perf_counter() - t0
        prow.append({"predicate": name, "events": len(sink.events), "seconds": secs,
                     "events_per_s": len(sink.events) / secs, "violations": len(found)})
    print()
    print("predicates on the paper's default run (N=10, M=20, ccp)")
    print_table(prow, list(prow[0]))

    mrow = []
    for agents, objects, delay in (CI_CONFIGS[:4] if args.quick else CI_CONFIGS + [(3, 3, 2)]):
        inst = build_instance(agents, objects, seed=0, latency=delay)
        r = explore(CCPModel(inst, max_delay=delay))
        rate = r.generated / r.seconds if r.seconds else float("inf")
        mrow.append({"N": agents, "M": objects, "D": delay, "verdict": r.verdict, "generated": r.generated,
                     "distinct": r.distinct, "depth": r.depth, "seconds": r.seconds, "states_per_s": rate,
                     "target_per_s": STATES_TARGET, "ratio": rate / STATES_TARGET})
    print()
    print("model checker (ostlab check --protocol ccp)")
    print_table(mrow, list(mrow[0]))
