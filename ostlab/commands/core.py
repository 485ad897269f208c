"""Core commands: ``run``, ``scenario generate``, ``spec draw``, ``bench`` (``schedule`` is in commands/schedule.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import click

from ..api import ENGINE_NAMES  # R1952: the engines of --engine (the API's, R2509)
from ..cli import dump_json
from .faults import fault_options, resolve_fault_options
from ..inputs import resolve_scenario
from ..spec.errors import InputError
from ..spec.machines import PROTOCOLS, machine_to_dot
from ..spec.options import parse_protocol_options
from ..spec.scenario import dump_scenario, generate_scenario
from ..spec.world import Area

__all__ = ["COMMANDS", "run_cmd", "scenario_group", "spec_group", "format_summary", "get_verdict_line", "format_faults"]




def _ids(ids, most: int = 5) -> str:
    """R2282: a list of ids, the first ``most`` of them and how many more."""
    ids = list(ids or [])
    head = ", ".join(str(i) for i in ids[:most])
    return head + (f" (+{len(ids) - most} more)" if len(ids) > most else "") if ids else "-"


def get_verdict_line(summary: dict) -> str:
    """R2282: the verdict on one line: for a run that did not finish, after how many steps and why.

    >>> get_verdict_line({"verdict": "deadlock", "steps": 40, "detail": {"waiting": [{"agent": 0}, {"agent": 2}],
    ...                   "crashed": [1]}})
    'deadlock after 40 steps: no message in flight and no agent can act; waiting: agents 0, 2; crashed: 1'
    """
    verdict = summary.get("verdict")
    if verdict == "finished":
        return "finished"
    d = summary.get("detail") or {}
    steps = summary.get("steps")
    head = f"{verdict if verdict is not None else '-'} after {steps if steps is not None else '-'} steps"
    parts = []
    if verdict == "deadlock":
        waiting = [w.get("agent") for w in d.get("waiting") or () if isinstance(w, dict)]
        parts.append("no message in flight and no agent can act; waiting: agents " + _ids(waiting))
        if d.get("cycle"):
            parts.append("wait-for cycle " + " -> ".join(str(a) for a in list(d["cycle"]) + list(d["cycle"])[:1]))
    elif verdict == "stranded":
        parts.append(f"every agent is done but {len(d.get('undelivered') or ())} object(s) were never delivered: "
                     + _ids(d.get("undelivered")))
    elif verdict == "did_not_terminate":
        stuck = [w.get("agent") for w in d.get("stuck") or () if isinstance(w, dict)]
        parts.append(f"the step budget {summary.get('budget', '-')} ran out; unfinished: agents " + _ids(stuck))
    for key, name in (("crashed", "crashed"), ("dropped", "dropped objects"), ("missed", "missed objects")):
        if d.get(key):
            parts.append(f"{name}: {_ids(d[key])}")
    return head + (": " + "; ".join(parts) if parts else "")


def format_faults(faults: dict) -> str:
    """R2282: the faults record (R2017) as one readable line: the kinds injected, the crashed agents, the layers'."""
    injected = faults.get("injected") or {}
    parts = ["injected " + (", ".join(f"{k} {v}" for k, v in sorted(injected.items()) if v) or "none")]
    if faults.get("crashed"):
        parts.append("crashed agents " + _ids(faults["crashed"]))
    for layer in ("reliable", "recovery"):
        if isinstance(faults.get(layer), dict):
            parts.append(layer + " " + ", ".join(f"{k} {v}" for k, v in sorted(faults[layer].items())))
    return "; ".join(parts)


def format_summary(summary: dict, title: str) -> str:
    """R2282: the readable form of a run summary (``--json`` prints the whole record, detail included)."""
    lines = [title]
    add = lines.append
    add(f"  verdict       {get_verdict_line(summary)}")
    ms = summary.get("makespan")
    add(f"  makespan      {ms} steps" if ms is not None else "  makespan      - (the run did not finish)")
    if summary.get("search_time") is not None:
        add(f"  search time   {summary['search_time']} steps")
    if summary.get("coordination_start") is not None:
        add(f"  coordination  steps {summary['coordination_start']}..{summary['coordination_end']}")
    add(f"  objects       {summary['delivered']}/{summary['objects']} delivered")
    msg = summary["messages"]
    add(f"  messages      {msg['sent']} sent, {msg['delivered']} delivered")
    add("  agent   cost  state      objects (schedule order)")
    for a in summary["agents"]:
        cost = a["cost"] if a["cost"] is not None else "-"
        objs = " ".join(str(o) for o in a.get("objects", [])) or "-"
        add(f"  {a['id']:>5} {cost:>6}  {a['state']:<10} {objs}")
    if summary.get("faults"):
        add(f"  faults        {format_faults(summary['faults'])}")
    return "\n".join(lines)


