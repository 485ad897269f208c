"""Output that explains itself (SPEC.md R2281-R2283): the diff's columns, a stopped run's verdict line,
one output style for ``schedule`` and ``solve``."""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner

from ostlab.cli import cli
from ostlab.commands.core import format_summary, get_verdict_line

R1333 = {"format": "ostlab-scenario/1", "agents": 2, "area": {"width": 20, "height": 10},
         "objects": [{"location": [7, 5], "destination": [2, 8], "agents_needed": 2},
                     {"location": [12, 2], "destination": [18, 8], "agents_needed": 2}]}
PROBLEM = {"objects": [{"id": 0, "location": [1, 1], "destination": [5, 5], "agents_needed": 2},
                       {"id": 1, "location": [3, 0], "destination": [0, 4], "agents_needed": 1}],
           "agents": [{"id": 0, "location": [0, 0], "cost": 0}, {"id": 1, "location": [3, 3], "cost": 7}]}


def invoke(*args, ok=(0,)):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exit_code in ok, r.output
    return r


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """A small run and the same run with agent 1 crashing at step 12 (a deadlock: the summaries' steps differ)."""
    d = tmp_path_factory.mktemp("explained")
    scen = d / "s.json"
    invoke("scenario", "generate", "-n", 4, "-m", 6, "-s", 1, "--width", 40, "--height", 20, "--out", scen)
    a, b = d / "a.mcap", d / "b.mcap"
    invoke("run", scen, "--trace", a)
    invoke("run", scen, "--crash", "1@12", "--trace", b, ok=(0, 1))
    return {"a": a, "b": b, "dir": d, "scen": scen}


# ---- R2281: the diff's columns ------------------------------------------------------------------

def _table(text: str) -> dict[str, dict[str, int]]:
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:1] == ["channel"])
    assert re.split(r"\s{2,}", lines[head].strip()) == ["channel", "events A", "events B", "same", "changed",
                                                         "only A", "only B"]
    out = {}
    for line in lines[head + 1:]:
        parts = line.split()
        if len(parts) != 7 or not parts[1].isdigit():
            break
        out[parts[0]] = dict(zip(("a", "b", "same", "changed", "a_only", "b_only"), map(int, parts[1:])))
    return out


def test_R2281_diff_columns_add_up_and_match_the_json(traces):
    """R2281: events A = same + changed + only A (B alike); the JSON's differ = changed + only A + only B;
    a summary at different steps is only A 1 and only B 1, not a puzzling "differ 2"."""
    r = invoke("diff", traces["a"], traces["b"], ok=(1,))
    table = _table(r.output)
    report = json.loads(invoke("diff", traces["a"], traces["b"], "--json", ok=(1,)).output)
    assert set(table) == set(report["channels"])
    for ch, c in table.items():
        j = report["channels"][ch]
        assert (c["a"], c["b"]) == (j["a"], j["b"])
        assert c["a"] == c["same"] + c["changed"] + c["a_only"] and c["b"] == c["same"] + c["changed"] + c["b_only"]
        assert j["differ"] == c["changed"] + c["a_only"] + c["b_only"]
        assert set(j) == {"a", "b", "differ"}  # the ostlab-diff/1 report keeps its shape
    assert table["summary"] == {"a": 1, "b": 1, "same": 0, "changed": 0, "a_only": 1, "b_only": 1}
    assert "paired with the k-th in B" in r.output and "only A / only B" in r.output  # the legend
    same = _table(invoke("diff", traces["a"], traces["a"]).output)
    assert all(c["a"] == c["same"] and c["changed"] == c["a_only"] == c["b_only"] == 0 for c in same.values())
    # negative control: the old header, one "differ" column, is not what is printed
    assert "differ" not in r.output.splitlines()[[i for i, x in enumerate(r.output.splitlines())
                                                   if x.strip().startswith("channel")][0]]


# ---- R2282: a stopped run's verdict line --------------------------------------------------------

def _summary_lines(text: str) -> dict[str, str]:
    return {line.split()[0]: line for line in text.splitlines() if line.startswith("  ") and line.split()}


