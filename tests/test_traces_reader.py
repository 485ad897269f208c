"""Reading traces, good and bad (spec/TRACE.md R1201, R1210-R1214, R1269)."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
import zstandard
from mcap.reader import make_reader
from mcap.writer import Writer

from ostlab.recording import build_run_config, record_run
from ostlab.refimpl.engine import RunOptions
from ostlab.runner import RunRequest
from ostlab.spec.errors import InputError
from ostlab.spec.scenario import generate_scenario, scenario_to_json
from ostlab.spec.world import Area
from ostlab.traces import TRACE_FORMAT, open_trace
from ostlab.traces.format import MAX_CHUNK_BYTES, get_schema_bytes
from ostlab.traces.reader import MAGIC
from ostlab.traces.writer import encode_json, encode_run_metadata


class _ChunkAt:
    """Where one chunk record is: its offset, its length and that of the message indexes after it."""

    def __init__(self, start: int, length: int, index_length: int):
        self.chunk_start_offset, self.chunk_length, self.message_index_length = start, length, index_length


class _Layout:
    """The chunks of a file, found by reading its records linearly (a plain /2 trace has no chunk index)."""

    def __init__(self, path: str):
        data = open(path, "rb").read()
        self.chunk_indexes: list[_ChunkAt] = []
        pos = 8
        while pos + 9 <= len(data):
            opcode, length = struct.unpack_from("<BQ", data, pos)
            if opcode == 0x06:
                self.chunk_indexes.append(_ChunkAt(pos, 9 + length, 0))
            elif opcode == 0x07 and self.chunk_indexes:
                self.chunk_indexes[-1].message_index_length += 9 + length
            elif opcode == 0x0F:
                break
            pos += 9 + length


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("rd") / "small.mcap")
    request = RunRequest(generate_scenario(4, 6, 3, area=Area(40, 20)), RunOptions(keyframe_interval=10))
    record_run(request, path, chunk_size=2048)
    events = list(open_trace(path).events())
    return path, request, _Layout(path), events


@pytest.fixture(scope="module")
def foxtrace(tmp_path_factory):
    """R1270: the same run with the picture channels (chunk and message indexes, R1268)."""
    path = str(tmp_path_factory.mktemp("rdf") / "small-foxglove.mcap")
    request = RunRequest(generate_scenario(4, 6, 3, area=Area(40, 20)), RunOptions(keyframe_interval=10))
    record_run(request, path, chunk_size=2048, foxglove=True)
    return path, request, _Layout(path), list(open_trace(path).events())


def _write(tmp_path, name: str, data: bytes) -> str:
    p = tmp_path / name
    p.write_bytes(data)
    return str(p)


def _one_line_error(path: str) -> str:
    with pytest.raises(InputError) as info:
        r = open_trace(path)
        list(r.events())
        r.summary  # noqa: B018
    msg = info.value.one_line()
    assert "\n" not in msg and msg.startswith(path)
    return msg


def test_R1210_events_in_log_order_only_event_topics(trace):
    path, _, _, events = trace
    steps = [s for _, s, _ in events]
    assert steps == sorted(steps) and events[-1][0] == "summary"
    assert not any(t.startswith("/") for t, _, _ in events)
    r = open_trace(path)
    assert r.complete and r.truncated_after is None
    assert r.summary == events[-1][2]


def test_R1214_events_from_a_step_seek_to_the_right_chunk(trace, foxtrace):
    """R1214: with chunk indexes (a trace with pictures) the reader seeks; a plain /2 trace (R1268) is
    read from the start; both give exactly the events from that step on, the same in both files."""
    path, _, summary, events = foxtrace
    r = open_trace(path)
    plain = open_trace(trace[0])
    assert events == trace[3]
    for step in (0, 1, 37, 80, events[-1][1]):
        assert list(r.events(from_step=step)) == [e for e in events if e[1] >= step]
        assert list(plain.events(from_step=step)) == [e for e in events if e[1] >= step]
    assert r._start_offset(80) > summary.chunk_indexes[0].chunk_start_offset  # it does seek
    assert plain._start_offset(80) is None  # no chunk index: from the start


def _boundaries(path, summary):
    cuts = set()
    for c in summary.chunk_indexes:
        cuts.update({c.chunk_start_offset, c.chunk_start_offset + c.chunk_length,
                     c.chunk_start_offset + c.chunk_length + c.message_index_length})
    return sorted(cuts)


def test_R1212_truncated_at_every_chunk_boundary_and_random_offsets(trace, tmp_path):
    """A cut file reads as a prefix with 'truncated after step X'; never a traceback or a hang."""
    path, _, summary, events = trace
    data = open(path, "rb").read()
    rng = np.random.Generator(np.random.PCG64(1212))
    offsets = _boundaries(path, summary) + sorted(int(x) for x in rng.integers(1, len(data) - 1, 40))
    offsets += [len(data) - 1, len(data) - 8, 9, 30]
    preamble_end = summary.chunk_indexes[0].chunk_start_offset
    seen_after = []
    for off in offsets:
        p = _write(tmp_path, "cut.mcap", data[:off])
        if off < preamble_end:
            assert "truncat" in _one_line_error(p) or "MCAP" in _one_line_error(p)
            continue
        r = open_trace(p)
        assert not r.complete
        after = r.truncated_after
        assert after is not None and after >= -1
        got = list(r.events())
        assert got == [e for e in events if e[1] <= after][:len(got)]
        assert got == [e for e in events if e[1] <= after]  # the whole complete prefix
        seen_after.append((off, after))
    # later cuts never lose steps; a cut after the last chunk keeps everything
    afters = [a for _, a in sorted(seen_after)]
    assert afters == sorted(afters) and afters[-1] == events[-1][1]
    assert len(set(afters)) > 3


def test_R1212_a_killed_run_leaves_a_readable_prefix(tmp_path):
    """SIGKILL a recording process midway: the flushed chunks read back as a truncated trace.

    The trace is written atomically (R2203): the target appears only when complete, so the readable
    prefix of a killed run is the temporary file beside it (TRACE.md R1206), and no torn target exists.
    """
    target = tmp_path / "killed.mcap"
    code = ("import sys; from ostlab.recording import record_run; from ostlab.runner import RunRequest;"
            "from ostlab.refimpl.engine import RunOptions; from ostlab.spec.scenario import generate_scenario;"
            f"record_run(RunRequest(generate_scenario(10, 200, 0), RunOptions()), {str(target)!r}, chunk_size=4096)")
    proc = subprocess.Popen([sys.executable, "-c", code])

    def partial():
        found = sorted(tmp_path.glob(".killed.mcap.*.ostlab-tmp"))
        return found[0] if found else None

    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (partial() is None or partial().stat().st_size < 60_000):
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        if proc.poll() is not None:
            pytest.skip("the run finished before it could be killed")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert not target.exists()  # R2203: no torn file at the target
    out = partial()
    r = open_trace(str(out))
    assert not r.complete and r.truncated_after is not None and r.truncated_after > 0
    events = list(r.events())
    assert events and events[-1][1] <= r.truncated_after and events[0][0] == "keyframe"


def test_R1213_empty_and_non_mcap_files(tmp_path):
    assert "empty" in _one_line_error(_write(tmp_path, "e.mcap", b""))
    assert "not an MCAP file" in _one_line_error(_write(tmp_path, "j.mcap", b'{"format": "x"}\n' * 4))
    assert "not an MCAP file" in _one_line_error(_write(tmp_path, "s.mcap", b"\x89MC"))
    assert "cannot read" in _one_line_error(str(tmp_path / "missing.mcap"))


def _craft(tmp_path, name, *, profile=TRACE_FORMAT, schema=None, run_meta=True, attach=True):
    """A hand-made MCAP file with our preamble and one message on a (possibly foreign) schema."""
    p = str(tmp_path / name)
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start(profile=profile, library="test")
        if run_meta:
            w.add_metadata("ostlab.run", encode_run_metadata({"protocol": "ccp"}, 10))
        if attach:
            w.add_attachment(0, 0, "scenario.json", "application/json", encode_json({"format": "x"}))
        name_, enc, data = schema or ("ostlab.fsa", "jsonschema", get_schema_bytes("fsa"))
        sid = w.register_schema(name_, enc, data)
        cid = w.register_channel("fsa", "json", sid)
        w.add_message(cid, 0, b'{"step":0}', 0)
        w.finish()
    return p


def test_R1201_newer_format_version_is_refused_naming_both(tmp_path):
    msg = _one_line_error(_craft(tmp_path, "v3.mcap", profile="ostlab-trace/3"))
    assert "ostlab-trace/3" in msg and "ostlab-trace/1 and ostlab-trace/2" in msg and "newer" in msg
    msg = _one_line_error(_craft(tmp_path, "v0.mcap", profile="ostlab-trace/0"))
    assert "older, unsupported" in msg
    msg = _one_line_error(_craft(tmp_path, "ros.mcap", profile="ros1"))
    assert "not an ostlab trace" in msg


def test_R1213_foreign_schema_and_missing_preamble(tmp_path):
    msg = _one_line_error(_craft(tmp_path, "ros.mcap", schema=("std_msgs/String", "ros1msg", b"string data")))
    assert "foreign schema" in msg and "std_msgs/String" in msg
    fake = json.dumps({"$id": "urn:someone:else", "type": "object"}).encode()
    assert "foreign schema" in _one_line_error(_craft(tmp_path, "f.mcap", schema=("ostlab.fsa", "jsonschema", fake)))
    assert "no ostlab.run" in _one_line_error(_craft(tmp_path, "nm.mcap", run_meta=False))
    assert "scenario.json" in _one_line_error(_craft(tmp_path, "na.mcap", attach=False))
    # negative control: the same crafted file with our schema opens
    assert open_trace(_craft(tmp_path, "ok.mcap")).run_config == {"protocol": "ccp"}


def _chunk_at(data: bytes, offset: int) -> dict:
    """Field offsets of the chunk record at ``offset`` (MCAP layout)."""
    body = offset + 9
    comp_len = struct.unpack_from("<I", data, body + 28)[0]
    return {"uncompressed_size": body + 16, "crc": body + 24, "data_len": body + 32 + comp_len,
            "data": body + 40 + comp_len}


def test_R1213_crc_mismatch_and_flipped_compressed_bytes(trace, tmp_path):
    path, _, summary, _ = trace
    data = bytearray(open(path, "rb").read())
    c = summary.chunk_indexes[2]
    f = _chunk_at(data, c.chunk_start_offset)
    bad = bytearray(data)
    bad[f["crc"]] ^= 0x01
    assert "CRC mismatch in chunk" in _one_line_error(_write(tmp_path, "crc.mcap", bytes(bad)))
    bad = bytearray(data)
    bad[f["data"] + 10] ^= 0xFF
    msg = _one_line_error(_write(tmp_path, "flip.mcap", bytes(bad)))
    assert "corrupt" in msg and "chunk" in msg


def test_R1213_random_bit_flips_are_errors_or_harmless(trace, tmp_path):
    """Never silently wrong: after any single flipped bit the reader errs or reads the same data."""
    path, _, _, events = trace
    data = open(path, "rb").read()
    good = open_trace(path)
    rng = np.random.Generator(np.random.PCG64(1213))
    errors = 0
    for _ in range(60):
        pos = int(rng.integers(0, len(data)))
        bad = bytearray(data)
        bad[pos] ^= 1 << int(rng.integers(0, 8))
        p = _write(tmp_path, "bits.mcap", bytes(bad))
        try:
            r = open_trace(p)
            got = (r.run_config, r.scenario_json, list(r.events()), r.summary)
        except InputError as err:
            assert "\n" not in err.one_line()
            errors += 1
            continue
        if r.complete:
            assert got == (good.run_config, good.scenario_json, events, good.summary), pos
        else:  # a flip in the footer magic reads as truncation, still the right data
            assert got[2] == [e for e in events if e[1] <= r.truncated_after]
    assert errors > 40


def test_R1213_run_config_crc_catches_a_changed_digit(trace, tmp_path):
    """Negative control for the metadata CRC: the flipped text would otherwise decode to other data."""
    path, _, _, _ = trace
    data = open(path, "rb").read()
    i = data.index(b'"seed":3')
    bad = data[:i + 7] + b"4" + data[i + 8:]
    p = _write(tmp_path, "seed.mcap", bad)
    assert "CRC mismatch in the run configuration" in _one_line_error(p)
    with open(p, "rb") as fh:  # the official reader (no metadata CRC in MCAP) would read seed 4
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert json.loads(meta["ostlab.run"]["run_config"])["seed"] == 4


def test_R1211_absurd_record_length_is_refused_not_allocated(trace, tmp_path):
    path, _, summary, _ = trace
    data = bytearray(open(path, "rb").read())
    off = summary.chunk_indexes[1].chunk_start_offset
    data[off + 1:off + 9] = struct.pack("<Q", 2**62)
    msg = _one_line_error(_write(tmp_path, "len.mcap", bytes(data)))
    assert "more than the limit" in msg


def _bomb_file(tmp_path, name, payload: bytes, declared: int, content_size: bool = True) -> str:
    """A trace whose one chunk decompresses to ``payload`` but declares ``declared`` bytes."""
    p = _craft(tmp_path, name)
    data = bytearray(open(p, "rb").read())
    with open(p, "rb") as fh:
        c = make_reader(fh).get_summary().chunk_indexes[0]
    f = _chunk_at(data, c.chunk_start_offset)
    comp = zstandard.ZstdCompressor(write_content_size=content_size).compress(payload)
    head = bytes(data[c.chunk_start_offset:f["data_len"]])
    head = bytearray(head)
    rel = f["uncompressed_size"] - c.chunk_start_offset
    head[rel:rel + 8] = struct.pack("<Q", declared)
    head[rel + 8:rel + 12] = struct.pack("<I", zlib.crc32(payload))
    record_body = bytes(head[9:]) + struct.pack("<Q", len(comp)) + comp
    new = bytes(data[:c.chunk_start_offset]) + bytes([0x06]) + struct.pack("<Q", len(record_body)) + record_body
    return _write(tmp_path, name, new)  # no footer: read linearly as a truncated file


def test_R1211_decompression_bombs_are_refused(tmp_path):
    zeros = b"\0" * 8_000_000
    msg = _one_line_error(_bomb_file(tmp_path, "b1.mcap", zeros, declared=MAX_CHUNK_BYTES * 64))
    assert "more than the limit" in msg and "decompression bomb" in msg
    msg = _one_line_error(_bomb_file(tmp_path, "b2.mcap", zeros, declared=1000))
    assert "zstd frame of 8000000 bytes but declares 1000" in msg
    msg = _one_line_error(_bomb_file(tmp_path, "b3.mcap", zeros, declared=1000, content_size=False))
    assert "decompresses to 1001 bytes, not the declared 1000" in msg


def test_R1213_a_chunk_ending_inside_a_record_header_is_corrupt(tmp_path):
    """A chunk whose records are whole but for 5 trailing bytes (less than a record header, after the first
    records) is refused as corrupt, naming the cut header; the whole records alone read (negative control:
    a prefix with no complete step, R1212)."""
    p = _craft(tmp_path, "cut.mcap")
    data = open(p, "rb").read()
    with open(p, "rb") as fh:
        c = make_reader(fh).get_summary().chunk_indexes[0]
    f = _chunk_at(data, c.chunk_start_offset)
    (size,) = struct.unpack_from("<Q", data, f["data_len"])
    records = zstandard.ZstdDecompressor().decompress(data[f["data"]:f["data"] + size])
    cut = records + b"\x05\x00\x00\x00\x00"
    msg = _one_line_error(_bomb_file(tmp_path, "cut-header.mcap", cut, declared=len(cut)))
    assert "ends inside a record header" in msg
    whole = open_trace(_bomb_file(tmp_path, "whole.mcap", records, declared=len(records)))
    assert list(whole.events()) == [] and whole.summary is None  # read, as a prefix (no footer) without a step


def test_R1212_truncated_inside_the_header_or_preamble(trace, tmp_path):
    path, _, summary, _ = trace
    data = open(path, "rb").read()
    assert "truncated" in _one_line_error(_write(tmp_path, "h.mcap", data[:12]))
    assert "truncated before the run configuration" in _one_line_error(_write(tmp_path, "p.mcap", data[:60]))
    assert data[:8] == MAGIC
