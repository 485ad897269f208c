"""A hostile implementation must not break the harness (CONFORMANCE.md R1803-R1810, R1833).

Each misbehaving program in tests/impls/hostile.py fails exactly the vector it misbehaves on, with
a reason naming what went wrong, while the harness carries on with a fresh process.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from ostlab.harness import build_corpus, load_corpus, run_suite, write_corpus
from ostlab.harness.process import MAX_REPLY_BYTES, ImplProcess, get_group_members
from ostlab.harness.runner import CannotStart
from ostlab.harness.wire import WireError, check_reply

HERE = Path(__file__).resolve().parent
HOSTILE = [sys.executable, str(HERE / "impls" / "hostile.py")]
THREE = ["schedule/001-single-object", "schedule/002-selection-tie-lowest-id", "schedule/003-opt-tie-lowest-id"]


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """A corpus of three schedule vectors."""
    root = tmp_path_factory.mktemp("corpus3")
    write_corpus(root, build_corpus(levels=("schedule",), ids=THREE))
    return load_corpus(root)


def _suite(corpus, mode, timeout=5.0, env=None):
    old = dict(os.environ)
    os.environ.update(env or {})
    try:
        return run_suite(HOSTILE + [mode], corpus, timeout=timeout)
    finally:
        os.environ.clear()
        os.environ.update(old)


def _statuses(report):
    return [r.status for r in report.results]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_hang_times_out_and_kills_the_process_group_R1809_R1810(three, tmp_path):
    pidfile = tmp_path / "pids"
    report = _suite(three, "hang", timeout=1.0, env={"HOSTILE_PIDFILE": str(pidfile)})
    assert _statuses(report) == ["pass", "fail", "pass"]
    assert "no reply within 1 s; process group killed" in report.results[1].reason
    assert "sent schedule request 2: {" in report.results[1].reason  # what was sent
    main_pid, child_pid = map(int, pidfile.read_text().split())
    deadline = time.monotonic() + 5
    while (_alive(main_pid) or _alive(child_pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(main_pid) and not _alive(child_pid), "the hung process or its child survived"


def test_crash_reports_exit_status_and_stderr_R1809(three):
    report = _suite(three, "crash")
    assert _statuses(report) == ["pass", "fail", "pass"]
    reason = report.results[1].reason
    assert "exited with status 139" in reason and "segmentation fault (simulated)" in reason


def test_non_json_line_is_quoted_R1805_R1807(three):
    report = _suite(three, "garbage")
    assert _statuses(report) == ["pass", "fail", "pass"]
    assert "not strict JSON" in report.results[1].reason and "'Computing schedule... done!'" in report.results[1].reason


def test_reply_for_the_wrong_request_R1805(three):
    report = _suite(three, "wrong_id")
    assert _statuses(report) == ["pass", "fail", "pass"]
    assert "reply is for request 7, not for request 2" in report.results[1].reason


def test_reply_of_the_wrong_type_R1805(three):
    report = _suite(three, "wrong_type")
    assert _statuses(report) == ["pass", "fail", "pass"]
    assert "reply type 'agent_end_ok' does not answer this request" in report.results[1].reason


def test_schema_violation_is_explained_R1803_R1807(three):
    report = _suite(three, "schema")
    assert _statuses(report) == ["pass", "fail", "pass"]
    reason = report.results[1].reason
    assert 'violates replies.json: makespan: "forty-two" is not of type "integer"' in reason  # R025: JSON text
    assert "expected a schedule_ok or error reply to request 2" in reason and "got {" in reason


def test_enormous_output_is_bounded_R1809(three):
    report = _suite(three, "huge")
    assert _statuses(report) == ["pass", "fail", "pass"]
    assert f"reply line longer than {MAX_REPLY_BYTES} bytes" in report.results[1].reason


def test_leftover_child_is_reported_and_killed_R1810(three):
    report = _suite(three, "leftover")
    assert _statuses(report) == ["pass", "pass", "pass"]
    assert len(report.problems) == 1 and "left 1 process(es) of its group running after exit" in report.problems[0]
    assert not report.ok


def test_shutdown_waits_for_the_exit_at_most_the_timeout_when_shorter_than_5_s_R1810():
    """R1810: after `shutdown` the harness closes standard input and waits up to 5 s, or --timeout if
    shorter, for the exit; an implementation still running then is a problem and its group is killed.
    The implementation here answers `shutdown` and then never exits."""
    code = ("import sys, time\n"
            "line = sys.stdin.readline()\n"
            "rid = int(line.split('\"id\":', 1)[1].split(',', 1)[0].split('}', 1)[0])\n"
            "sys.stdout.write('{\"in_reply_to\": %d, \"type\": \"shutdown_ok\"}\\n' % rid)\n"
            "sys.stdout.flush()\n"
            "sys.stdin.read()\n"
            "time.sleep(60)\n")
    p = ImplProcess([sys.executable, "-c", code], timeout=3.0)
    waits = []
    real_wait = p.proc.wait

    def wait(timeout=None):
        if not waits:  # the first wait is the one after shutdown; kill() waits on its own
            waits.append(timeout)
        return real_wait(timeout=timeout)

    p.proc.wait = wait
    problems = p.shutdown()
    assert waits == [3.0]  # min(--timeout, 5 s)
    assert problems == ["did not exit within 3 s after shutdown; killed"]  # the limit it waited
    assert p.proc.poll() is not None and get_group_members(p.pgid) == []


def test_command_that_exits_at_once_is_one_usage_error_R1804_R1833_R1861(three):
    """A command that exits before its first init reply never ran a vector: one line, no rows (R1861)."""
    with pytest.raises(CannotStart) as err:
        _suite(three, "init_crash")
    line = err.value.one_line()
    assert "\n" not in line and "cannot start" in line and "exited with status 7" in line
    assert "flux capacitor" in line


def test_protocol_version_mismatch_R1801(three):
    report = _suite(three, "wrong_protocol")
    assert _statuses(report) == ["fail", "fail", "fail"]
    assert "speaks 'ostlab-conform/99'" in report.results[0].reason


@pytest.mark.parametrize("argv", [["/nonexistent/ostlab-impl"], [str(HERE / "conftest.py")], ["false"]],
                         ids=["not-found", "not-executable", "exits-at-once"])
def test_command_that_cannot_start_is_one_usage_error_R1808_R1861(three, argv):
    with pytest.raises(CannotStart) as err:
        run_suite(argv, three, timeout=2)
    assert "\n" not in err.value.one_line() and err.value.one_line().startswith(f"{argv[0]}: the implementation "
                                                                               "cannot start: ")


def test_cli_cannot_start_exits_2_with_one_line_R1861(three):
    import subprocess

    r = subprocess.run([sys.executable, "-m", "ostlab", "conform", "--vectors", str(three.root), "--",
                        "/nonexistent/ostlab-impl"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "cannot start '/nonexistent/ostlab-impl'" in r.stderr, r.stderr


def test_content_failure_names_what_was_sent_expected_and_got_R1807_R1862(three):
    report = _suite(three, "wrong_schedule")
    r = report.results[1]
    assert r.status == "fail"
    what, sent, expected, got = r.reason.split("; ", 3)
    assert what.startswith("schedule[0].")
    assert sent.startswith("sent schedule request 2: {")
    assert expected.startswith("expected {") and got.startswith("got {")


def test_each_value_of_a_failure_line_is_cut_at_200_characters_R1807_R1862(three):
    """R1807, R1862: the request sent and the reply got are quoted cut at 200 characters (a value
    that fits is kept whole); a cut one ends with '...' inside those 200."""
    from ostlab.harness.wire import quote

    report = _suite(three, "wrong_schedule")
    _, sent, _, got = report.results[1].reason.split("; ", 3)
    request = sent.split(": ", 1)[1]
    assert len(request) == 200 and request.endswith("...")  # a schedule request is longer than that
    assert len(got[len("got "):]) <= 200
    assert quote("x" * 198) == repr("x" * 198)  # 200 characters with its quotes: kept whole
    assert quote("x" * 199) == repr("x" * 199)[:197] + "..."
    assert len(quote(list(range(500)))) == 200 and quote(list(range(500))).startswith("[0,1,2,")


def test_no_shell_is_involved_R1808(tmp_path):
    """Shell syntax in an argument reaches the program literally."""
    marker = tmp_path / "pwned"
    proc = ImplProcess([sys.executable, "-c", "import sys; print(sys.argv[1]); sys.stdout.flush()",
                        f"; touch {marker}"], timeout=5)
    assert proc.proc.stdout is not None
    proc.proc.wait(timeout=5)
    proc.kill()
    assert not marker.exists()


def test_process_runs_in_its_own_group_R1808():
    proc = ImplProcess([sys.executable, "-c", "import time; time.sleep(30)"], timeout=5)
    try:
        assert os.getpgid(proc.proc.pid) == proc.proc.pid != os.getpgid(0)
        assert get_group_members(proc.pgid) == [proc.proc.pid]
    finally:
        proc.kill()
    assert get_group_members(proc.pgid) == []


def test_check_reply_accepts_error_replies_and_rejects_bad_codes_R1806():
    ok = {"in_reply_to": 1, "type": "error", "code": "unsupported", "message": "no"}
    assert check_reply(ok, 1, "run_ok") is ok
    with pytest.raises(WireError, match="code"):
        check_reply({**ok, "code": "oops"}, 1, "run_ok")
    with pytest.raises(WireError, match="not a JSON object"):
        check_reply([1], 1, "run_ok")


def test_last_stderr_line_without_a_newline_is_kept_R1809():
    """R1809: the implementation's last stderr lines, the final one even when it ends without a newline."""
    p = ImplProcess([sys.executable, "-c", "import sys; sys.stderr.write('first\\nlast words'); sys.stderr.flush()"],
                    timeout=5)
    p.proc.wait(timeout=20)
    assert p.stderr_tail()[-2:] == ["first", "last words"]
    p.shutdown()


def test_table_columns_line_up_whatever_the_vector_ids_R1832():
    """R1832: the vector column is as wide as the longest id, so results line up under their header."""
    from ostlab.harness.report import format_table
    from ostlab.harness.runner import SuiteReport, VectorResult

    rep = SuiteReport(["impl"], {"name": "x", "version": "1"},
                      [VectorResult("schedule/a-rather-long-vector-id", "schedule", "positive", "pass"),
                       VectorResult("s/b", "schedule", "positive", "fail", "why")])
    lines = format_table(rep).splitlines()
    head = next(ln for ln in lines if "result" in ln and "vector" in ln)
    col = head.index("result")
    rows = [ln for ln in lines if "PASS" in ln or "FAIL" in ln]
    assert len(rows) == 2 and all(ln[col:col + 4] in ("PASS", "FAIL") for ln in rows)