def test_R2282_a_deadlocked_run_says_when_and_why_on_one_line(tmp_path):
    """R2282: the default run with agent 3 crashing: one verdict line with the step and a short reason, no
    400-character detail line; the whole detail stays in --json."""
    r = invoke("run", "--crash", "3@2000", "--no-trace", ok=(1,))
    summary = json.loads(invoke("run", "--crash", "3@2000", "--no-trace", "--json", ok=(1,)).output)
    lines = _summary_lines(r.output)
    verdict = lines["verdict"]
    assert verdict.split(None, 1)[1].startswith(f"deadlock after {summary['steps']} steps: ")
    assert "waiting: agents 0, 1, 2, 4, 5 (+4 more)" in verdict and verdict.endswith("crashed: 3")
    assert len(verdict) < 200 and "{" not in r.output and "detail" not in lines
    assert lines["makespan"].strip() == "makespan      - (the run did not finish)"
    assert lines["faults"].strip() == "faults        injected crash 1; crashed agents 3"
    assert summary["detail"]["waiting"] and summary["detail"]["crashed"] == [3]


def test_R2282_hcp_deadlock_names_its_cycle_and_other_verdicts_their_cause(tmp_path):
    """R2282: HCP's wait-for cycle; a stranded run its undelivered objects; a run out of budget its budget."""
    p = tmp_path / "r1333.json"
    p.write_text(json.dumps(R1333))
    r = invoke("run", p, "--protocol", "hcp", "--deadlock", "none", "--no-trace", ok=(1,))
    verdict = _summary_lines(r.output)["verdict"]
    assert re.search(r"deadlock after \d+ steps: no message in flight and no agent can act; waiting: agents 0, 1; "
                     r"wait-for cycle 0 -> 1 -> 0$", verdict), verdict
    r = invoke("run", "--protocol", "hcp", "--budget", "300", "--no-trace", ok=(1,))
    assert _summary_lines(r.output)["verdict"].split(None, 1)[1] == (
        "did_not_terminate after 301 steps: the step budget 300 ran out; unfinished: agents 0, 1, 2, 3, 4 (+5 more)")
    stranded = {"verdict": "stranded", "steps": 90, "detail": {"undelivered": [4, 9], "missed": [9]}}
    assert get_verdict_line(stranded) == ("stranded after 90 steps: every agent is done but 2 object(s) were "
                                          "never delivered: 4, 9; missed objects: 9")
    assert get_verdict_line({"verdict": "finished", "steps": 5}) == "finished"
    # negative control: the line is built from the detail, so a different detail gives a different line
    assert get_verdict_line(dict(stranded, detail={"undelivered": [1]})) != get_verdict_line(stranded)
    text = format_summary({"verdict": "finished", "makespan": 7, "delivered": 1, "objects": 1,
                           "messages": {"sent": 0, "delivered": 0}, "agents": []}, "t")
    assert "  makespan      7 steps" in text.splitlines()


# ---- R2283: schedule and solve share one output style --------------------------------------------

def test_R2283_schedule_and_solve_print_the_same_table_and_json_on_demand(tmp_path):
    """R2283: a table by default (the same rows for schedule and solve --method ccp), one JSON object with
    --json (schedule: R712's)."""
    p = tmp_path / "p.json"
    p.write_text(json.dumps(PROBLEM))
    table = invoke("schedule", p).output.splitlines()
    data = json.loads(invoke("schedule", p, "--json").output)
    assert set(data) == {"schedule", "makespan"}
    assert table[0] == f"makespan  {data['makespan']}"
    assert table[1].split() == ["object", "start", "finish", "agents"]
    assert [row.split() for row in table[2:]] == [
        [str(t["object"]), str(t["start"]), str(t["finish"]), *map(str, t["agents"])] for t in data["schedule"]]
    solved = invoke("solve", p, "--method", "ccp").output.splitlines()
    assert solved[0] == "method    ccp" and solved[1:] == table  # the same style, line for line
    solved_json = json.loads(invoke("solve", p, "--method", "ccp", "--json").output)
    assert solved_json["schedule"] == data["schedule"] and solved_json["makespan"] == data["makespan"]
    optimal = invoke("solve", p, "--method", "optimal").output.splitlines()
    assert optimal[:2] == ["method    optimal", "proven    yes"] and optimal[3].split() == table[1].split()
    bound = invoke("solve", p, "--method", "lower-bound").output.splitlines()
    assert bound[0] == "method    lower-bound" and bound[1].startswith("parts     ") and bound[2].startswith("makespan")
    # negative control: the table is not JSON (a program must ask for --json)
    with pytest.raises(json.JSONDecodeError):
        json.loads(invoke("schedule", p).output)
