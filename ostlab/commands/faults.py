"""Fault options of ``ostlab run`` and the ``ostlab campaign faults`` command (SPEC.md chapter 20)."""

from __future__ import annotations

import re
from collections import Counter
from typing import TYPE_CHECKING, Any, Callable

import click

from ..api import compute_object_owners, get_fault_schedule
from ..progress import progress_option
from ..spec.errors import InputError, InterpreterBug
from ..spec.jsontext import get_json_text
from ..spec.events import VERDICTS
from ..spec.faults import (
    DEFAULT_HEARTBEAT,
    FAULT_LIMITS,
    PROTOCOL_MESSAGE_KINDS,
    FaultSchedule,
    fault_schedule_to_json,
    parse_fault_schedule,
)
from ..spec.scenario import generate_scenario, load_json
from ..spec.world import Area

if TYPE_CHECKING:  # R1950: numpy and the engine load when a campaign runs, not at the CLI's start
    import numpy as np

    from ..refimpl.engine import RunOptions

__all__ = ["COMMANDS", "fault_options", "resolve_fault_options", "campaign_group", "run_fault_campaign"]

#: R2040: the protocols a campaign draws from (CCP and HCP twice as often: they have the most options).
CAMPAIGN_PROTOCOLS = ("ccp", "ccp", "hcp", "hcp", "ccp-batch", "ccp-coordinator")
#: R2040: HCP's deadlock schemes as a campaign draws them (the timeout scheme half the time).
CAMPAIGN_HCP_SCHEMES = ("timeout", "timeout", "priority", "none")

_CRASH = re.compile(r"^(\d{1,6})@(\d{1,10})$")
_MISS = re.compile(r"^(\d{1,6}):(\d{1,7})$")


