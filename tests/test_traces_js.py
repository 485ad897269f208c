"""Our traces read by an independent MCAP reader: TypeScript ``@mcap/core`` (spec/TRACE.md R1207, R1267-R1268).

Needs node and ``tests/js/node_modules`` (install with ``cd tests/js && npm ci``); skipped with the
reason otherwise.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from ostlab.recording import record_run
from ostlab.refimpl.engine import RunOptions
from ostlab.runner import RunRequest
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area
from ostlab.traces import TRACE_FORMAT, open_trace

JS = Path(__file__).resolve().parent / "js"
SCRIPT = JS / "count_messages.cjs"


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: cannot run the @mcap/core reader")
    if not (JS / "node_modules" / "@mcap" / "core").is_dir() or not (JS / "node_modules" / "fzstd").is_dir():
        pytest.skip("tests/js/node_modules lacks @mcap/core or fzstd: run (cd tests/js && npm ci)")
    return node


@pytest.mark.parametrize("foxglove", [False, True])
def test_R1207_typescript_mcap_reader_counts_match_ours(tmp_path, foxglove):
    """R1267-R1268: @mcap/core's stream reader (CRCs checked) reads every message of a /2 trace and of one
    with pictures; its indexed reader finds every message of the latter (chunk and message indexes) and no
    chunk in a plain /2 trace, which has no index (so an indexed reader falls back to reading it linearly)."""
    node = _node()
    path = str(tmp_path / "js.mcap")
    record_run(RunRequest(generate_scenario(4, 6, 3, area=Area(40, 20)), RunOptions(keyframe_interval=5)), path,
               chunk_size=4096, foxglove=foxglove)
    p = subprocess.run([node, str(SCRIPT), path], capture_output=True, text=True, timeout=120, cwd=JS)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    ours = open_trace(path).channel_counts()
    assert out["stream"] == ours
    assert out["indexed"] == (ours if foxglove else {})
    assert out["header"] == {"profile": TRACE_FORMAT, "library": TRACE_FORMAT}
    assert out["metadata"] == ["ostlab.run", "ostlab.summary"] and out["attachments"] == ["scenario.json"]
    assert (out["chunks"] > 1) == foxglove


def test_R1207_typescript_reader_rejects_a_corrupt_chunk(tmp_path):
    """Negative control: the same script fails on a trace whose chunk CRC was broken."""
    node = _node()
    path = tmp_path / "bad.mcap"
    record_run(RunRequest(generate_scenario(4, 6, 3, area=Area(40, 20)), RunOptions()), str(path))
    data = bytearray(path.read_bytes())
    off = 8  # past the magic: walk the records (header, metadata, attachment) to the first chunk
    while data[off] != 0x06:
        off += 9 + int.from_bytes(data[off + 1:off + 9], "little")
    data[off + 9 + 24] ^= 0xFF  # the chunk's uncompressed CRC
    path.write_bytes(bytes(data))
    p = subprocess.run([node, str(SCRIPT), str(path)], capture_output=True, text=True, timeout=120, cwd=JS)
    assert p.returncode != 0 and "crc" in p.stderr.lower()
