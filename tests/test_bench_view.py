"""``ostlab bench view``: the commands of this ostlab and of another checkout timed side by side (no timing
is asserted: the figures are the benchmark's, SPEC.md R2213's options and errors)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from ostlab.bench.view import get_package_farm
from ostlab.cli import cli
from ostlab.spec.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


def test_R2213_bench_view_times_this_checkout_beside_another(capsys):
    """The other side is imported from its own folders (a farm of links), and the table has both sides'
    figures and their ratio; this checkout stands in for the other one here."""
    from ostlab.bench.view import main

    main(["--against", str(ROOT), "--repeat", "1", "--only", "gantt", "-n", "2", "-m", "3"])
    out = capsys.readouterr().out
    assert "other_cpu_best" in out and "ratio_cpu_best" in out and f"other = {ROOT}" in out
    row = next(line for line in out.splitlines() if line.strip().startswith("gantt"))
    assert len(row.split()) == 13


def test_R2213_bench_view_refuses_what_is_not_a_checkout(tmp_path):
    with pytest.raises(InputError, match="not an ostlab checkout"):
        get_package_farm(str(tmp_path), str(tmp_path / "farm"))
    farm = get_package_farm(str(ROOT), str(tmp_path / "farm"))
    assert (Path(farm) / "ostlab" / "traces" / "viewer.html").resolve() == ROOT / "traces" / "viewer.html"
    r = CliRunner().invoke(cli, ["bench", "view", "--only", "view,nope"])
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
