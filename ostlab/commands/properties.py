"""Property commands: ``check-trace`` (trace predicates, chapter 16) and ``check`` (model checker, ch. 17)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from ..properties import EXIT_CODES, PROPERTIES, build_instance, check_all, explore, get_model, replay_path
from ..spec.errors import InputError
from ..spec.machines import PROTOCOLS
from ..spec.scenario import parse_scenario, scenario_to_json

__all__ = ["COMMANDS", "check_trace_cmd", "check_cmd", "load_events", "write_events"]

DEFAULT_COUNTEREXAMPLE_DIR = "ostlab-runs"


def dump_json(data) -> str:
    """Canonical JSON text, as ``ostlab.cli.dump_json`` (not imported: this module loads before cli)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def _load_jsonl(path: str) -> tuple[dict, dict, list]:
    """The interim JSON-lines event file: a header {scenario, options}, then [topic, step, record] lines."""
    from ..spec.reading import MAX_EVENTS_FILE_BYTES, read_input_file

    try:  # R027-R028: bounded, from a regular file
        lines = read_input_file(path, MAX_EVENTS_FILE_BYTES, what="an events file").decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text", source=path) from None
    if not lines:
        raise InputError("is empty", source=path)
    from ..spec.jsontext import parse_json_text

    from ..traces.records import check_record, get_run_world

    head = parse_json_text(lines[0], source=f"{path}: line 1")  # R020
    if not isinstance(head, dict) or "scenario" not in head:
        raise InputError("line 1 must be a header object with the scenario", source=path)
    world = get_run_world(head["scenario"], head.get("options"))
    events = []
    for k, line in enumerate(lines[1:], start=2):
        item = parse_json_text(line, source=f"{path}: line {k}")
        if not (isinstance(item, list) and len(item) == 3 and isinstance(item[0], str)):
            raise InputError(f"line {k} is not [topic, step, record]", source=path)
        check_record(item[2], item[0], item[1], f"{path}: line {k}", world)  # TRACE.md R1234, R1236
        events.append(tuple(item))
    return head["scenario"], head.get("options") or {}, events


def load_events(path: str) -> tuple[object, list, int | None, dict | None]:
    """R1602: a trace file's scenario, events and truncation point, through ``ostlab.traces``."""
    if path.endswith(".jsonl"):
        scenario_json, run_config, events = _load_jsonl(path)
        truncated = None
    else:
        try:
            from ..traces import open_trace
        except ImportError:
            raise InputError("reading MCAP traces needs ostlab.traces.open_trace, which this build lacks",
                             source=path) from None
        reader = open_trace(path)
        try:
            scenario_json = reader.scenario_json
            run_config = reader.run_config or {}
            events = list(reader.events())
            truncated = reader.truncated_after
        finally:
            close = getattr(reader, "close", None)
            if close:
                close()
    options = run_config.get("options") if isinstance(run_config, dict) else None
    options = options.get("options", options) if isinstance(options, dict) else None  # RunOptions.to_json nests
    return parse_scenario(scenario_json, source=f"{path}: scenario"), events, truncated, options


def write_events(path: str, scenario, run_config: dict, events: list, *, force: bool = False) -> str:
    """R2201-R2204: write events as a trace (``.jsonl``: the interim JSON-lines form), atomically."""
    from ..outputs import check_outputs, open_output
    from ..traces import TraceWriter

    check_outputs([path], force=force)
    parent = Path(path).parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create the folder: {err.strerror or err}", source=path) from None
    if not path.endswith(".jsonl"):
        with open_output(path, "wb", force=force, checked=True) as fh:
            with TraceWriter(path, run_config=run_config, scenario_json=scenario_to_json(scenario),
                             keyframe_interval=1, stream=fh) as w:
                for topic, step, record in events:
                    w.emit(topic, step, record)
        return path
    with open_output(path, "w", force=force, checked=True) as fh:
        fh.write(dump_json({"scenario": scenario_to_json(scenario), "options": run_config}) + "\n")
        for topic, step, record in events:
            fh.write(dump_json([topic, step, record]) + "\n")
    return path


def build_counterexample_config(protocol: str, extra: dict, seed: int, max_delay: int, latency: int, report) -> dict:
    """R1712: a counterexample's run configuration: the check's parameters, the violation and the path."""
    from .. import __version__
    from ..properties import get_path_json
    from ..spec import SPEC_VERSION
    from ..traces import TRACE_FORMAT
    from ..traces.format import SCENARIO_ATTACHMENT

    return {"format": TRACE_FORMAT, "scenario": SCENARIO_ATTACHMENT, "protocol": protocol, "engine": "model-checker",
            "seed": seed, "max_delay": max_delay, "latency": latency, "options": dict(sorted(extra.items())),
            "spec_version": SPEC_VERSION, "ostlab_version": __version__, "violation": report.violation.kind,
            "path": get_path_json(report.path)}


