"""Trace commands: ``replay`` (info, --verify, --at, --render, --gif), ``diff`` and ``export foxglove`` (spec/TRACE.md)."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile

import click

from ..cli import dump_json
from ..progress import progress_option
from ..spec.errors import InputError
from ..traces import diff_traces, get_state_at, open_trace
from ..traces.reader import get_first_step_cut_error

__all__ = ["COMMANDS", "replay_cmd", "diff_cmd", "export_group", "verify_trace", "format_info", "format_state"]

EXIT_DIFFERENT = 1


def _dash(value) -> str:
    """R2214: a missing value prints as a dash, never as Python's None."""
    return "-" if value is None else str(value)


def format_info(reader) -> str:
    """The readable summary of a trace: configuration, channels, truncation, verdict."""
    cfg = reader.run_config
    lines = [f"{reader.path}: {reader.format}, protocol {_dash(cfg.get('protocol'))}, engine {_dash(cfg.get('engine'))}, "
             f"seed {_dash(cfg.get('seed'))}, spec {_dash(cfg.get('spec_version'))}, "
             f"ostlab {_dash(cfg.get('ostlab_version'))}"]
    if reader.truncated_after is not None and reader.truncated_after < 0:
        lines.append("  cut before the end of its first step (no footer, no complete step: R1233)")
    elif reader.truncated_after is not None and reader.summary is not None:  # R1230: only the file's end is lost
        lines.append(f"  truncated after step {reader.truncated_after} (no footer, but the summary was read: "
                     "the run is complete)")
    elif reader.truncated_after is not None:
        lines.append(f"  truncated after step {reader.truncated_after} (no footer: the run was cut short)")
    counts = reader.channel_counts()
    lines.append("  channel            messages")
    for topic, n in counts.items():
        lines.append(f"  {topic:<18} {n:>8}")
    s = reader.summary
    if s:
        lines.append(f"  verdict {_dash(s.get('verdict'))}, makespan {_dash(s.get('makespan'))}, "
                     f"steps {_dash(s.get('steps'))}")
    if cfg.get("engine") == "model-checker":
        lines.append(f"  a model-checker counterexample: {len(cfg.get('path') or [])} actions to a "
                     f"{_dash(cfg.get('violation'))} violation, delays 1..{_dash(cfg.get('max_delay'))}")
    return "\n".join(lines)


def format_state(state: dict) -> str:
    """The readable form of a reconstructed state."""
    lines = [f"state at the start of step {state['step']}",
             "  agent  position     state       target  task  modules (search/comm/motion)"]
    for a in state["agents"]:
        m = a["modules"]
        pos = f"({a['position'][0]},{a['position'][1]})"
        tgt = "-" if a.get("target") is None else a["target"]
        lines.append(f"  {a['id']:>5}  {pos:<11}  {a['state']:<10}  {tgt!s:>6}  {a.get('task_index', '-')!s:>4}  "
                     f"{m.get('search')}/{m.get('comm')}/{m.get('motion')}")
    counts: dict[str, int] = {}
    for o in state["objects"]:
        counts[o["status"]] = counts.get(o["status"], 0) + 1
    lines.append("  objects: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("waiting", "carried", "delivered")))
    for o in state["objects"]:
        if o["status"] == "carried":
            lines.append(f"    object {o['id']} carried at ({o['position'][0]},{o['position'][1]})")
    return "\n".join(lines)


def verify_trace(path: str, *, context: int = 3):
    """R1216: re-run the trace's run configuration and compare the new events with the trace's."""
    from ..recording import record_run, request_from_trace

    with open_trace(path) as reader:
        if reader.run_config.get("engine") == "model-checker":
            return verify_counterexample(path, reader, context=context)
        request = request_from_trace(reader)
    request = dataclasses.replace(request, engine="step")  # R1952: checked against the reference engine
    fd, tmp = tempfile.mkstemp(suffix=".mcap", prefix="ostlab-verify-")
    os.close(fd)
    try:
        record_run(request, tmp, force=True)  # (our own temporary file)
        report = diff_traces(path, tmp, context=context)
    finally:
        os.unlink(tmp)
    report.b_path = "<re-run>"
    return report


def verify_counterexample(path: str, reader, *, context: int = 3):
    """R1713: re-check a model-checker counterexample: replay its path through the model, compare events.

    The path's every action must be enabled in its state, its end must show the recorded violation,
    and the replayed events must equal the trace's (as ``ostlab diff`` compares them).
    """
    from .properties import write_events
    from ..properties import get_model, parse_path_json, recheck_path
    from ..spec.errors import InputError
    from ..spec.scenario import parse_scenario

    cfg = reader.run_config
    try:
        model_cls = get_model(str(cfg["protocol"]))
        options = {str(k): v for k, v in dict(cfg.get("options") or {}).items()}
        model = model_cls(parse_scenario(reader.scenario_json, source=f"{path}: scenario.json"),
                          max_delay=int(cfg["max_delay"]), latency=int(cfg["latency"]), **options)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"counterexample configuration lacks protocol/max_delay/latency/options ({err})",
                         source=path, field="run_config") from None
    actions = parse_path_json(cfg.get("path"), source=path)
    click.echo(f"ostlab replay --verify: {path} is a model-checker counterexample; re-checking it by replaying "
               f"its {len(actions)}-action path through the {cfg['protocol']} model (R1713)", err=True)
    events, violation, problem = recheck_path(model, actions)
    if problem is None and (violation.kind if violation else None) != cfg.get("violation"):
        problem = f"the path ends in {violation.kind if violation else 'no violation'}, not {cfg.get('violation')}"
    if problem is not None:
        raise _CounterexampleDiverged(problem)
    fd, tmp = tempfile.mkstemp(suffix=".mcap", prefix="ostlab-verify-")
    os.close(fd)
    try:
        write_events(tmp, model.scenario, cfg, events, force=True)
        report = diff_traces(path, tmp, context=context)
    finally:
        os.unlink(tmp)
    report.b_path = "<model replay>"
    return report


