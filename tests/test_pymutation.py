"""The Python mutation campaign's machinery (SPEC.md R2601-R2608), on a tiny package of its own.

The campaign on ostlab itself is never run here (`ostlab bench mutation --python`); these tests
are its negative control: a killable mutant is killed, an argued-equivalent one is reported as
such, a weakly tested one survives, a function only a child process runs is covered, an endless
loop times out, and a kill that only the order of the tests gave is reported unsure.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from ostlab import pymutation as pm
from ostlab.spec.errors import InputError

TINY = {
    "tinypkg/__init__.py": "",
    "tinypkg/calc.py": '''
        """A tiny module for the campaign's negative control."""

        STATE = []


        def add(a, b):
            """Well tested."""
            return a + b


        def clamp_low(x):
            """Never below zero: ``x <= 0`` is equivalent (both give 0 at x == 0)."""
            if x < 0:
                return 0
            return x


        def weak(x):
            """Tested only at 0, where x * 2 == x / 2."""
            return x * 2


        def shout(s):
            """Only a child process runs this."""
            return s.upper()


        def countdown(n):
            """The mutant n += 1 never ends."""
            while n > 0:
                n -= 1
            return n


        def unused():
            """No test runs this."""
            return 1


        def remember(x):
            """Only test_b runs this, and test_b passes only after test_a."""
            return x
        ''',
    "tests/test_calc.py": '''
        import subprocess
        import sys

        from tinypkg import calc


        def test_add():
            assert calc.add(2, 3) == 5


        def test_clamp():
            assert calc.clamp_low(-4) == 0 and calc.clamp_low(3) == 3


        def test_weak():
            assert calc.weak(0) == 0


        def test_child():
            code = "from tinypkg.calc import shout; print(shout('a'))"
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            assert out.stdout.strip() == "A"


        def test_countdown():
            assert calc.countdown(3) == 0


        def test_a():
            calc.STATE.append(1)


        def test_b():
            assert calc.remember(1) == 1 and calc.STATE == [1]
        ''',
}
FILES = {"tiny": ("tinypkg/*.py",)}
M = "tinypkg/calc.py"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    for rel, text in TINY.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def campaign(tiny, tmp_path_factory):
    os.environ.setdefault("OSTLAB_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    before = {p: p.read_bytes() for p in tiny.rglob("*.py")}
    ids = [f"{M}:add:arith#0", f"{M}:clamp_low:cmp#0", f"{M}:weak:arith#0", f"{M}:shout:return#0",
           f"{M}:countdown:arith#0", f"{M}:unused:return#0", f"{M}:remember:return#0"]
    equivalents = {f"{M}:clamp_low:cmp#0": {"id": f"{M}:clamp_low:cmp#0", "change": "x < 0 -> x <= 0",
                                            "argument": "at x == 0 both branches give 0"},
                   "tinypkg/gone.py:f:cmp#0": {"id": "tinypkg/gone.py:f:cmp#0", "change": "a -> b", "argument": "gone"}}
    c = pm.run_campaign(root=tiny, package_files=FILES, test_args=["tests"], prefixes=("tinypkg",),
                        pythonpath=[str(tiny)], equivalents=equivalents, mutant_ids=ids, reuse_probe=False,
                        timeout_factor=2.0, timeout_floor=4.0)
    assert {p: p.read_bytes() for p in tiny.rglob("*.py")} == before, "R2603: no source file is edited"
    return c


def _outcomes(c):
    return {r.id.split(":", 1)[1]: r.outcome for r in c.results}


def test_campaign_kills_a_killable_mutant_and_reports_outcomes_R2604(campaign):
    out = _outcomes(campaign)
    assert out["add:arith#0"] == "killed"
    assert out["weak:arith#0"] == "survived"  # the negative control: a weak test lets it live
    assert out["unused:return#0"] == "uncovered"
    assert out["countdown:arith#0"] == "timeout"
    r = {r.id: r for r in campaign.results}[f"{M}:add:arith#0"]
    assert r.killer == "tests/test_calc.py::test_add" and r.tests == 1


def test_child_process_code_is_covered_and_mutated_R2603(campaign):
    assert _outcomes(campaign)["shout:return#0"] == "killed"
    assert {r.id: r for r in campaign.results}[f"{M}:shout:return#0"].killer == "tests/test_calc.py::test_child"


def test_equivalent_mutant_is_reported_apart_and_stale_entries_listed_R2606(campaign):
    assert _outcomes(campaign)["clamp_low:cmp#0"] == "equivalent"
    assert campaign.stale_equivalents == ["tinypkg/gone.py:f:cmp#0"]
    rows = {s["package"]: s for s in pm.compute_package_scores(campaign)}
    assert rows["tiny"]["equivalent"] == 1 and rows["tiny"]["wrongly_equivalent"] == []


def test_kill_that_needs_other_tests_is_unsure_R2608(campaign):
    assert _outcomes(campaign)["remember:return#0"] == "killed"  # test_b alone fails: not the mutant's doing
    assert campaign.unsure_killers == ["tests/test_calc.py::test_b"]
    rows = {s["package"]: s for s in pm.compute_package_scores(campaign)}
    assert rows["tiny"]["unsure_kills"] == [f"{M}:remember:return#0"]


def test_scores_count_timeouts_as_killed_and_leave_out_equivalents_R2607(campaign):
    tiny = {s["package"]: s for s in pm.compute_package_scores(campaign)}["tiny"]
    # 7 run: 1 equivalent; killed add, shout, remember + timeout countdown = 4 of 6
    assert (tiny["sampled"], tiny["killed"], tiny["timeout"], tiny["survived"], tiny["uncovered"]) == (7, 3, 1, 1, 1)
    assert tiny["score"] == pytest.approx(4 / 6)
    assert tiny["ci95"] == pytest.approx(pm.compute_wilson_interval(4, 6))


def test_killed_equivalent_is_an_error_of_its_argument_R2606(tiny):
    wrong = {f"{M}:add:arith#0": {"id": f"{M}:add:arith#0", "change": "a + b -> a - b", "argument": "wrong"}}
    c = pm.run_campaign(root=tiny, package_files=FILES, test_args=["tests"], prefixes=("tinypkg",),
                        pythonpath=[str(tiny)], equivalents=wrong, mutant_ids=[f"{M}:add:arith#0"], control=False)
    row = pm.compute_package_scores(c)[0]
    assert row["wrongly_equivalent"] == [f"{M}:add:arith#0"] and row["killed"] == 1 and row["equivalent"] == 0


def test_in_process_mutant_of_ostlab_is_planted_despite_pytest_rewriting_R2603(tmp_path):
    """ostlab is a pytest plugin's package, so pytest's assertion rewriter would import its modules
    itself; the hook stays first.  This mutant is killed by an in-process test only."""
    mid = "spec/hcp.py:compute_deadlock_cycle:delete#0"
    test = "tests/test_hcp.py::test_wait_for_graph_and_cycle"
    (m,) = [m for m in pm.compute_mutants(pm.ROOT, {"spec": ("spec/hcp.py",)})["spec"] if m.id == mid]
    probe = {test: {"keys": [f"{m.file}:{m.scope}"], "duration": 1.0, "passed": True}}
    hook_dir = pm._hook_dir()
    try:
        r = pm.run_mutant(pm.ROOT, m, probe, prefixes=("ostlab",), hook_dir=hook_dir)
    finally:
        shutil.rmtree(hook_dir)
    assert (r.outcome, r.killer) == ("killed", test)


def test_operators_ids_and_what_is_never_mutated_R2602(tmp_path):
    src = '''
        """Doc 1."""
        from typing import TYPE_CHECKING
        __all__ = ["f"]
        if TYPE_CHECKING:
            X = 1 + 2


        def f(a: int = 3) -> int:
            """Doc 2."""
            x: int = 4
            s = f"{a + 1}"
            if not (a < 2 and a in (1, 2)):
                a -= 1
                raise ValueError
            return min(a, True)
        '''
    (tmp_path / "m.py").write_text(textwrap.dedent(src).lstrip(), encoding="utf-8")
    ms = pm.compute_mutants(tmp_path, {"p": ("m.py",)})["p"]
    got = {m.id.split(":", 1)[1]: m.change for m in ms}
    assert got == {
        "<module>:const#0": "3 -> 4", "<module>:const#1": "3 -> 2",
        "f:const#0": "4 -> 5", "f:const#1": "4 -> 3",
        "f:negate#0": "not (a < 2 and a in (1, 2)) -> not not (a < 2 and a in (1, 2))",
        "f:bool#0": "not (a < 2 and a in (1, 2)) -> a < 2 and a in (1, 2)",
        "f:bool#1": "a < 2 and a in (1, 2) -> a < 2 or a in (1, 2)",
        "f:cmp#0": "a < 2 -> a <= 2", "f:const#2": "2 -> 3", "f:const#3": "2 -> 1",
        "f:cmp#1": "a in (1, 2) -> a not in (1, 2)",
        "f:const#4": "1 -> 2", "f:const#5": "1 -> 0", "f:const#6": "2 -> 3", "f:const#7": "2 -> 1",
        "f:arith#0": "a -= 1 -> a += 1", "f:delete#0": "a -= 1 -> pass",
        "f:const#8": "1 -> 2", "f:const#9": "1 -> 0",
        "f:delete#1": "raise ValueError -> pass",
        "f:return#0": "return min(a, True) -> return None",
        "f:call#0": "min(a, True) -> max(a, True)", "f:bool#2": "True -> False",
    }
    assert {m.operator for m in ms} <= set(pm.OPERATORS)
    # the default 3 is evaluated at definition (module scope); docstrings, annotations, __all__,
    # TYPE_CHECKING and f-strings give none.  An edit elsewhere keeps the ids:
    (tmp_path / "m.py").write_text("def g():\n    return 1 < 2\n\n\n" + textwrap.dedent(src).lstrip(), encoding="utf-8")
    again = {m.id.split(":", 1)[1]: m.change for m in pm.compute_mutants(tmp_path, {"p": ("m.py",)})["p"]
             if m.scope == "f"}
    assert again == {k: v for k, v in got.items() if k.startswith("f:")}


def test_packages_and_their_files_R2601(tmp_path):
    files = pm.get_package_files()
    assert set(files) == set(pm.PACKAGES) and all(files.values())
    assert "spec/jsontext.py" not in files["spec"] and files["jsontext"] == ["spec/jsontext.py"]
    assert "refimpl/fast/engine.py" in files["fast"] and "ostlab/outputs.py" in files["outputs"]
    assert pm.get_package_files(tmp_path, {"moved": ("nowhere/*.py",)}) == {"moved": []}


def test_sample_is_seeded_stratified_and_reproducible_R2605():
    allm = pm.compute_mutants()
    a = pm.select_mutants(allm, seed=3, per_package=16, packages=["spec", "outputs"])
    assert a == pm.select_mutants(allm, seed=3, per_package=16, packages=["spec", "outputs"])
    assert a != pm.select_mutants(allm, seed=4, per_package=16, packages=["spec", "outputs"])
    spec = [m for m in a if m.package == "spec"]
    assert len(spec) == 16 and {m.operator for m in spec} == set(pm.OPERATORS)  # 8 operators, 2 turns each
    assert all(sum(m.operator == op for m in spec) == 2 for op in pm.OPERATORS)
    with pytest.raises(InputError, match="unknown package"):
        pm.select_mutants(allm, seed=0, per_package=1, packages=["nope"])


def test_sample_is_the_same_under_any_hash_seed_R2605():
    outs = []
    for h in ("0", "123"):
        env = {**os.environ, "PYTHONHASHSEED": h}
        p = subprocess.run([sys.executable, "-m", "ostlab", "bench", "mutation", "--python", "--list", "--seed", "7",
                            "--per-package", "3", "--package", "traces", "--package", "jsontext"],
                           capture_output=True, text=True, env=env, timeout=300)
        assert p.returncode == 0, p.stderr
        outs.append(p.stdout)
    assert outs[0] == outs[1] and outs[0].count("traces/") == 3 and outs[0].count("spec/jsontext.py") == 3


def test_wilson_interval_R2607():
    lo, hi = pm.compute_wilson_interval(13, 22)
    assert (round(lo, 3), round(hi, 3)) == (0.387, 0.767)  # issue 23's 13 of 22
    assert pm.compute_wilson_interval(0, 5)[0] == 0.0 and pm.compute_wilson_interval(5, 5)[1] == 1.0
    assert pm.compute_wilson_interval(0, 0) is None
    with pytest.raises(ValueError):
        pm.compute_wilson_interval(3, 2)


def test_equivalents_file_is_well_formed_and_matches_the_code_R2606(tmp_path):
    eq = pm.load_equivalents()
    known = {m.id: m for ms in pm.compute_mutants().values() for m in ms}
    stale = [i for i, e in eq.items() if i not in known or known[i].change != e["change"]]
    assert not stale, f"equivalence entries that no longer match the code: {stale}"
    bad = tmp_path / "eq.json"
    bad.write_text(json.dumps({"format": pm.EQUIVALENTS_FORMAT, "mutants": [{"id": "x", "change": "a -> b"}]}))
    with pytest.raises(InputError, match=r"mutants\[0\]"):
        pm.load_equivalents(bad)
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="format"):
        pm.load_equivalents(bad)


def test_cli_refuses_a_malformed_equivalents_file_in_one_line_R2606(tmp_path, cli):
    bad = tmp_path / "eq.json"
    bad.write_text("{")
    p = cli("bench", "mutation", "--python", "--equivalents", str(bad), "--list")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "eq.json" in p.stderr
    p = cli("bench", "mutation", "--python", "--mutant", "no/such.py:f:cmp#0", "--no-control")
    assert p.returncode == 2 and "no such mutant" in p.stderr


def test_R2604_the_killer_is_the_whole_node_id_spaces_in_its_parameters_included():
    """R2604, R2608: the control run re-runs the killer by its node id, so a parameter id with spaces
    (``[2-2 closed message(s)]``) must be kept whole (it was cut at the first space: an unsure kill)."""
    out = ("....F\n= short test summary info =\n"
           "FAILED tests/t.py::test_x[2-2 closed message(s)] - AssertionError: a - b\n"
           "FAILED tests/t.py::test_y - ValueError\n")
    assert pm.get_killer(out) == "tests/t.py::test_x[2-2 closed message(s)]"
    assert pm.get_killer("FAILED tests/t.py::test_y\n") == "tests/t.py::test_y"
    assert pm.get_killer("3 passed\n") is None


def test_R2604_a_mutant_that_eats_memory_is_stopped_before_the_machine_is(tmp_path):
    """A mutant whose test allocates without end is stopped once the test process passes the memory cap:
    outcome ``error`` (no test failed, R2604) with the cap in its note, long before its time limit; under
    no cap it would hold 2 GiB before its own bound stopped it.  Negative control: the tests of the unmutated
    function pass well under the cap."""
    (tmp_path / "hoardpkg").mkdir()
    (tmp_path / "hoardpkg" / "__init__.py").write_text("")
    (tmp_path / "hoardpkg" / "hoard.py").write_text(textwrap.dedent('''
        import time


        def hoard(n):
            """The mutant n += 1 keeps a MiB more every 5 ms (up to 2 GiB, so a broken cap cannot sink CI)."""
            kept = []
            while n > 0 and len(kept) < 2048:
                kept.append(bytearray(1 << 20))
                time.sleep(0.005)
                n -= 1
            return len(kept)
        ''').lstrip())
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_hoard.py").write_text(
        "from hoardpkg.hoard import hoard\n\n\ndef test_hoard():\n    assert hoard(3) == 3\n")
    files = {"hoard": ("hoardpkg/*.py",)}
    (m,) = [m for m in pm.compute_mutants(tmp_path, files)["hoard"] if m.id == "hoardpkg/hoard.py:hoard:arith#1"]
    assert m.change == "n -= 1 -> n += 1"
    test = "tests/test_hoard.py::test_hoard"
    probe = {test: {"keys": [f"{m.file}:{m.scope}"], "duration": 30.0, "passed": True}}
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    assert subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test], cwd=tmp_path,
                          env=env, capture_output=True).returncode == 0  # unmutated: passes
    hook_dir = pm._hook_dir()
    try:
        r = pm.run_mutant(tmp_path, m, probe, prefixes=("hoardpkg",), hook_dir=hook_dir, pythonpath=[str(tmp_path)],
                          max_memory=300 * 2**20)
    finally:
        shutil.rmtree(hook_dir)
    assert r.outcome == "error" and "over the cap of 300 MiB" in r.note, r  # (with no cap: killed at 2 GiB)
    assert r.seconds < 60  # (its time limit is 60 s + 10 x 30 s)