#: TRACE.md R1232: exit status of ``check-trace`` on a cut trace whose readable prefix holds.
EXIT_CUT = 4


#: CONFORMANCE.md R1839: the property ``valid``: the rules of R1863 on the trace alone.
VALID = "valid"


def _check_valid(trace: str, scenario, events: list, explicit: bool) -> list[str] | None:
    """R1839: the violations of R1863's rules (empty: valid), or None when the trace answers no run request
    the conformance run level knows (a faulty run, a model checker's trace), which ``--property valid``
    refuses."""
    from ..harness.run_level import check_trace_valid

    run_config = None
    if not trace.endswith(".jsonl"):
        from ..traces import open_trace

        with open_trace(trace) as reader:
            run_config = reader.run_config
    summary = next((r for t, _, r in reversed(events) if t == "summary"), None)
    found = check_trace_valid(None if trace.endswith(".jsonl") else trace, events, summary, scenario, run_config)
    if found is None and explicit:
        raise InputError("valid is judged only on a fault-free run's trace (CONFORMANCE.md R1839, R1869): this "
                         "trace's run configuration has faults or is no run request", source=trace,
                         field="--property")
    return found


@click.command("check-trace")
@click.argument("trace", type=click.Path(dir_okay=False))
@click.option("--property", "names", multiple=True, type=click.Choice([*PROPERTIES, VALID]),
              help="Check only this property (repeatable); default: all, and valid where it applies.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def check_trace_cmd(trace, names, as_json):
    """Check a trace against the properties of SPEC.md chapter 16 and CONFORMANCE.md R1863 (valid).

    Exit status: 0 all hold, 1 violations, 2 unreadable, 4 the trace is cut (no end) and its
    readable prefix holds, but the properties that need the end were not judged (TRACE.md R1232).
    ``valid`` (CONFORMANCE.md R1839) is judged on complete traces of fault-free runs.
    """
    scenario, events, truncated, options = load_events(trace)
    complete = truncated is None or any(topic == "summary" for topic, _, _ in events)  # R1230
    if not complete and truncated < 0:
        from ..traces.reader import get_first_step_cut_error

        raise get_first_step_cut_error(trace, "check")
    wanted = list(names) or [*PROPERTIES, VALID]
    results = check_all(events, scenario, [n for n in wanted if n != VALID], options=options, complete=complete)
    valid = None
    if VALID in wanted and complete:
        valid = _check_valid(trace, scenario, events, explicit=VALID in names)
        if valid is not None:
            results[VALID] = valid
    not_applicable = [VALID] if VALID in wanted and complete and valid is None else []
    not_judged = [n for n in wanted if n not in results and n not in not_applicable]
    failed = sum(1 for v in results.values() if v)
    if as_json:
        def violation(x):
            return {"rule": x.split(":", 1)[0], "message": x} if isinstance(x, str) else x.to_json()

        click.echo(dump_json({"trace": trace, "truncated_after": truncated, "cut": not complete,
                              "holds": not failed and not not_judged, "not_judged": not_judged,
                              "not_applicable": not_applicable,
                              "properties": {k: {"holds": not v, "violations": [violation(x) for x in v]}
                                             for k, v in results.items()}}))
    else:
        if not complete:
            click.echo(f"{trace}: CUT: the trace ends without its summary after step {truncated} "
                       f"(a killed or interrupted run); judging the readable prefix (steps 0..{truncated})")
        elif truncated is not None:
            click.echo(f"{trace}: the footer is missing but the summary was read; the run is complete")
        for name, found in results.items():
            click.echo(f"{name:<22} {'holds' if not found else f'{len(found)} violation(s)'}"
                       + (" on the prefix" if not complete else ""))
            for v in found[:20]:
                click.echo(f"  {v}")
            if len(found) > 20:
                click.echo(f"  ... and {len(found) - 20} more")
        for name in not_judged:
            click.echo(f"{name:<22} not judged: needs the end of the run, which the cut trace lacks")
        for name in not_applicable:
            click.echo(f"{name:<22} not applicable: judged only on a fault-free run's trace (CONFORMANCE.md R1839)")
    sys.exit(1 if failed else EXIT_CUT if not_judged else 0)  # (OstlabGroup swallows click's Exit)


def _finite(ctx, param, value):
    """R1720: a time bound is a finite number of seconds."""
    if value is not None and not 0 < value <= 1e9:
        raise InputError(f"must be a number of seconds in (0, 1e9], got {value}", field="--max-seconds")
    return value


@click.command("check")
@click.option("--protocol", default="ccp", show_default=True, type=click.Choice(sorted(PROTOCOLS)))
@click.option("--deadlock", "scheme", default=None, help="Deadlock handling scheme (protocols that have one).")
@click.option("--agents", "-n", type=int, default=None, help="Number of agents N (1..8).")
@click.option("--objects", "-m", type=int, default=None, help="Number of objects M (0..8).")
@click.option("--scenario", "scenario_path", type=click.Path(dir_okay=False), default=None,
              help="Check this scenario (N, M <= 8) instead of a generated instance.")
@click.option("--max-delay", default=1, show_default=True, type=click.IntRange(1, 8),
              help="Every message takes 1..D steps.")
@click.option("--latency", type=click.IntRange(1, 8), default=None,
              help="The protocol's latency parameter L (default: the delay bound D).")
@click.option("--seed", "-s", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1),
              help="Seed of the instance's generator (R1708).")
