"""``ostlab campaign fuzz``: a seeded fuzz campaign over every input boundary and every command (not run in CI)."""

from __future__ import annotations

import sys

import click

from ..cli import dump_json
from ..progress import make_bar, progress_option
from .faults import campaign_group

__all__ = ["COMMANDS", "campaign_fuzz"]


def _classes() -> list[str]:
    from ..fuzz_cli import CLASSES

    return ["mutation", *CLASSES]


@campaign_group.command("fuzz")
@click.option("--inputs", default=10_000, show_default=True, type=click.IntRange(1, 10_000_000),
              help="How many mutated documents to try (class 'mutation').")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1))
@click.option("--only", "only", multiple=True, type=click.Choice(_classes()),
              help="Run only this class (repeatable; default: every class).")
@click.option("--case-seconds", default=30, show_default=True, type=click.IntRange(1, 3600),
              help="Time limit of one command-line case; a case past it counts as a hang (R2222).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@progress_option("inputs and cases tried")
def campaign_fuzz(inputs, seed, only, case_seconds, as_json, progress):
    """Mutate valid documents, then run every command with hostile options, outputs and inputs (R2220-R2226).

    Exit 0 when nothing failed: no exit 3, no hang, no lost file, every refusal one line; else 1.
    """
    from ..fuzz_cli import CLASSES, format_table, run_cli_campaign
    from ..fuzzing import run_fuzz_campaign

    only = tuple(only)
    report: dict = {"seed": seed}
    failed = 0
    if not only or "mutation" in only:
        with make_bar(inputs, "fuzz: mutations", "input", progress) as bar:
            report["mutation"] = run_fuzz_campaign(inputs, seed, progress=bar.update)
        failed += len(report["mutation"]["lost"])
    cli_only = tuple(c for c in only if c in CLASSES)
    if not only or cli_only:
        with make_bar(None, "fuzz: command line", "case", progress) as bar:
            report["cli"] = run_cli_campaign(cli_only, seconds=case_seconds, progress=bar.update)
        failed += len(report["cli"]["failures"])
    if as_json:
        click.echo(dump_json(report))
    else:
        click.echo(f"ostlab campaign fuzz: seed {seed}")
        if "mutation" in report:
            m = report["mutation"]
            click.echo(f"  mutated documents: {m['inputs']}")
            for kind, counts in m["by_kind"].items():
                click.echo(f"    {kind:<9} accepted {counts['accepted']:>7}  rejected {counts['rejected']:>7}  "
                           f"lost {counts['lost']:>5}")
            click.echo(f"    runs of accepted scenarios: {m['runs']}  verdicts: {dump_json(m['verdicts'])}")
            click.echo(f"    lost: {len(m['lost'])}")
            for item in m["lost"][:10]:
                click.echo(f"      input {item['input']} ({item['kind']}): {item['error']}")
        if "cli" in report:
            c = report["cli"]
            click.echo(f"  command-line cases: {c['cases']} (hostile-input classes, R2226)")
            click.echo(format_table(c))
            if c["uncovered"]:
                click.echo(f"  commands without a base invocation (not fuzzed): {', '.join(c['uncovered'])}")
            for item in c["failures"][:30]:
                click.echo(f"    FAIL {item['kind']}: ostlab {' '.join(item['argv'])}: {item['failure']}")
            if len(c["failures"]) > 30:
                click.echo(f"    ... and {len(c['failures']) - 30} more")
    if failed:
        sys.exit(1)


COMMANDS: list = []  # the command joins the ``campaign`` group of commands/faults.py
