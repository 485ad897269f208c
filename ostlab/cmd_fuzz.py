"""``ostlab campaign fuzz``: a long seeded fuzz campaign over every input boundary (not run in CI)."""

from __future__ import annotations

import sys

import click

from .cli import dump_json
from .cmd_faults import campaign_group

__all__ = ["COMMANDS", "campaign_fuzz"]


@campaign_group.command("fuzz")
@click.option("--inputs", default=10_000, show_default=True, type=click.IntRange(1, 10_000_000),
              help="How many mutated inputs to try.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def campaign_fuzz(inputs, seed, as_json):
    """Mutate valid scenarios, problems, fault schedules, replies and traces; count what happens.

    Exit 0 when no input was lost (every one accepted or rejected with a one-line error), else 1.
    """
    from tqdm import tqdm

    from .fuzzing import run_fuzz_campaign

    with tqdm(total=inputs, disable=as_json or not sys.stderr.isatty(), file=sys.stderr, unit="input") as bar:
        report = run_fuzz_campaign(inputs, seed, progress=bar.update)
    if as_json:
        click.echo(dump_json(report))
    else:
        click.echo(f"ostlab campaign fuzz: {inputs} inputs, seed {seed}")
        for kind, counts in report["by_kind"].items():
            click.echo(f"  {kind:<9} accepted {counts['accepted']:>7}  rejected {counts['rejected']:>7}  "
                       f"lost {counts['lost']:>5}")
        click.echo(f"  runs of accepted scenarios: {report['runs']}  verdicts: {dump_json(report['verdicts'])}")
        click.echo(f"  lost: {len(report['lost'])}")
        for item in report["lost"][:10]:
            click.echo(f"    input {item['input']} ({item['kind']}): {item['error']}")
    if report["lost"]:
        sys.exit(1)


COMMANDS: list = []  # the command joins the ``campaign`` group of cmd_faults
