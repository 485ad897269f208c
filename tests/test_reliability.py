"""Every byte read bounded and checked, every stream failure and signal a clean end (issue 21 items 3-9).

SPEC.md R027-R030 (bounded reads, regular files, ostlab's own files, serve lines), R2230-R2236 (standard
streams, broken pipes, closed descriptors, signals, FIFO outputs, folder names, one line per failure) and
TRACE.md R1233-R1236 (records checked against their schemas and the run).
"""

from __future__ import annotations

import copy
import glob
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from ostlab.cli import cli
from ostlab.outputs import check_outputs, get_ledger_path, open_output, write_output
from ostlab.spec.errors import InputError, InterpreterBug
from ostlab.spec.reading import read_input_file, read_line, read_stream

PY = [sys.executable, "-c", "from ostlab.cli import main; main()"]


def ostlab(*args, cwd=None, **kw) -> subprocess.CompletedProcess:
    """A real ``ostlab`` process (its own descriptors), so streams and signals are the operating system's."""
    return subprocess.run([*PY, *args], cwd=cwd, capture_output=kw.pop("capture", True), timeout=60,
                          env=dict(os.environ, OSTLAB_PROGRESS="0"), **kw)


def invoke(*args, input=None):
    return CliRunner().invoke(cli, list(args), input=input, prog_name="ostlab")


@pytest.fixture
def small(tmp_path):
    """A small scenario, problem and trace."""
    s = invoke("scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--width", "8", "--height", "4",
               "--out", str(tmp_path / "s.json"))
    assert s.exit_code == 0, s.output
    problem = {"objects": [{"id": 0, "location": [1, 1], "destination": [5, 5], "agents_needed": 1}],
               "agents": [{"id": 0, "location": [0, 0], "cost": 0}]}
    (tmp_path / "p.json").write_text(json.dumps(problem))
    t = invoke("run", str(tmp_path / "s.json"), "--trace", str(tmp_path / "t.mcap"))
    assert t.exit_code == 0, t.output
    return tmp_path


class _Endless:
    """A stream without end, counting what it handed out."""

    def __init__(self):
        self.given = 0

    def read(self, n=-1):
        n = 1 << 20 if n is None or n < 0 else n
        self.given += n
        return b" " * n


# -- R027-R030: reading ------------------------------------------------------------------------------
def test_R027_a_file_at_its_bound_is_read_and_one_byte_more_is_refused_unread(tmp_path):
    p = tmp_path / "doc.json"
    p.write_bytes(b"[" + b" " * 98 + b"]")
    assert read_input_file(p, 100) == p.read_bytes()
    p.write_bytes(b"[" + b" " * 99 + b"]")
    with pytest.raises(InputError, match=r"larger than 100 bytes.*R027"):
        read_input_file(p, 100)


def test_R027_a_stream_without_end_is_refused_after_the_bound_plus_one_byte():
    stream = _Endless()
    with pytest.raises(InputError, match="R027"):
        read_stream(stream, 5000)
    assert stream.given == 5001


def test_R027_stdin_and_every_json_input_have_the_document_bound(small, monkeypatch):
    import ostlab.spec.reading as reading

    monkeypatch.setattr(reading, "MAX_DOCUMENT_BYTES", 300)
    big = (small / "s.json").read_bytes().rstrip() + b" " * 400
    (small / "big.json").write_bytes(big)
    for args, data in ((["run", "-", "--no-trace"], big), (["run", str(small / "big.json"), "--no-trace"], None),
                       (["schedule", str(small / "big.json")], None),
                       (["run", str(small / "s.json"), "--no-trace", "--faults", str(small / "big.json")], None)):
        r = invoke(*args, input=data)
        assert r.exit_code == 2 and "larger than 300 bytes" in r.stderr and "R027" in r.stderr, (args, r.output)