def as_flag_error(err: InputError) -> InputError:
    """R2509: an error of the Python API about keyword ``name`` (``name=True``) told as the flag ``--name``."""
    import re

    if err.source is not None or not err.field or err.field.startswith("--"):
        return err
    reason = re.sub(r"\b([a-z_]+)=True\b", lambda m: "--" + m.group(1).replace("_", "-"), err.reason)
    return InputError(reason, field="--" + err.field.replace("_", "-"))


def describe_scenario(s, path: str | None) -> str:
    where = path if path else "built-in default scenario"
    seed = f", seed {s.seed}" if s.seed is not None else ""
    return f"{where}: N={s.agents}, M={len(s.objects)}, {s.area.width}x{s.area.height}{seed}"


#: R2206: a run whose verdict is not ``finished`` is a negative verdict: exit 1.
EXIT_NEGATIVE = 1


@click.command("run")
@click.argument("scenario", required=False, type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--protocol", default="ccp", show_default=True, type=click.Choice(sorted(PROTOCOLS)),
              help="Cooperation protocol.")
@click.option("--engine", default="fast", show_default=True, type=click.Choice(ENGINE_NAMES),
              help="Simulation engine: fast (event-driven) or step (the reference, R606); the same events (R1952).")
@click.option("--keyframe-interval", default=100, show_default=True, type=click.IntRange(1, None),
              help="Steps between keyframes in the event stream.")
@click.option("--budget", type=click.IntRange(1, None), default=None,
              help="Step budget (default: derived from the scenario, R903).")
@click.option("--deadlock", default=None, metavar="none|priority|timeout",
              help="HCP deadlock handling (default priority, R1330).")
@click.option("--timeout", "timeout_steps", type=int, default=None,
              help="HCP with --deadlock timeout: steps before a request is abandoned (R1332).")
@click.option("--backoff", type=int, default=None,
              help="HCP with --deadlock timeout: the back-off unit in steps (R1332).")
@click.option("--batch-size", type=int, default=None, help="ccp-batch: objects found that start a batch (R1420).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of the table.")
@click.option("--trace", "trace_path", type=click.Path(dir_okay=False),
              help="Record the trace here (default: ostlab-runs/<scenario>-<protocol>.mcap).")
@click.option("--no-trace", is_flag=True, help="Do not record a trace.")
@click.option("--foxglove", is_flag=True,
              help="Record the Foxglove pictures in the trace too (R1270; else `ostlab export foxglove` adds them).")
@click.option("--force", is_flag=True, help="Overwrite a --trace file that ostlab did not write (R2201).")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar on stderr for the step engine (default: when stderr is a terminal).")
@click.option("--max-memory", default=None, metavar="SIZE",
              help="Refuse a run that would need more memory (R210): 2G, 512M, bytes or none "
                   "(default: $OSTLAB_MAX_MEMORY, else 2GiB).")
@fault_options  # chapter 20: --faults, --fault-seed, --loss, --dup, --delay-max, --reorder, --crash, ...
def run_cmd(scenario, protocol, engine, keyframe_interval, budget, deadlock, timeout_steps, backoff, batch_size,
            as_json, trace_path, no_trace, foxglove, force, progress, max_memory, **fault_kw):
    """Run SCENARIO (default: the paper's map, N=10, M=20, seed 0; '-' reads stdin) to the end.

    Exit status: 0 the run finished, 1 its verdict is stranded, deadlock or did_not_terminate (R2206),
    2 bad input.
    """
    if no_trace and trace_path:
        raise InputError("cannot be combined with --trace (one says where to record, the other not to record)",
                         field="--no-trace")  # R2207
    if no_trace and foxglove:
        raise InputError("cannot be combined with --foxglove (the pictures go into the trace)",
                         field="--no-trace")  # R2207
    from ..api import execute, get_run_options
    from ..runner import RunRequest

    given = {k: v for k, v in (("deadlock", deadlock), ("timeout", timeout_steps), ("backoff", backoff),
                                ("batch_size", batch_size)) if v is not None}
    extra = parse_protocol_options(protocol, given)  # R1302, R1403: named as flags, before the scenario is read
    s = resolve_scenario(scenario)
    faults, layers = resolve_fault_options(s, protocol, fault_kw)  # R2018
    try:  # R2509: the Python API's calls, its keyword errors told as this command's flags
        options = get_run_options(s, protocol, faults=faults, keyframe_interval=keyframe_interval, budget=budget,
                                  **layers, **given)
    except InputError as err:
        raise as_flag_error(err) from None
    if not no_trace:
        from ..recording import default_trace_path

        trace_path = trace_path or default_trace_path(scenario, protocol, extra)
    result = execute(RunRequest(s, options, engine), trace=None if no_trace else trace_path, force=force,
                     progress=progress, foxglove=foxglove, max_memory=max_memory).result
    if not no_trace:
        click.echo(f"ostlab: trace written to {trace_path}", err=True)
    if as_json:
        click.echo(dump_json(result.summary))
    else:
        click.echo(format_summary(result.summary, f"ostlab run --protocol {protocol}: {describe_scenario(s, scenario)}"))
    if result.summary.get("verdict") != "finished":
        sys.exit(EXIT_NEGATIVE)  # R2206 (click.exceptions.Exit is swallowed by OstlabGroup.main)