def fault_options(fn: Callable) -> Callable:
    """The fault options of ``ostlab run``, grouped (R2018); they arrive in ``**kwargs``."""
    opts = [
        click.option("--faults", "faults_file", type=click.Path(dir_okay=False),
                     help="Fault schedule file (ostlab-faults/1, SPEC.md chapter 20)."),
        click.option("--fault-seed", type=click.IntRange(0, FAULT_LIMITS["seed"]), default=None,
                     help="Seed of the random channel faults (needed with --loss/--dup/--delay-max/--reorder)."),
        click.option("--loss", type=click.FloatRange(0, 1), default=None, help="Probability a copy is lost."),
        click.option("--dup", type=click.FloatRange(0, 1), default=None, help="Probability a copy is duplicated."),
        click.option("--delay-max", type=click.IntRange(0, FAULT_LIMITS["delay_max"]), default=None,
                     help="Largest random extra delay of a copy, in steps."),
        click.option("--reorder", type=click.FloatRange(0, 1), default=None,
                     help="Probability a recipient's copies of a step arrive in reverse order."),
        click.option("--crash", multiple=True, metavar="AGENT@STEP", help="Crash AGENT at the start of STEP."),
        click.option("--miss", multiple=True, metavar="AGENT:OBJECT", help="AGENT's sensor misses OBJECT."),
        click.option("--reliable", is_flag=True, help="CCP over the reliable broadcast layer (R2020)."),
        click.option("--recover", is_flag=True, help="CCP crash detection and re-coordination (R2030)."),
        click.option("--heartbeat", type=click.IntRange(1, FAULT_LIMITS["heartbeat"]), default=None,
                     help=f"Steps between heartbeats with --recover (default {DEFAULT_HEARTBEAT})."),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def resolve_fault_options(scenario: Any, protocol: str, kw: dict) -> tuple[FaultSchedule | None, dict]:
    """R2018: the fault schedule that ``ostlab run``'s fault options describe (checked, R2012), and the
    fault-tolerance keywords of :func:`ostlab.api.get_run_options` (``reliable``, ``recover``, ``heartbeat``)."""
    path = kw.get("faults_file")
    data: dict = parse_and_dump(path) if path else {"format": "ostlab-faults/1"}
    rates = {k: kw.get(k) for k in ("loss", "dup", "delay_max", "reorder")}
    if any(v is not None for v in rates.values()):
        if kw.get("fault_seed") is None:
            raise InputError("random faults need a seed: give --fault-seed", field="--fault-seed")
        if "random" in data:
            raise InputError("the fault file already has a random section; drop one of the two", field="--loss")
        data["random"] = {"seed": kw["fault_seed"], "loss": rates["loss"] or 0.0, "duplicate": rates["dup"] or 0.0,
                          "delay_max": rates["delay_max"] or 0, "reorder": rates["reorder"] or 0.0}
    elif kw.get("fault_seed") is not None:
        raise InputError("--fault-seed needs a rate: --loss, --dup, --delay-max or --reorder", field="--fault-seed")
    for text in kw.get("crash") or ():
        m = _CRASH.match(text)
        if not m:
            raise InputError(f"must be AGENT@STEP (e.g. 2@100), got {get_json_text(text)}", field="--crash")
        data.setdefault("crash", []).append({"agent": int(m.group(1)), "step": int(m.group(2))})
    for text in kw.get("miss") or ():
        m = _MISS.match(text)
        if not m:
            raise InputError(f"must be AGENT:OBJECT (e.g. 2:5), got {get_json_text(text)}", field="--miss")
        data.setdefault("miss", []).append({"agent": int(m.group(1)), "object": int(m.group(2))})
    schedule = get_fault_schedule(data, scenario, protocol, source=path or "fault options")
    layers = {"reliable": bool(kw.get("reliable")), "recover": bool(kw.get("recover")),
              "heartbeat": kw.get("heartbeat")}
    return schedule, layers


def parse_and_dump(path: str) -> dict:
    """Read and validate a fault file; return its canonical JSON (so options can extend it)."""
    return fault_schedule_to_json(parse_fault_schedule(load_json(path), source=path))


# -- the campaign (R2040) --------------------------------------------------------------------------
def draw_campaign_run(k: int, rng: np.random.Generator) -> tuple[Any, RunOptions, dict]:
    """R2040: run k of a campaign: a small scenario, a fault schedule and options, all from ``rng``."""
    from ..refimpl.engine import RunOptions

    n = int(rng.integers(1, 6))
    m = int(rng.integers(0, 7))
    w = int(rng.integers(max(n, 4), 31))
    h = int(rng.integers(2, 13))
    latency = int(rng.integers(1, 3))
    scenario = generate_scenario(n, m, int(rng.integers(0, 2**31)), nmax=n, area=Area(w, h), latency=latency)
    data: dict = {"format": "ostlab-faults/1"}
    protocol = CAMPAIGN_PROTOCOLS[int(rng.integers(0, len(CAMPAIGN_PROTOCOLS)))]
    if rng.random() < (0.9 if protocol == "hcp" else 0.7):  # R2040: HCP mostly with message loss
        data["random"] = {"seed": int(rng.integers(0, 2**31)), "loss": round(0.02 + float(rng.random()) * 0.38, 3),
                          "duplicate": round(float(rng.random()) * 0.3, 3), "delay_max": int(rng.integers(0, 4)),
                          "reorder": round(float(rng.random()) * 0.5, 3)}
    if rng.random() < 0.4 and n > 1:
        data["crash"] = [{"agent": int(rng.integers(0, n)), "step": int(rng.integers(0, 200))}]
    owners = compute_object_owners(scenario)
    if rng.random() < 0.3 and m > 0:
        i = int(rng.integers(0, m))
        data["miss"] = [{"agent": owners[i], "object": i}]
    kinds = PROTOCOL_MESSAGE_KINDS[protocol]
    if rng.random() < 0.3 and n > 1:
        data["drop"] = [{"kind": kinds[int(rng.integers(0, len(kinds)))],
                         "from": int(rng.integers(0, n)), "nth": int(rng.integers(0, 3))}]
    schedule = parse_fault_schedule(data)
    mode = int(rng.integers(0, 4)) if protocol == "ccp" else 0  # plain, reliable, recover, both
    extra = [("reliable", True)] * (mode in (1, 3)) + [("recover", True)] * (mode in (2, 3))
    if protocol == "hcp":
        extra.append(("deadlock", CAMPAIGN_HCP_SCHEMES[int(rng.integers(0, len(CAMPAIGN_HCP_SCHEMES)))]))
    extra = tuple(sorted(extra))
    return scenario, RunOptions(protocol=protocol, extra=extra, faults=None if schedule.is_empty else schedule), data


def run_fault_campaign(runs: int, seed: int, progress: Callable[[int], None] | None = None) -> dict:
    """R2040: ``runs`` random faulty runs; counts of inputs, faults, verdicts and anything lost."""
    import numpy as np

    from ..refimpl.engine import run_scenario

    rng = np.random.Generator(np.random.PCG64(seed))
    verdicts: Counter = Counter()
    injected: Counter = Counter()
    lost: list[dict] = []
    completed = 0
    modes: Counter = Counter()
    for k in range(runs):
        scenario, options, data = draw_campaign_run(k, rng)
        modes["+".join([options.protocol] + [name if value is True else f"{name}={value}"
                                             for name, value in options.extra]
                       + (["loss"] if (data.get("random") or {}).get("loss") else []))] += 1
        try:
            result = run_scenario(scenario, options)
        except (InterpreterBug, Exception) as err:  # noqa: BLE001 - a campaign records, never stops
            lost.append({"run": k, "error": f"{type(err).__name__}: {' '.join(str(err).split())[:200]}",
                         "faults": data})
            if progress:
                progress(k)
            continue
        verdict = result.summary.get("verdict")
        if verdict not in VERDICTS:
            lost.append({"run": k, "error": f"no verdict ({verdict!r})", "faults": data})
        else:
            completed += 1
            verdicts[verdict] += 1
        for name, count in result.summary.get("faults", {}).get("injected", {}).items():
            injected[name] += count
        if progress:
            progress(k)
    return {
        "inputs": runs,
        "completed": completed,
        "verdicts": {v: verdicts.get(v, 0) for v in VERDICTS},
        "faults_injected": dict(sorted(injected.items())),
        "faults_total": sum(injected.values()),
        "modes": dict(sorted(modes.items())),
        "lost": len(lost),
        "lost_runs": lost[:20],
        "seed": seed,
    }


@click.group("campaign")
def campaign_group():
    """Long randomized campaigns (not run in CI)."""


@campaign_group.command("faults")
@click.option("--runs", default=1000, show_default=True, type=click.IntRange(1, 10_000_000),
              help="How many random faulty runs.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1),
              help="Seed of the campaign's numpy PCG64 generator.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@progress_option("runs done")
def campaign_faults(runs, seed, as_json, progress):
    """R2040: run RUNS random scenarios under random fault schedules; print what happened."""
    from ..cli import dump_json  # late: ostlab.cli imports this module to register it
    from ..progress import make_bar

    with make_bar(runs, "campaign faults", "run", progress) as bar:  # R2215
        report = run_fault_campaign(runs, seed, progress=lambda k: bar.update(1))
    if as_json:
        click.echo(dump_json(report))
        return
    click.echo(f"ostlab campaign faults: {runs} runs, seed {seed}")
    click.echo(f"  inputs tried      {report['inputs']}")
    click.echo(f"  runs completed    {report['completed']}")
    click.echo(f"  faults injected   {report['faults_total']}  "
               + " ".join(f"{k}={v}" for k, v in report["faults_injected"].items()))
    click.echo("  verdicts          " + " ".join(f"{k}={v}" for k, v in report["verdicts"].items()))
    click.echo("  modes             " + " ".join(f"{k}={v}" for k, v in report["modes"].items()))
    click.echo(f"  lost              {report['lost']} (runs without a verdict or with an exception)")
    for item in report["lost_runs"]:
        click.echo(f"    run {item['run']}: {item['error']} faults={dump_json(item['faults'])[:300]}")
    if report["lost"]:
        raise click.exceptions.Exit(1)


COMMANDS = [campaign_group]