@pytest.mark.parametrize("target", ["fifo", "/dev/zero", "/dev/urandom", "/dev/null", "folder"])
def test_R028_a_fifo_device_or_folder_is_refused_at_once_where_a_file_is_required(small, target):
    path = {"fifo": str(small / "in.fifo"), "folder": str(small)}.get(target, target)
    if target == "fifo":
        os.mkfifo(path)
    for args in (["run", path, "--no-trace"], ["schedule", path], ["replay", path], ["check-trace", path],
                 ["check", "--scenario", path]):
        t0 = time.monotonic()
        r = invoke(*args)
        assert r.exit_code == 2 and len(r.stderr.splitlines()) == 1, (args, r.output)
        assert "not a regular file (R028)" in r.stderr or "is a directory" in r.stderr, (args, r.output)
        assert time.monotonic() - t0 < 10


def test_R028_standard_input_may_be_any_stream(small):
    with open(small / "s.json", "rb") as fh:
        r = subprocess.run([*PY, "run", "-", "--no-trace"], stdin=fh, capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr
    with open("/dev/zero", "rb") as zero:  # a device: read with R027's bound, then refused
        r = subprocess.run([*PY, "run", "-", "--no-trace"], stdin=zero, capture_output=True, timeout=60)
    assert r.returncode == 2 and b"R027" in r.stderr


@pytest.mark.parametrize("line", [b"[" * 100_000 + b"\n", b'{"path": "' + b"x" * (1 << 20) + b'"}\n',
                                  b"\xff\xfe\n", b'{"path": ["x"], "sha256": 5}\n5\nnull\n', b"\x00" * 64])
def test_R029_a_forged_or_torn_ledger_never_fails_a_command_nor_vouches(small, line):
    ledger = get_ledger_path()
    old = ledger.read_bytes() if ledger.is_file() else b""
    try:
        ledger.write_bytes(old + line)
        mine = small / "mine.json"
        mine.write_text("the user's file")
        with pytest.raises(InputError, match="not written by ostlab"):
            check_outputs([str(mine)])
        r = invoke("run", str(small / "s.json"), "--trace", str(small / "again.mcap"))
        assert r.exit_code == 0, r.output
    finally:
        ledger.write_bytes(old)


def test_R029_a_ledger_that_is_a_fifo_neither_hangs_nor_vouches(small, monkeypatch):
    state = small / "state"
    state.mkdir()
    os.mkfifo(state / "outputs.jsonl")
    monkeypatch.setenv("OSTLAB_STATE_DIR", str(state))
    t0 = time.monotonic()
    r = invoke("scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--out", str(small / "new.json"))
    assert r.exit_code == 0 and time.monotonic() - t0 < 20
    r = invoke("scenario", "generate", "-n", "2", "-m", "2", "-s", "1", "--out", str(small / "new.json"))
    assert r.exit_code == 2 and "not written by ostlab" in r.stderr  # nothing was recorded: it is not ostlab's


def test_R029_a_forged_cache_is_ignored_and_a_forged_manifest_refused(tmp_path):
    from ostlab.experiments.sweep import ResultStore
    from ostlab.harness.vectors import load_corpus

    store = ResultStore(tmp_path / "tasks")
    task = {"kind": "x"}
    p = store.path("ab" + "0" * 30)
    p.parent.mkdir(parents=True)
    for forged in (b"[" * 100_000, b'{"task": {"kind": "x"}, "task": 1}', b"\xff"):
        p.write_bytes(forged)
        assert store.get(task, "ab" + "0" * 30) is None
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for manifest in (b"[" * 100_000, b'{"format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "spec_version": "2.0.0", "vectors": 5}',
                     b'{"format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "spec_version": "2.0.0", "vectors": [{"file": 1}]}'):
        (corpus / "MANIFEST.json").write_bytes(manifest)
        with pytest.raises(InputError):
            load_corpus(corpus)


def test_R030_a_serve_line_over_the_bound_is_dropped_and_the_session_goes_on(monkeypatch):
    import io

    import ostlab.harness.serve as serve

    monkeypatch.setattr(serve, "MAX_REQUEST_LINE_BYTES", 1000)
    init = b'{"id": 9, "type": "init", "protocol": "ostlab-conform/2", "levels": ["schedule"]}\n'
    stdin = io.BytesIO(b"[" + b"1," * 5000 + b"1]\n" + init)
    out = io.StringIO()
    serve.serve(stdin, out)
    lines = out.getvalue().splitlines()
    assert "R030" in lines[0] and '"in_reply_to":9' in lines[1] and "init_ok" in lines[1]


def test_R030_read_line_never_keeps_more_than_the_bound():
    import io

    stream = io.BytesIO(b"x" * 10_000 + b"\nnext\n")
    assert read_line(stream, 100) == (b"", True)
    assert read_line(stream, 100) == (b"next\n", False)


# -- R2230-R2236: streams, signals, outputs -----------------------------------------------------------
WRITERS = [["schedule", "p.json"], ["run", "s.json", "--json", "--no-trace"],
           ["scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--width", "8", "--height", "4", "--out", "-"]]


@pytest.mark.parametrize("argv", WRITERS, ids=lambda a: a[0])
def test_R2230_full_or_closed_standard_output_is_one_line_and_exit_2(small, argv):
    with open("/dev/full", "wb") as full:
        r = subprocess.run([*PY, *argv], cwd=small, stdout=full, stderr=subprocess.PIPE, timeout=60)
    assert r.returncode == 2 and r.stderr.decode().splitlines() == [
        "ostlab: error: <stdout>: cannot write: No space left on device (R2230)"]
    r = subprocess.run([*PY, *argv], cwd=small, stderr=subprocess.PIPE, timeout=60, preexec_fn=lambda: os.close(1))
    assert r.returncode == 2 and b"standard output is closed" in r.stderr and len(r.stderr.splitlines()) == 1


def test_R2230_R2232_serve_with_closed_stdin_or_stdout(small):
    r = subprocess.run([*PY, "serve"], stderr=subprocess.PIPE, stdout=subprocess.PIPE, timeout=60,
                       preexec_fn=lambda: os.close(0))
    assert r.returncode == 2 and b"standard input is closed" in r.stderr
    r = subprocess.run([*PY, "serve"], input=b'{"id": 1, "type": "shutdown"}\n', stderr=subprocess.PIPE,
                       timeout=60, preexec_fn=lambda: os.close(1))
    assert r.returncode == 2 and b"standard output is closed" in r.stderr


def test_R2230_a_failing_standard_error_leaves_the_exit_status(small):
    with open("/dev/full", "wb") as full:
        r = subprocess.run([*PY, "schedule", "p.json"], cwd=small, stderr=full, stdout=subprocess.PIPE, timeout=60)
    assert r.returncode == 0 and b"makespan" in r.stdout


def test_R2231_a_reader_gone_gives_141_and_nothing_on_stderr(small):
    read, write = os.pipe()
    os.close(read)
    r = subprocess.run([*PY, "schedule", "p.json"], cwd=small, stdout=write, stderr=subprocess.PIPE, timeout=60)
    os.close(write)
    assert r.returncode == 141 and r.stderr == b""


def test_R2232_closed_descriptors_are_filled_with_dev_null(small):
    code = ("import os, sys\nfrom ostlab.cli import _guard_streams\nwith _guard_streams():\n"
            "    os.write(2, os.readlink('/proc/self/fd/1').encode())\n")
    r = subprocess.run([sys.executable, "-c", code], stderr=subprocess.PIPE, timeout=60,
                       preexec_fn=lambda: os.close(1))
    assert r.stderr == b"/dev/null"


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_R2233_a_signal_during_a_trace_write_removes_the_temporary_file(tmp_path, name):
    (tmp_path / "keep.mcap").write_bytes(b"the user's")
    proc = _start_long_write(tmp_path, signal.SIG_DFL)  # (SIGHUP at its default even under `nohup pytest`)
    num = getattr(signal, name)
    proc.send_signal(num)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + num
    assert len(err.decode().splitlines()) == 1 and ("interrupted" if name == "SIGINT" else name) in err.decode()
    assert sorted(os.listdir(tmp_path)) == ["big.json", "keep.mcap"], os.listdir(tmp_path)


def _start_long_write(tmp_path, sighup) -> subprocess.Popen:
    """A step-engine run of N = 10, M = 200 recording a trace, started with SIGHUP set to ``sighup``, once its
    temporary trace file exists."""
    s = invoke("scenario", "generate", "-n", "10", "-m", "200", "-s", "0", "--out", str(tmp_path / "big.json"))
    assert s.exit_code == 0
    proc = subprocess.Popen([*PY, "run", "big.json", "--engine", "step", "--trace", "t.mcap", "--no-progress"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGHUP, sighup))
    deadline = time.monotonic() + 60
    while not glob.glob(str(tmp_path / ".t.mcap.*.ostlab-tmp")) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before its trace was under way"
    return proc


def test_R2233_a_sighup_ignored_at_start_stays_ignored(tmp_path):
    """R2233: under ``nohup`` (SIGHUP ignored when ostlab starts) a SIGHUP during the write changes nothing: the
    run finishes and its trace is written.  (The test above is its negative control: SIGHUP at its default
    ends the run with 129.)"""
    from ostlab.traces import open_trace

    proc = _start_long_write(tmp_path, signal.SIG_IGN)
    proc.send_signal(signal.SIGHUP)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()
    assert "SIGHUP" not in err.decode() and open_trace(str(tmp_path / "t.mcap")).summary["verdict"] == "finished"
    assert sorted(os.listdir(tmp_path)) == ["big.json", "t.mcap"], os.listdir(tmp_path)


def test_R2233_the_final_step_holds_signals_back(tmp_path, monkeypatch):
    """While the final step swaps files, SIGTERM, SIGHUP and SIGINT are blocked (delivered after it)."""
    import ostlab.outputs as outputs

    seen = []
    commit = outputs._commit

    def watched(tmp, real, force, shown):
        seen.append(signal.pthread_sigmask(signal.SIG_BLOCK, []))
        return commit(tmp, real, force, shown)

    monkeypatch.setattr(outputs, "_commit", watched)
    write_output(tmp_path / "x.txt", "x")
    assert {signal.SIGTERM, signal.SIGHUP, signal.SIGINT} <= seen[0]
    assert signal.SIGTERM not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def _signal_from_another_thread_while_held(monkeypatch, defer):
    """A SIGTERM that another thread takes (as numpy's BLAS threads can) while a final step is under way:
    the steps at which the command's handler ran, in order."""
    import ostlab.cli as cli
    import ostlab.outputs as outputs

    if not defer:
        monkeypatch.setattr(cli, "defer_signal", lambda signum: False)  # negative control: no Python hold
    log = []
    ready, fired = threading.Event(), threading.Event()

    def taker():
        ready.wait(10)
        signal.pthread_kill(threading.get_ident(), signal.SIGTERM)  # delivered to this thread, not blocked here
        fired.set()

    worker = threading.Thread(target=taker)
    olds = {name: signal.getsignal(getattr(signal, name)) for name in cli.CLEAN_SIGNALS}
    signal.signal(signal.SIGTERM, cli._on_signal)
    try:
        worker.start()
        try:
            with outputs._signals_held():
                ready.set()
                fired.wait(10)
                for _ in range(1000):  # bytecodes on which the interpreter runs a pending handler
                    pass
                log.append("held step done")
        except cli.Terminated:
            log.append("terminated")
        worker.join(10)
    finally:
        for name, old in olds.items():  # (the handler ignores all three once it has run)
            signal.signal(getattr(signal, name), old)
    return log


def test_R2233_a_signal_another_thread_takes_still_waits_for_the_final_step(monkeypatch):
    assert _signal_from_another_thread_while_held(monkeypatch, defer=True) == ["held step done", "terminated"]


def test_R2233_negative_control_without_the_python_hold_the_signal_lands_inside_the_step(monkeypatch):
    assert _signal_from_another_thread_while_held(monkeypatch, defer=False) == ["terminated"]


def test_R2234_a_fifo_nobody_reads_is_refused_not_waited_on(small):
    fifo = small / "out.fifo"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    r = invoke("scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--out", str(fifo))
    assert r.exit_code == 2 and "no process is reading (R2234)" in r.stderr and time.monotonic() - t0 < 10
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    time.sleep(0.2)
    with open_output(str(fifo), "wb") as fh:
        fh.write(b"through the pipe")
    reader.join(10)
    assert got == [b"through the pipe"]


def _write_to_slow_reader(fifo, write) -> list:
    """A reader that opens ``fifo`` at once but starts reading only after 0.3 s; ``write`` fills it."""
    fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # open now (a writer is not refused), then read blocking
    os.set_blocking(fd, True)
    got = []
    reader = threading.Thread(target=lambda: (time.sleep(0.3), got.append(os.fdopen(fd, "rb").read())))
    reader.start()
    try:
        write()
    finally:
        reader.join(10)
    return got


def test_R2234_a_fifo_output_is_written_blocking_when_its_reader_is_slow(small):
    """R2234: the FIFO is opened without waiting, then written blocking: 1 MiB (far over a pipe's buffer)
    reaches a reader that falls behind, whole."""
    fifo, data = small / "slow.fifo", bytes(range(256)) * 4096
    os.mkfifo(fifo)

    def write():
        with open_output(str(fifo), "wb") as fh:
            fh.write(data)
    assert _write_to_slow_reader(fifo, write) == [data]
    # negative control: the same writes on the descriptor left non-blocking fail once the pipe is full
    os.unlink(fifo)
    os.mkfifo(fifo)

    def write_nonblocking():
        wfd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        try:
            with pytest.raises(BlockingIOError):
                view = memoryview(data)
                while view:
                    view = view[os.write(wfd, view):]
        finally:
            os.close(wfd)
    assert _write_to_slow_reader(fifo, write_nonblocking) != [data]


def test_R2234_serve_refuses_a_trace_that_is_not_a_regular_file(small):
    import io

    from ostlab.harness.serve import serve

    os.mkfifo(small / "t.fifo")
    scenario = json.loads((small / "s.json").read_text())
    lines = b"".join(json.dumps({"id": k, "type": "run", "scenario": scenario, "trace": trace,
                                 "options": {"protocol": "ccp", "keyframe_interval": 10}}).encode() + b"\n"
                     for k, trace in enumerate((str(small / "t.fifo"), "/dev/zero"), start=1))
    out = io.StringIO()
    serve(io.BytesIO(lines), out)
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    assert [r["type"] for r in replies] == ["error", "error"] and all("R2234" in r["message"] for r in replies)


def test_R2235_an_output_name_ending_in_a_separator_is_refused(small):
    r = invoke("scenario", "generate", "-n", "2", "-m", "2", "-s", "0", "--out", str(small / "newdir") + "/")
    assert r.exit_code == 2 and "R2235" in r.stderr and not (small / "newdir").exists()
    r = invoke("replay", str(small / "t.mcap"), "--render", "3", "--out", str(small / "pic") + "/")
    assert r.exit_code == 2 and not (small / "pic").exists()


def _cut(small, size: int):
    p = small / f"cut{size}.mcap"
    p.write_bytes((small / "t.mcap").read_bytes()[:size])
    return str(p)


def test_R2236_R1233_a_trace_cut_in_its_first_step_is_one_line_for_every_use(small):
    from ostlab.traces import open_trace

    cut = _cut(small, 3000)
    assert open_trace(cut).truncated_after == -1
    for args in (["--verify"], ["--at", "0"], ["--at", "3", "--json"], ["--render", "0", "--out", str(small / "a.png")],
                 ["--gantt", str(small / "g.svg")], ["--gif", str(small / "g.gif")]):
        r = invoke("replay", cut, *args)
        assert r.exit_code == 2 and len(r.stderr.splitlines()) == 1 and "R1233" in r.stderr, (args, r.stderr)
        assert "step -1" not in r.stderr
    info = invoke("replay", cut)
    assert info.exit_code == 0 and "cut before the end of its first step" in info.stdout and "step -1" not in info.stdout
    # the other commands that draw or write from the trace refuse it the same way, and write nothing
    for args in (["export", "foxglove", cut, "--out", str(small / "fox.mcap")],
                 ["view", cut, "--out", str(small / "v.html")]):
        r = invoke(*args)
        assert r.exit_code == 2 and len(r.stderr.splitlines()) == 1 and "R1233" in r.stderr, (args, r.stderr)
        assert "step -1" not in r.stderr and not os.path.exists(args[-1]), args


# -- TRACE.md R1234-R1236: records ----------------------------------------------------------------------
def _rewrite(small, topic: str, edit) -> str:
    from ostlab.fuzz_cli import _get_trace_messages, rewrite_trace

    messages = _get_trace_messages(str(small / "t.mcap"))
    k = next(i for i, (_, ch, _m) in enumerate(messages) if ch.topic == topic)
    record = json.loads(messages[k][2].data)
    path = small / f"bad-{topic}.mcap"
    path.write_bytes(rewrite_trace(str(small / "t.mcap"), {k: json.dumps(edit(record)).encode()}))
    return str(path)


def _all_null(record):
    return {k: None for k in record}


def _ints_as_strings(record):
    def conv(v):
        if isinstance(v, bool):
            return v
        if isinstance(v, int):
            return str(v)
        if isinstance(v, list):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v
    return conv(record)


@pytest.mark.parametrize("topic", ["keyframe", "fsa", "object"])
@pytest.mark.parametrize("edit", [_all_null, _ints_as_strings], ids=["null", "strings"])
def test_R1234_the_issue_cases_are_refused_naming_file_channel_step_field(small, topic, edit):
    """Issue 21 item 6: every field of the first keyframe, fsa or object record null, or its integers as
    strings: replay --at, check-trace and view all refuse it (exit 2), naming file, channel, step and field."""
    bad = _rewrite(small, topic, edit)
    last = str(json.loads(invoke("replay", str(small / "t.mcap"), "--json").stdout)["summary"]["steps"])
    for args in (["replay", bad, "--at", last, "--json"], ["check-trace", bad],
                 ["view", bad, "--out", str(small / "v.html")]):
        r = invoke(*args)
        assert r.exit_code == 2, (args, r.output)
        line = r.stderr.strip()
        assert line.startswith(f"ostlab: error: {bad}: corrupt: {topic} record at step ") and "(R1234)" in line, line


def test_R1234_diff_checks_every_record_and_check_trace_its_jsonl(small):
    bad = _rewrite(small, "fsa", lambda r: dict(r, agent=None))
    for a, b in ((str(small / "t.mcap"), bad), (bad, str(small / "t.mcap")), (bad, bad)):
        r = invoke("diff", a, b)
        assert r.exit_code == 2 and "fsa record" in r.stderr and "R1234" in r.stderr
    from ostlab.traces import open_trace

    with open_trace(str(small / "t.mcap")) as reader:
        events = list(reader.events())
        head = {"scenario": reader.scenario_json}
    events[3] = (events[3][0], events[3][1], dict(events[3][2], step="3"))
    jsonl = small / "e.jsonl"
    jsonl.write_text("\n".join(json.dumps(x) for x in [head] + [list(e) for e in events]) + "\n")
    r = invoke("check-trace", str(jsonl))
    assert r.exit_code == 2 and "R1234" in r.stderr


@pytest.mark.parametrize("value", [1.0, True, "1", 2**63, -1, None])
def test_R1235_an_integer_is_an_integer_token_within_2_63(value):
    from ostlab.traces.records import check_record

    record = {"step": 3, "agent": 0, "module": "search", "from": "A", "event": "e", "to": "B"}
    check_record(record, "fsa", 3, "t.mcap")
    with pytest.raises(InputError, match="fsa record at step 3: agent:"):
        check_record(dict(record, agent=value), "fsa", 3, "t.mcap")


def test_R1235_a_schema_keyword_the_checker_does_not_know_is_refused():
    from ostlab.traces.records import _prepare

    _prepare({"type": "object", "properties": {"a": {"const": 3}}}, "x")
    with pytest.raises(InterpreterBug, match="prefixItems"):
        _prepare({"type": "array", "prefixItems": [{"type": "integer"}]}, "x")


def test_R1236_records_naming_agents_objects_or_cells_the_run_lacks_are_refused(small):
    cases = {"fsa": lambda r: dict(r, agent=10**6),
             "object": lambda r: dict(r, position=[10**6, 0]),
             "keyframe": lambda r: dict(r, agents=r["agents"][:1])}
    for topic, edit in cases.items():
        r = invoke("check-trace", _rewrite(small, topic, edit))
        assert r.exit_code == 2 and f"{topic} record" in r.stderr and "(R1236)" in r.stderr, r.stderr
    modules = _rewrite(small, "keyframe", lambda r: dict(r, agents=[dict(a, modules={}) for a in r["agents"]]))
    r = invoke("view", modules, "--out", str(small / "v.html"))
    assert r.exit_code == 2 and "modules" in r.stderr


def test_R1236_a_delay_fault_counts_steps_and_names_no_agent(tmp_path):
    """R1236, R2015: a delay fault's ``by`` is a number of steps, so a delay longer than N steps is a
    readable record (it was refused as "not an agent"), while its ``to`` must still be an agent."""
    from ostlab.traces.records import check_record, get_run_world

    faults = tmp_path / "f.json"
    faults.write_text(json.dumps({"format": "ostlab-faults/1", "delay": [{"kind": "found", "by": 40}]}))
    trace, scenario = str(tmp_path / "t.mcap"), str(tmp_path / "s.json")
    assert invoke("scenario", "generate", "-n", "3", "-m", "4", "-s", "1", "--out", scenario).exit_code == 0
    r = invoke("run", scenario, "--faults", str(faults), "--trace", trace)
    assert r.exit_code in (0, 1), r.output
    for args in (["check-trace", trace], ["replay", trace, "--verify"], ["view", trace, "--out", str(tmp_path / "v.html")]):
        assert invoke(*args).exit_code in (0, 1), args
    from ostlab.traces import open_trace

    with open_trace(trace) as reader:
        sj = reader.scenario_json
        world = get_run_world(json.loads(sj) if isinstance(sj, (str, bytes)) else sj, reader.run_config)
        delays = [rec for topic, _s, rec in reader.events(("fault",)) if rec["fault"] == "delay"]
    assert delays and all(rec["by"] >= 40 > world.agents for rec in delays)
    with pytest.raises(InputError, match=r"fault record at step \d+: to: 7 is not an agent of this run \(N = 3\)"):
        check_record(dict(delays[0], to=7), "fault", delays[0]["step"], "t.mcap", world)


def test_R1236_a_failing_value_check_is_never_taken_for_a_pass(monkeypatch):
    """R1234, R1236: only the schema validator's own error falls back to naming the schema field; a value check
    of a schema-valid record that breaks is a bug, raised (it was caught, and the record passed unchecked)."""
    from ostlab.traces import records
    from ostlab.traces.records import check_record

    world = records.RunWorld(agents=2, objects=3, width=10, height=10, modules=None)
    record = {"step": 3, "agent": 0, "module": "search", "from": "A", "event": "e", "to": "B"}
    check_record(record, "fsa", 3, "t.mcap", world)
    with pytest.raises(InputError, match=r"agent: 5 is not an agent of this run \(N = 2\) \(R1236\)"):
        check_record(dict(record, agent=5), "fsa", 3, "t.mcap", world)

    def broken(record, topic, world):
        raise TypeError("a broken value check")

    monkeypatch.setattr(records, "get_value_problem", broken)
    with pytest.raises(TypeError, match="a broken value check"):
        check_record(record, "fsa", 3, "t.mcap", world)


_JSON = st.recursive(st.none() | st.booleans() | st.integers(-3, 2**64) | st.sampled_from([0.5, 1.0, -2.0])
                     | st.sampled_from(["", "x", "found", "waiting", "SEARCHING"]),
                     lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
                         st.sampled_from(["step", "agent", "id", "position", "status", "agents", "objects",
                                          "module", "from", "to", "event", "target", "modules", "x"]),
                         inner, max_size=5), max_leaves=12)