@click.group("scenario")
def scenario_group():
    """Make and inspect scenario files."""


@scenario_group.command("generate")
@click.option("--agents", "-n", required=True, type=int, help="Number of agents N.")
@click.option("--objects", "-m", required=True, type=int, help="Number of objects M.")
@click.option("--seed", "-s", required=True, type=int, help="Seed of numpy's PCG64 generator.")
@click.option("--nmax", default=10, show_default=True, type=int, help="Largest n_i (capped at N).")
@click.option("--width", default=500, show_default=True, type=click.IntRange(1, 100_000))
@click.option("--height", default=200, show_default=True, type=click.IntRange(1, 100_000))
@click.option("--out", "-o", type=click.Path(dir_okay=False, allow_dash=True),
              help="Write here instead of stdout ('-' is stdout).")
@click.option("--force", is_flag=True, help="Overwrite an --out file that ostlab did not write (R2201).")
def scenario_generate(agents, objects, seed, nmax, width, height, out, force):
    """Generate a scenario as the paper's section 5 does (R206); refuse more objects than exist (R208)."""
    from ..outputs import check_outputs, write_output

    if out:
        check_outputs([out], force=force)  # R2202: before the work
    try:
        s = generate_scenario(agents=agents, objects=objects, seed=seed, nmax=nmax, area=Area(width, height))
    except InputError as err:
        flags = {"agents": "--agents", "objects": "--objects", "seed": "--seed", "nmax": "--nmax", "area": "--width"}
        raise InputError(err.reason, field=flags.get(err.field, err.field)) from None
    text = dump_scenario(s)
    if out and out != "-":
        write_output(out, text, force=force)
        click.echo(f"ostlab: wrote {out}", err=True)
    else:
        click.echo(text, nl=False)


@click.group("spec")
def spec_group():
    """The specification's tables and rules."""


@spec_group.command("draw")
@click.option("--protocol", default="ccp", show_default=True, type=click.Choice(sorted(PROTOCOLS)))
@click.option("--out", "-o", "out_dir", default="spec-diagrams", show_default=True,
              type=click.Path(file_okay=False), help="Folder for the diagrams.")
@click.option("--no-graphviz", is_flag=True, help="Draw with matplotlib even where Graphviz is installed.")
@click.option("--force", is_flag=True, help="Overwrite diagram files that ostlab did not write (R2201).")
def spec_draw(protocol, out_dir, no_graphviz, force):
    """Write the protocol's state machines as DOT (and PNG where graphviz or matplotlib is present)."""
    from ..outputs import check_outputs, write_output

    p = PROTOCOLS[protocol]
    machines = (p.global_machine, *p.modules)
    bases = [os.path.join(out_dir, f"{protocol}-{m.name}") for m in machines]
    check_outputs([b + ext for b in bases for ext in (".dot", ".png")], force=force)  # R2202: all before any
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create the folder: {err.strerror or err}", source=out_dir) from None
    written = []
    for machine, base in zip(machines, bases):
        dot = machine_to_dot(machine)
        write_output(base + ".dot", dot, force=force, checked=True)
        written.append(base + ".dot")
        png = base + ".png"
        # R2314: Graphviz when it is installed, else the matplotlib drawing; either shows every row
        if shutil.which("dot") and not no_graphviz:
            done = subprocess.run(["dot", "-Tpng", "-Gdpi=110"], input=dot.encode("utf-8"), capture_output=True)
            if done.returncode != 0:
                raise InputError(f"graphviz dot failed: {done.stderr.decode('utf-8', 'replace')[:200]}",
                                 source=base + ".dot")
            data = done.stdout
        else:
            from ..drawing import draw_machine_png

            data = draw_machine_png(machine)
        write_output(png, data, force=force, checked=True)
        written.append(png)
    for w in written:
        click.echo(w)


@click.command("bench", context_settings={"ignore_unknown_options": True, "allow_extra_args": True},
               add_help_option=False)
@click.argument("name", required=False)
@click.pass_context
def bench_cmd(ctx, name):
    """Run benchmark NAME (no NAME lists them); extra arguments go to the benchmark (NAME --help: its options)."""
    from ..bench import list_benchmarks, run_benchmark

    names = list_benchmarks()
    if name in ("-h", "--help") or (name is None and ({"-h", "--help"} & set(ctx.args))):
        click.echo(ctx.get_help())
        return
    if name is None:
        for n in names:
            click.echo(n)
        return
    if name not in names:
        raise InputError(f"unknown benchmark {name!r}; known: {', '.join(names)}", field="bench")
    run_benchmark(name, list(ctx.args))


COMMANDS = [run_cmd, scenario_group, spec_group, bench_cmd]