class _CounterexampleDiverged(Exception):
    """R1713: a counterexample whose path does not replay through the model."""


@click.command("replay")
@click.argument("trace", type=click.Path(dir_okay=False))
@click.option("--verify", is_flag=True, help="Re-run from the trace's configuration and compare event by event.")
@click.option("--at", "at_step", type=int, default=None, help="Print the world state at the start of STEP.")
@click.option("--render", "render_step", type=int, default=None, help="Draw the map at STEP (with --out).")
@click.option("--out", "out_png", type=click.Path(dir_okay=False),
              help="Picture file for --render: .png, .svg or .pdf.")
@click.option("--gif", "gif_path", type=click.Path(dir_okay=False), help="Write the run as an animated GIF (.gif).")
@click.option("--every", type=click.IntRange(1, None), default=None, help="Steps between GIF frames.")
@click.option("--gantt", "gantt_path", type=click.Path(dir_okay=False),
              help="Draw the schedule chart (agents by time): .png, .svg or .pdf.")
@click.option("--force", is_flag=True, help="Overwrite existing files that ostlab did not write.")
@click.option("--context", default=3, show_default=True, type=click.IntRange(0, 1000),
              help="Events of context before a divergence (--verify).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@progress_option("--gif: frames drawn; --gantt: steps read")
def replay_cmd(trace, verify, at_step, render_step, out_png, gif_path, every, gantt_path, force, context, as_json,
               progress):
    """Inspect, verify, reconstruct or draw the run recorded in TRACE."""
    from ..outputs import check_outputs, open_output
    from ..traces.render import get_picture_format

    if verify:  # R2207: --verify does one thing; combining it with another action is refused
        for flag, value in (("--at", at_step), ("--render", render_step), ("--gif", gif_path),
                            ("--gantt", gantt_path)):
            if value is not None:
                raise InputError(f"cannot be combined with {flag} (run them as two commands)", field="--verify")
    if render_step is not None and not out_png:
        raise click.UsageError("--render STEP needs --out FILE (.png, .svg or .pdf)")
    if out_png and render_step is None:
        raise click.UsageError("--out needs --render STEP")
    if every is not None and not gif_path:
        raise click.UsageError("--every needs --gif FILE")
    # R2311: the formats are known before the trace is read; every output is checked before any is written
    outputs = {}
    if out_png:
        outputs[out_png] = get_picture_format(out_png)
    if gif_path:
        outputs[gif_path] = get_picture_format(gif_path, ("gif",), "--gif")
    if gantt_path:
        outputs[gantt_path] = get_picture_format(gantt_path, option="--gantt")
    if len(outputs) < sum(1 for p in (out_png, gif_path, gantt_path) if p):
        raise click.UsageError("--out, --gif and --gantt must name different files")
    if outputs:
        check_outputs(list(outputs), force=force)
    with open_trace(trace) as reader:
        cut = reader.truncated_after
        if cut is not None and cut < 0 and (verify or at_step is not None or outputs):
            raise get_first_step_cut_error(trace, "verify" if verify else "reconstruct or draw")
        if cut is not None and (at_step is not None or outputs):  # R2236: said only when the work goes on
            click.echo(f"ostlab: {trace}: truncated after step {cut}; using the readable prefix", err=True)
        did = False
        if at_step is not None:
            did = True
            state = get_state_at(reader, at_step)
            click.echo(dump_json(state) if as_json else format_state(state))
        if render_step is not None:
            from ..traces.render import render_map

            did = True
            with open_output(out_png, "wb", force=force, checked=True) as fh:
                render_map(reader, render_step, fh, outputs[out_png])
            click.echo(f"ostlab: wrote {out_png}", err=True)
        if gif_path:
            from ..progress import make_bar
            from ..traces.render import get_gif_steps, render_gif
            from ..traces.state import get_last_step

            did = True
            frames = len(get_gif_steps(get_last_step(reader), every, 100))
            with make_bar(frames, "ostlab replay --gif: frames", "frame", progress) as bar, \
                    open_output(gif_path, "wb", force=force, checked=True) as fh:
                frames = render_gif(reader, fh, every=every, progress=bar.update)
            click.echo(f"ostlab: wrote {gif_path} ({frames} frames)", err=True)
        if gantt_path:
            from ..progress import make_bar
            from ..traces.render import render_gantt
            from ..traces.view import build_gantt_data

            did = True
            with make_bar(None, "ostlab replay --gantt: steps read", "step", progress) as bar:
                data = build_gantt_data(reader, progress=bar.update)  # R2319: the chart's data alone
            with open_output(gantt_path, "wb", force=force, checked=True) as fh:
                render_gantt(data, fh, outputs[gantt_path])
            click.echo(f"ostlab: wrote {gantt_path}", err=True)
        if not did and not verify:
            if as_json:
                click.echo(dump_json({"path": trace, "format": reader.format, "run_config": reader.run_config,
                                      "channels": reader.channel_counts(), "truncated_after": reader.truncated_after,
                                      "summary": reader.summary}))
            else:
                click.echo(format_info(reader))
    if verify:
        try:
            report = verify_trace(trace, context=context)
        except _CounterexampleDiverged as err:
            if as_json:
                click.echo(dump_json({"identical": False, "problem": str(err)}))
            else:
                click.echo(f"DIVERGED: the counterexample does not replay through the model: {err}")
            sys.exit(EXIT_DIFFERENT)
        # R1216: a truncated trace is verified on its readable prefix
        same = report.first is None and report.truncated["b"] is None
        if as_json:
            click.echo(dump_json(dict(report.to_json(), identical=same)))
        else:
            click.echo(report.format_text().replace("ostlab diff:", "ostlab replay --verify:", 1))
            prefix = "" if report.truncated["a"] is None else " on the readable prefix"
            if report.b_path == "<model replay>":
                click.echo("re-checked: the path replays through the model to the same violation and the same events"
                           if same else "DIVERGED: the model's replay of the path differs from the trace")
            else:
                click.echo(f"identical{prefix}: the re-run gives the same events" if same else
                           "DIVERGED: the re-run differs from the trace")
        if not same:
            sys.exit(EXIT_DIFFERENT)  # (click.exceptions.Exit(1) is swallowed by OstlabGroup.main)


@click.command("diff")
@click.argument("a", type=click.Path(dir_okay=False))
@click.argument("b", type=click.Path(dir_okay=False))
@click.option("--ignore", "ignore_topics", multiple=True, help="Leave out CHANNEL (repeatable).")
@click.option("--ignore-field", "ignore_fields", multiple=True,
              help="Leave out field PATH, e.g. 'keyframe:agents[*].waypoint' or 'payload.position' (repeatable).")
@click.option("--context", default=3, show_default=True, type=click.IntRange(0, 1000),
              help="Events of context before the first divergence.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable report (ostlab-diff/1).")
def diff_cmd(a, b, ignore_topics, ignore_fields, context, as_json):
    """Compare traces A and B event by event; exit 0 equivalent, 1 different, 2 unreadable."""
    report = diff_traces(a, b, ignore_topics=ignore_topics, ignore_fields=ignore_fields, context=context)
    click.echo(dump_json(report.to_json()) if as_json else report.format_text())
    if not report.equivalent:
        sys.exit(EXIT_DIFFERENT)


@click.group("export")
def export_group():
    """Write a trace in a form other tools show: `export foxglove` adds the pictures Foxglove plays (R1270)."""


@export_group.command("foxglove")
@click.argument("trace", type=click.Path(dir_okay=False))
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Where to write it (default: TRACE's name with -foxglove.mcap).")
@click.option("--force", is_flag=True, help="Overwrite an existing file that ostlab did not write.")
@progress_option("events written")
def export_foxglove_cmd(trace, out_path, force, progress):
    """R1270: TRACE (ostlab-trace/1 or /2) with the picture channels that play in Foxglove."""
    from ..outputs import check_outputs, open_output
    from ..traces.export import export_foxglove, get_export_path

    out_path = out_path or get_export_path(trace)
    if os.path.abspath(out_path) == os.path.abspath(trace):
        raise InputError("the export would replace its own trace; name another file", field="--out")
    check_outputs([out_path], force=force)
    with open_trace(trace) as reader:
        if reader.truncated_after is not None and reader.truncated_after < 0:  # R1233, as replay refuses it
            raise get_first_step_cut_error(trace, "export")
        if reader.truncated_after is not None:
            click.echo(f"ostlab: {trace}: truncated after step {reader.truncated_after}; exporting the readable "
                       "prefix", err=True)
        from ..progress import make_bar

        with make_bar(None, "ostlab export foxglove: events", "event", progress) as bar, \
                open_output(out_path, "wb", force=force, checked=True) as fh:
            n = export_foxglove(reader, fh, progress=bar.update)
    click.echo(f"ostlab: wrote {out_path} ({n} events with the Foxglove pictures; layout: docs/foxglove-layout.json)",
               err=True)


COMMANDS = [replay_cmd, diff_cmd, export_group]