@click.option("--batch-size", type=click.IntRange(1, None), default=None,
              help="ccp-batch's batch size K (default: the protocol's).")
@click.option("--reduction", default="none", show_default=True, type=click.Choice(["none", "por"]),
              help="Partial-order reduction (R1718); every verdict can be checked both ways.")
@click.option("--engine", default="compact", show_default=True, type=click.Choice(["compact", "reference"]),
              help="The compact search (R1714) or the plain reference search over frozen states (R1716).")
@click.option("--visited", default="exact", show_default=True, type=click.Choice(["exact", "fingerprint"]),
              help="Keep visited states exactly, or as 64-bit fingerprints (R1719).")
@click.option("--max-states", default=50_000_000, show_default=True, type=click.IntRange(1, None),
              help="Stop after this many distinct states (incomplete, exit 4; R1720).")
@click.option("--max-seconds", type=click.FloatRange(0, 1e9, min_open=True), default=None, callback=_finite,
              help="Stop after this long (incomplete, exit 4; R1720).")
@click.option("--max-memory", default=None, help="Stop when the process holds this much memory, e.g. 4G "
              "(incomplete, exit 4; default: 80% of the memory this process may use; R1720).")
@click.option("--counterexample", "cx_path", default=None, type=click.Path(dir_okay=False),
              help="Where to write the counterexample trace.")
