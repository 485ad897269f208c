"""Benchmark: the step engine and the fast engine side by side, per protocol (target: fast >= 50x step for CCP).

On the paper's N = 10, M = 200 scenario by default, one row per protocol and sink: without a
sink (what experiments use: only the summary is needed), with a ListSink (the full event
stream, which both engines must build, kept in memory), ``built`` (every record built and dropped),
``calls`` (a sink that takes every record call, the fast ones of TRACE R1280-R1281 too, and does
nothing with it: what the engine itself pays to report a run) and ``mcap`` (the ostlab-trace/2
TraceWriter, what ``ostlab run`` records; ``--v1`` adds ``mcap-v1``, the /1 writer of R1271, side by
side).  ``--protocol NAME`` runs one protocol only.  For every protocol the two engines' summaries
and event streams are checked equal first, and whether the fast engine runs the protocol natively
(R1906) is shown.

Each MCAP row also shows the *floor* of R1957: the time to compress and CRC the recorded trace's
chunks again, which any writer of those exact bytes pays, and the ``bound`` it sets on the ratio:
the step engine's recorded run over the floor plus the fast engine's run without a sink, the
ratio a recorded run would reach if building, encoding and writing its records cost nothing, and
``calls_bound`` the same with the ``calls`` row's seconds in place of the run without a sink:
the ratio a recorded run would reach if encoding and writing its records cost nothing beyond the floor.

``--faults`` benchmarks faulty runs instead (R1913-R1918): one row per protocol with a faulty fast
path and fault case (a random-rate schedule, the same with ``--reliable``, crashes with
``--recover``, crashes alone, misses), without a sink, each checked stream-identical first.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
import zlib

from ..refimpl.engine import RunOptions, run_scenario
from ..refimpl.fast.engine import is_fast_supported, run_scenario_fast
from ..spec.errors import InterpreterBug
from ..spec.events import ListSink
from ..spec.machines import PROTOCOLS
from ..spec.scenario import generate_scenario
from ..runner import paused_gc
from ._util import BenchParser, measure, print_table

#: The issue's target ratio, for CCP on N = 10, M = 200; the other protocols are shown against it too.
TARGET_RATIO = 50.0
#: issue 14: with an MCAP TraceWriter attached (a recorded run), fast >= 25x step for every protocol
TARGET_RATIO_MCAP = 25.0


def _dump(sink: ListSink) -> list[str]:
    return [json.dumps(e, sort_keys=True, separators=(",", ":")) for e in sink.events]


def main(argv: list[str]) -> None:
    ap = BenchParser(prog="ostlab bench engines")
    ap.add_argument("--agents", type=int, default=10)
    ap.add_argument("--objects", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", default="all", choices=["all", *sorted(PROTOCOLS)],
                    help="One protocol, or all (the default: one row per protocol and sink).")
    ap.add_argument("--repeat", type=int, default=3, help="Repeats of the step engine (fast: 5x as many).")
    ap.add_argument("--faults", action="store_true", help="Benchmark faulty runs (one row per fault case).")
    ap.add_argument("--rows", action="store_true",
                    help="Also count the table rows whose event each engine tries (R1958; one more, slower run each).")
    ap.add_argument("--v1", action="store_true",
                    help="Also the rows of the ostlab-trace/1 writer (events and pictures, R1271), side by side.")
    ap.add_argument("--wall", action="store_true",
                    help="Wall time instead of this process's CPU time (the default; steadier on a shared machine).")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    if args.faults:
        return main_faults(args)
    protocols = sorted(PROTOCOLS) if args.protocol == "all" else [args.protocol]
    s = generate_scenario(args.agents, args.objects, args.seed)
    print(f"scenario N={args.agents} M={args.objects} seed={args.seed}; sinks: none, ListSink, built, calls, MCAP TraceWriter "
          f"(what `ostlab run` with a trace pays; target {TARGET_RATIO_MCAP:.0f}x); "
          f"seconds of {'wall' if args.wall else 'CPU'} time")
    rows = []
    floors: dict[str, dict] = {}
    tmp = tempfile.mkdtemp(prefix="ostlab-bench-engines-")
    for protocol in protocols:
        o = RunOptions(protocol=protocol)
        last: dict = {}  # (engine, sink label) -> the last measured run's (result, sink)

        def timed(engine, run, label, make_sink):
            def once():
                sink = make_sink()
                with paused_gc():  # R1956: as execute_run runs both engines
                    last[engine, label] = (run(s, o, sink), sink)
                if hasattr(sink, "close"):  # a trace is finished in the timing, as record_run finishes it
                    sink.close()
            return once

        sinks = [("none", lambda: None), ("list", ListSink), ("built", DropSink), ("calls", CallSink),
                 ("mcap", writer_factory(s, o, tmp))]
        if args.v1:
            sinks.append(("mcap-v1", writer_factory(s, o, tmp, version=1)))
        for label, make_sink in sinks:
            clock = time.perf_counter if args.wall else time.process_time
            step = measure(timed("step", run_scenario, label, make_sink), repeat=args.repeat, clock=clock)
            fast = measure(timed("fast", run_scenario_fast, label, make_sink), repeat=5 * args.repeat, clock=clock)
            ratio = step["best"] / fast["best"]
            target = TARGET_RATIO_MCAP if label.startswith("mcap") else TARGET_RATIO if label == "none" else None
            if label == "none":
                quiet = fast["best"]  # R1957: the fast run itself, which a recorded run pays too
            elif label == "calls":
                reporting = fast["best"]  # the run and its record calls, which a recorded run pays too
            floor = (measure_trace_floor(last["fast", label][1].path, repeat=5 * args.repeat, clock=clock)
                     if label.startswith("mcap") else None)
            if floor is not None and not floor["identical"]:
                raise InterpreterBug(f"{protocol}: compressing the trace's chunks again does not give its bytes")
            rows.append({"protocol": protocol, "sink": label, "step_s": step["best"], "fast_s": fast["best"],
                         "step_median_s": step["median"], "fast_median_s": fast["median"],
                         "ratio": ratio, "target": target, "ratio/target": ratio / target if target else None,
                         "floor_s": floor["best"] if floor else None,
                         "bound": step["best"] / (floor["best"] + quiet) if floor else None,
                         # (the /1 writer of --v1 takes other calls than CallSink: no such bound for it)
                         "calls_bound": step["best"] / (floor["best"] + reporting) if label == "mcap" else None})
            if floor is not None:
                floors[f"{protocol} ({label})"] = floor
        summary = last["fast", "none"][0].summary
        streams = [_dump(last[engine, "list"][1]) for engine in ("step", "fast")]
        print(f"{protocol}: {summary['steps']} steps, verdict {summary['verdict']}; "
              f"native fast logic: {is_fast_supported(protocol)}; "
              f"summaries equal: {summary == last['step', 'none'][0].summary}; "
              f"event streams identical: {streams[0] == streams[1]} ({len(streams[0])} events); "
              f"trace bytes identical: {_trace_bytes(last['step', 'mcap'][1]) == _trace_bytes(last['fast', 'mcap'][1])}; "
              f"trace /2 {len(_trace_bytes(last['fast', 'mcap'][1])) / 1e6:.2f} MB")
        if args.rows:
            tried = count_rows_tried(s, o)
            print(f"{protocol}: rows tried (R1958): step {tried['step']}, fast {tried['fast']}, "
                  f"step/fast = {tried['step'] / max(tried['fast'], 1):.1f}")
    shutil.rmtree(tmp, ignore_errors=True)
    print_table(rows, list(rows[0]))
    for r in rows:
        if r["sink"] == "mcap":
            budget = r["step_s"] / TARGET_RATIO_MCAP
            calls = next(c["fast_s"] for c in rows if c["protocol"] == r["protocol"] and c["sink"] == "calls")
            print(f"{r['protocol']}: a recorded fast run may take {budget:.3f} s for {TARGET_RATIO_MCAP:.0f}x; the engine's "
                  f"record calls alone take {calls:.3f} s ({calls / budget:.0%} of it), the floor {r['floor_s']:.3f} s, "
                  f"so a writer that cost nothing more would reach {r['calls_bound']:.1f}x")
    for protocol, f in floors.items():
        print(f"{protocol}: the MCAP floor (R1957) compresses and CRCs {f['chunks']} chunks, "
              f"{f['raw_bytes'] / 1e6:.1f} MB into {f['compressed_bytes'] / 1e6:.1f} MB, byte-identical to the trace's")


class DropSink:
    """A sink that takes every record and keeps none: the engine builds every record and nothing is
    written, so the ``built`` row bounds what any writer can reach (a recorded run pays at least this)."""

    def emit(self, topic: str, step: int, record: dict) -> None:
        return None


class CallSink:
    """A sink that takes every record call and does nothing with it: ``emit`` and the one-call forms
    of TRACE.md R1280 (``emit_delivered``) and R1281 (``emit_fsa``), which a TraceWriter has too, so the
    engine reports exactly as to a trace and the ``calls`` row is what the engine pays before any encoding."""

    def emit(self, topic: str, step: int, record: dict) -> None:
        return None

    def emit_fsa(self, step: int, agent: int, module: str, source: str, event: str, to: str,
                 target: int | None) -> None:
        return None

    def emit_delivered(self, step: int, msg_id: int, kind: str, sender: int, recipients) -> None:
        return None


def writer_factory(s, o: RunOptions, tmp: str, version: int = 2):
    """A maker of TraceWriter sinks recording ``s``, what ``record_run`` gives an engine (the caller
    closes each after its run, in the timing); ``version=1``: the /1 writer of R1271."""
    from ..recording import build_run_config
    from ..runner import RunRequest
    from ..spec.scenario import scenario_to_json
    from ..traces import TraceWriter

    counter = [0]
    scenario_json = scenario_to_json(s)

    def make():
        counter[0] += 1
        path = os.path.join(tmp, f"v{version}-{counter[0] % 4}.mcap")
        return TraceWriter(path, run_config=build_run_config(RunRequest(s, o, "step")), scenario_json=scenario_json,
                           keyframe_interval=o.keyframe_interval, version=version)
    return make


def count_rows_tried(s, o: RunOptions) -> dict:
    """R1958: how many times each engine tries a table row's event in a run of ``s`` (no sink), and
    the summaries of those runs (counting changes nothing)."""
    from ..refimpl.engine import Engine
    from ..refimpl.fast.engine import FastEngine

    out: dict = {}
    for name, cls, field in (("step", Engine, "tables"), ("fast", FastEngine, "fast_tables")):
        engine = cls(s, o, None)
        tried = [0]

        def counted(event):
            def event_tried(agent):
                tried[0] += 1
                return event(agent)
            return event_tried
        for table in getattr(engine, field).values():
            for rows in table.values():
                rows[:] = [(row[0], counted(row[1]), *row[2:]) for row in rows]
        out[name + "_summary"] = engine.run().summary
        out[name] = tried[0]
    return out


def measure_trace_floor(path: str, repeat: int = 3, clock=time.process_time) -> dict:
    """R1957: the least time any writer of this trace's exact bytes spends: zstd-compressing each chunk's
    records (R1206, ``zstandard.compress``, level 3, as our writer and the mcap library do) and their CRC-32.

    ``identical`` says whether compressing the decompressed chunks again gives the file's chunk bytes
    (so the figure is the cost of this very output); ``best`` and ``median`` are seconds by ``clock``.
    """
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    raw = [zstandard.decompress(c.data, max_output_size=c.uncompressed_size) if c.compression == "zstd"
           else c.data for c in chunks]
    identical = all(c.compression == "zstd" and zstandard.compress(r) == c.data
                    and zlib.crc32(r) == c.uncompressed_crc for r, c in zip(raw, chunks))

    def once():
        for r in raw:
            zstandard.compress(r)
            zlib.crc32(r)
    out = measure(once, repeat=repeat, clock=clock)
    out.update(identical=identical, chunks=len(chunks), raw_bytes=sum(map(len, raw)),
               compressed_bytes=sum(len(c.data) for c in chunks))
    return out


def _trace_bytes(writer) -> bytes:
    with open(writer.path, "rb") as f:
        return f.read()


def get_fault_cases(protocol: str, agents: int = 10) -> list[tuple[str, dict, tuple]]:
    """The faulty runs benchmarked: (label, fault schedule document, protocol options).

    The crashed agents are 3 and 7 of the default N = 10, scaled into range for any N (R2216: a
    built-in case never names an agent the scenario lacks); with N = 1 there is no crash case.
    """
    rates = {"random": {"seed": 1, "loss": 0.05, "duplicate": 0.05, "delay_max": 2, "reorder": 0.2}}
    victims = sorted({min(3, agents - 1), min(7, agents - 1)} - {0}) if agents > 1 else []
    crashes = {"crash": [{"agent": a, "step": step} for a, step in zip(victims, (900, 1400))]}
    cases = [("random rates", rates, ())] + ([("crashes", crashes, ())] if victims else []) + [
        ("misses", {"miss": [{"agent": 0, "object": 0}]}, ())]
    if protocol == "ccp":  # R2057: the fault-tolerance options are CCP's
        cases += [("random rates --reliable", rates, (("reliable", True),))]
        cases += [("crashes --recover", crashes, (("recover", True),))] if victims else []
    return cases


def main_faults(args: argparse.Namespace) -> None:
    """R1913-R1918: step vs fast engine on faulty runs, figures and ratios side by side."""
    from ..refimpl.fast.faults import FAULTY_FAST_PROTOCOLS
    from ..spec.faults import parse_fault_schedule

    s = generate_scenario(args.agents, args.objects, args.seed)
    owner = next(j for j, r in enumerate(s.subareas) if r.contains(s.objects[0].location)) if s.objects else 0
    protocols = sorted(FAULTY_FAST_PROTOCOLS) if args.protocol == "all" else [args.protocol]
    print(f"scenario N={args.agents} M={args.objects} seed={args.seed}; no sink")
    rows = []
    for protocol, (label, doc, extra) in ((p, c) for p in protocols for c in get_fault_cases(p, args.agents)):
        if "miss" in doc:
            if not s.objects:
                continue
            doc = {"miss": [{"agent": owner, "object": 0}]}
        o = RunOptions(protocol=protocol, extra=extra,
                       faults=parse_fault_schedule({"format": "ostlab-faults/1", **doc}))
        a, b = ListSink(), ListSink()
        summary = run_scenario(s, o, a).summary
        run_scenario_fast(s, o, b)
        step = measure(lambda: run_scenario(s, o), repeat=max(1, args.repeat // 3))
        fast = measure(lambda: run_scenario_fast(s, o), repeat=args.repeat)
        ratio = step["best"] / fast["best"]
        rows.append({"protocol": protocol, "faults": label, "verdict": summary["verdict"], "steps": summary["steps"],
                     "events": len(a.events), "identical": _dump(a) == _dump(b), "step_s": step["best"],
                     "fast_s": fast["best"], "ratio": ratio, "target": TARGET_RATIO,
                     "ratio/target": ratio / TARGET_RATIO})
    print_table(rows, list(rows[0]))