def _mutants(record):
    """The record and variants of it with one field swapped for a random JSON value."""
    return st.tuples(st.sampled_from(sorted(record)), _JSON).map(lambda kv: dict(record, **{kv[0]: kv[1]}))


_BASES = {"keyframe": {"step": 0, "agents": [{"id": 0, "position": [0, 0], "state": "S", "modules": {"a": "b"},
                                              "target": None, "task_index": 0, "waypoint": 1}],
                       "objects": [{"id": 0, "position": [1, 1], "status": "waiting"}]},
          "object": {"step": 1, "object": 0, "event": "found", "agents": [0], "position": [1, 2]},
          "fsa": {"step": 3, "agent": 0, "module": "search", "from": "A", "event": "e", "to": "B", "target": None}}


def _agree(accept, validate, record) -> bool:
    try:
        validate(record)
        ok = True
    except Exception:  # noqa: BLE001 - fastjsonschema's refusal
        ok = False
    return accept(record) == ok


@settings(max_examples=300)
@given(st.sampled_from(sorted(_BASES)).flatmap(lambda t: st.tuples(st.just(t), _mutants(_BASES[t]))))
def test_R1237_the_fast_acceptor_agrees_with_fastjsonschema(case):
    """The generated acceptor (the fast path) says yes exactly where fastjsonschema does."""
    from ostlab.traces import records

    topic, record = case
    records.get_record_validator(topic)
    assert _agree(records._ACCEPTORS[topic], records._VALIDATORS[topic], record), record


def test_R1237_negative_control_an_acceptor_without_its_minimum_disagrees():
    """With ``minimum`` dropped from the generated code, the comparison above finds the difference."""
    import fastjsonschema

    from ostlab.traces import records

    records.get_record_validator("fsa")
    schema = json.loads((records.json.dumps(_fsa_schema())))
    broken = copy.deepcopy(schema)
    for prop in broken["properties"].values():
        prop.pop("minimum", None)
    accept = records._compile_acceptor(broken)
    validate = fastjsonschema.compile(schema)
    assert not _agree(accept, validate, dict(_BASES["fsa"], agent=-1))
    assert _agree(records._compile_acceptor(schema), validate, dict(_BASES["fsa"], agent=-1))


def _fsa_schema():
    from ostlab.traces.format import SCHEMA_DIR
    from ostlab.traces.records import _DRAFT04, _prepare

    schema = _prepare(json.loads((SCHEMA_DIR / "fsa.json").read_bytes()), "fsa")
    schema["$schema"] = _DRAFT04
    schema.pop("$id", None)
    return schema