@click.option("--force", is_flag=True, help="Overwrite a --counterexample file that ostlab did not write (R2201).")
@click.option("--progress/--no-progress", default=None,
              help="States explored, on stderr (default: when stderr is a terminal).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("--timings", is_flag=True, help="With --json, add the time, rate and memory (vary by machine).")
def check_cmd(protocol, scheme, agents, objects, scenario_path, max_delay, latency, seed, batch_size, reduction,
              engine, visited, max_states, max_seconds, max_memory, cx_path, force, progress, as_json, timings):
    """Explore every delivery order, delay and agent order of a small instance (SPEC.md chapter 17).

    Exit status: 0 no violation, 4 a state, time or memory bound reached, 10 deadlock, 11 safety,
    12 consistency, 13 termination, 14 timing (R1707).
    """
    from ..properties import MAX_AGENTS, MAX_OBJECTS
    from ..properties._search import get_default_memory_bound, parse_memory_size

    memory_bound = parse_memory_size(max_memory) if max_memory is not None else get_default_memory_bound()
    if engine == "reference" and (reduction != "none" or visited != "exact"):
        raise InputError("the reference engine explores every state exactly: use --engine compact for "
                         "--reduction por or --visited fingerprint", field="--engine")
    model_cls = get_model(protocol)
    schemes = getattr(model_cls, "deadlock_schemes", ())
    if scheme is not None and not schemes:
        raise InputError(f"protocol {protocol} has no deadlock handling schemes", field="--deadlock")
    if scheme is not None and scheme not in schemes:
        raise InputError(f"unknown scheme {scheme!r}; known: {', '.join(schemes)}", field="--deadlock")
    latency = max_delay if latency is None else latency
    if scenario_path is not None:
        if agents is not None or objects is not None:
            raise InputError("give either --scenario or --agents/--objects, not both", field="--scenario")
        from dataclasses import replace

        from ..spec.scenario import load_scenario

        scenario = replace(load_scenario(scenario_path), latency=latency)
        if scenario.agents > MAX_AGENTS or len(scenario.objects) > MAX_OBJECTS:
            raise InputError(f"explicit-state checking takes at most {MAX_AGENTS} agents and {MAX_OBJECTS} objects",
                             source=scenario_path)
        agents, objects = scenario.agents, len(scenario.objects)
    else:
        if agents is None or objects is None:
            raise InputError("needs --agents and --objects (or --scenario)", field="--agents")
        scenario = build_instance(agents, objects, seed=seed, latency=latency)
    extra = {}
    if scheme is not None:
        extra["deadlock"] = scheme
    if batch_size is not None:
        if protocol != "ccp-batch":
            raise InputError(f"only ccp-batch has a batch size, not {protocol}", field="--batch-size")
        extra["batch_size"] = batch_size
    model = model_cls(scenario, max_delay=max_delay, latency=latency, **extra)
    if cx_path:
        from ..outputs import check_outputs

        check_outputs([cx_path], force=force)  # R2202: refuse before exploring, not after
    from ..progress import make_bar

    with make_bar(max_states, "check (distinct states, bar ends at --max-states)", "state", progress) as bar:
        try:
            report = explore(model, max_states=max_states, progress=lambda n: bar.update(n - bar.n), engine=engine,
                             reduction=reduction, visited=visited, max_seconds=max_seconds,
                             max_memory=memory_bound)
        except MemoryError:
            raise InputError(f"ran out of memory: bound the search with --max-memory (below "
                             f"{memory_bound / 2**30:.1f} GiB), --max-states or --max-seconds, or use --reduction "
                             f"por", field="--max-memory") from None
    out = report.to_json()
    if timings:  # R1721: the machine's figures, kept out of the comparable report unless asked for
        out["timings"] = {"seconds": round(report.seconds, 3), "peak_memory_bytes": report.peak_memory,
                          "memory_per_state_bytes": round(report.memory_per_state),
                          "states_per_second": round(report.distinct / report.seconds) if report.seconds > 0
                          else None}
    if report.violation is not None:
        events = replay_path(model_cls(scenario, max_delay=max_delay, latency=latency, **extra), report.path,
                             report.violation)
        scheme_part = f"-{scheme}" if scheme else ""
        path = cx_path or os.path.join(DEFAULT_COUNTEREXAMPLE_DIR, f"counterexample-{protocol}{scheme_part}-n{agents}"
                                                                   f"-m{objects}-d{max_delay}-s{seed}.mcap")
        out["counterexample"] = write_events(path, scenario, build_counterexample_config(
            protocol, extra, seed, max_delay, latency, report), events, force=force)
    if as_json:
        click.echo(dump_json(out))
    else:
        rate = report.distinct / report.seconds if report.seconds > 0 else float("inf")
        where = scenario_path or f"seed {seed}"
        click.echo(f"ostlab check --protocol {protocol}{' --deadlock ' + scheme if scheme else ''}: N={agents}, "
                   f"M={objects}, {scenario.area.width}x{scenario.area.height}, {where}, delays 1..{max_delay}, "
                   f"latency {latency}")
        for line in format_search_lines(report):
            click.echo(line)
        click.echo(f"  time       {report.seconds:.2f} s ({rate:.0f} distinct states/s)")
        if report.violation is None:
            bounds = {"states": f"state limit {max_states}", "seconds": f"time limit {max_seconds} s",
                      "memory": f"memory limit {memory_bound / 2**30:.2f} GiB"}
            done = "no violation in any reachable state" if report.verdict == "ok" else \
                f"{bounds.get(report.stopped, 'a bound')} reached: exploration incomplete"
            click.echo(f"  verdict    {report.verdict}: {done}")
        else:
            v = report.violation
            click.echo(f"  verdict    {v.kind}: {v.message}")
            click.echo(f"  shortest counterexample: {len(report.path)} actions, written to {out['counterexample']}")
    sys.exit(EXIT_CODES[report.verdict])


def format_search_lines(report) -> list[str]:
    """R1721: the report's lines on states, depth, memory and the reduction."""
    lines = [f"  states     {report.generated} generated, {report.distinct} distinct, {report.terminal} terminal",
             f"  depth      {report.depth} actions (up to step {report.max_step})"]
    if report.engine == "compact":
        mem = f"  memory     peak {report.peak_memory / 2**20:.0f} MiB, {report.memory_per_state:.0f} bytes a state; " \
              f"visited set {report.visited}, at most {report.peak_window} states held"
        if report.collision_bound is not None:
            mem += f", fingerprint collision probability <= {report.collision_bound:.1e}"
        lines.append(mem)
        if report.reduction == "por":
            lines.append(f"  reduction  por: {report.pruned} of {report.enabled} enabled actions not taken "
                         f"(factor {report.enabled / max(1, report.enabled - report.pruned):.2f} on transitions), "
                         f"{report.passed} states passed through")
    else:
        lines.append(f"  memory     peak {report.peak_memory / 2**20:.0f} MiB (reference engine)")
    return lines


COMMANDS = [check_trace_cmd, check_cmd]
