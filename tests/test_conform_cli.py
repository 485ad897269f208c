"""``ostlab conform``, ``ostlab serve``, ``ostlab vectors build`` and the pytest plugin
(CONFORMANCE.md R1802, R1821, R1832, R1851)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ostlab.harness import build_corpus, write_corpus
from ostlab.harness.serve import Server
from ostlab.harness.wire import LEVELS, check_reply, get_schema

HERE = Path(__file__).resolve().parent
SERVE = [sys.executable, "-m", "ostlab", "serve"]
WRONG = [sys.executable, str(HERE / "impls" / "wrong.py")]
SMALL = ["schedule/001-single-object", "schedule/004-assigned-tie-lowest-agent-ids",
         "negative/schedule-001-needs-more-agents-than-exist", "agent/001-two-agents-play-0"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("small")
    write_corpus(root, build_corpus(ids=SMALL))
    return root


def test_conform_exit_0_table_and_reports_R1832(cli, small, tmp_path):
    junit, report = tmp_path / "j.xml", tmp_path / "r.json"
    r = cli("conform", "--vectors", str(small), "--junit", str(junit), "--json", str(report), "--", *SERVE)
    assert r.returncode == 0, r.stderr
    assert "passed 4, failed 0, skipped 0, not consumed 0 (4 vectors)" in r.stdout
    assert "schedule/001-single-object" in r.stdout and "PASS" in r.stdout
    data = json.loads(report.read_text())
    assert data["ok"] is True and data["counts"]["pass"] == 4
    assert [x["level"] for x in data["results"]] == ["schedule"] * 3 + ["agent"]  # R1802: level order
    suites = ET.parse(junit).getroot().findall("testsuite")
    assert sorted(s.get("name") for s in suites) == ["agent", "schedule"]


def test_conform_exit_1_on_failure_with_reason_R1832(cli, small, tmp_path):
    report = tmp_path / "r.json"
    junit = tmp_path / "j.xml"
    r = cli("conform", "--vectors", str(small), "--level", "schedule", "--failures-only", "--json", str(report),
            "--junit", str(junit), "--", *WRONG, "tie_reversed")
    assert r.returncode == 1
    assert "schedule/004-assigned-tie-lowest-agent-ids" in r.stdout and "schedule/001" not in r.stdout
    assert "passed 2, failed 1, skipped 0, not consumed 0 (3 vectors); 1 of other levels not selected" in r.stdout
    failures = ET.parse(junit).getroot().findall(".//failure")
    assert len(failures) == 1 and "schedule[0].agents" in failures[0].get("message")
    assert json.loads(report.read_text())["ok"] is False


def test_conform_json_to_stdout(cli, small):
    r = cli("conform", "--vectors", str(small), "--level", "schedule", "--json", "-", "--", *SERVE)
    assert r.returncode == 0
    assert json.loads(r.stdout)["counts"] == {"pass": 3, "fail": 0, "skip": 0, "not_consumed": 0}


def test_conform_usage_and_corpus_errors_exit_2_R1832(cli, small, tmp_path):
    r = cli("conform", "--vectors", str(small))
    assert r.returncode == 2 and "Missing argument" in r.stderr
    r = cli("conform", "--vectors", str(tmp_path / "none"), "--", *SERVE)
    assert r.returncode == 2 and r.stderr.startswith("ostlab: error: ") and "MANIFEST.json" in r.stderr
    assert "Traceback" not in r.stderr
    r = cli("conform", "--timeout", "0", "--", *SERVE)
    assert r.returncode == 2


def test_vectors_build_writes_the_corpus(cli, tmp_path):
    r = cli("vectors", "build", "--out", str(tmp_path / "v"))
    assert r.returncode == 0 and "MANIFEST.json" in r.stdout
    built = build_corpus()
    assert (tmp_path / "v" / "MANIFEST.json").read_bytes() == built["MANIFEST.json"]


def test_serve_answers_over_stdio_R1805_R1806(cli):
    lines = [{"id": 0, "type": "init", "protocol": "ostlab-conform/2", "levels": list(LEVELS)},
             {"id": 1, "type": "frobnicate"},
             {"id": 2, "type": "schedule", "problem": {"objects": [], "agents": []}},
             {"id": 3, "type": "shutdown"}]
    r = cli("serve", input="".join(json.dumps(x) + "\n" for x in lines) + "not read\n")
    assert r.returncode == 0
    replies = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["in_reply_to"] for x in replies] == [0, 1, 2, 3]
    assert replies[1]["code"] == "unsupported" and replies[2]["code"] == "bad_input"
    for req, rep in zip(lines, replies):
        check_reply(rep, req["id"], {"init": "init_ok", "shutdown": "shutdown_ok"}.get(req["type"], "schedule_ok")
                    if rep["type"] != "error" else "error")


def test_agent_start_gives_only_a_priori_knowledge_R1821():
    """The world record has no objects (R1834 adds the world options); an agent beyond N is refused."""
    props = get_schema("request", "world").schema["$defs"]["world"]["properties"]
    assert "objects" not in props and sorted(props) == ["agents", "area", "base", "latency", "moves", "partition",
                                                          "sensor_range", "start", "sweep"]
    world = {"area": {"width": 8, "height": 4}, "agents": 2, "base": [0, 0], "sensor_range": 1, "latency": 1,
             "partition": {"cols": 2, "rows": 1}}
    s = Server()
    ok = s.handle({"id": 1, "type": "agent_start", "session": 0, "agent": 1, "protocol": "ccp", "world": world})
    assert ok["type"] == "agent_start_ok"
    bad = s.handle({"id": 2, "type": "agent_start", "session": 0, "agent": 2, "protocol": "ccp", "world": world})
    assert bad["type"] == "error" and bad["code"] == "bad_input"


def _pytest(args, cwd):
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_pytest_plugin_makes_each_vector_an_item_R1851(small, tmp_path):
    cmd = " ".join([sys.executable, str(HERE / "impls" / "wrong.py"), "carry_off_by_one"])
    r = _pytest(["--ostlab-impl", cmd, "--ostlab-vectors", str(small), "-rA"], tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert re.search(r"FAILED \S*ostlab-conform::schedule/001-single-object", r.stdout)
    assert re.search(r"PASSED \S*ostlab-conform::negative/schedule-001-needs-more-agents-than-exist", r.stdout)
    assert "schedule[0].finish: expected 8, got 9" in r.stdout
    assert "3 failed, 1 passed" in r.stdout


def test_pytest_plugin_is_inert_without_the_option_R1851(tmp_path):
    (tmp_path / "test_x.py").write_text("def test_one():\n    assert 1 + 1 == 2\n")
    r = _pytest([], tmp_path)
    assert r.returncode == 0 and "1 passed" in r.stdout and "ostlab-conform" not in r.stdout
    assert "--ostlab-impl" in _pytest(["--help"], tmp_path).stdout
