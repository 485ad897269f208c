"""A misbehaving implementation under test: correct (ostlab's own server) except on one request.

Usage: ``python hostile.py MODE``.  It misbehaves on the second ``schedule`` request of each
process (so, in a three-vector suite, vector 2 fails and the restarted process passes vector 3),
except for the modes that misbehave at init or at shutdown.
"""

import json
import os
import subprocess
import sys
import time

from ostlab.harness.serve import Server

MODE = sys.argv[1]


def out(text):
    sys.stdout.write(text)
    sys.stdout.flush()


def valid_scenario(data):
    from ostlab.spec.errors import InputError
    from ostlab.spec.scenario import parse_scenario

    try:
        parse_scenario(data)
    except InputError:
        return False
    return True


def zstd_raw_blocks(data):
    """A zstd frame holding ``data`` in raw (stored) blocks of at most 128 KiB, with its content size
    (RFC 8878: single segment, 8-byte frame content size, no checksum)."""
    import struct

    out = [b"\x28\xb5\x2f\xfd", bytes([0xE0]), struct.pack("<Q", len(data))]
    pieces = [data[i:i + (128 << 10)] for i in range(0, len(data), 128 << 10)] or [b""]
    for k, piece in enumerate(pieces):
        header = (len(piece) << 3) | (1 if k == len(pieces) - 1 else 0)  # block type 0: raw
        out.append(struct.pack("<I", header)[:3] + piece)
    return b"".join(out)


def rewrite(src, dst, *, raw_zstd=False, topics=None):
    """Copy the MCAP file ``src`` record for record into ``dst`` through the ``mcap`` package's public API,
    as an outside writer would write it: uncompressed 4 KiB chunks, or (``raw_zstd``) zstd frames of raw
    blocks; ``topics`` registers the channels in that order instead."""
    import mcap.writer
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    class RawZstd:
        compress = staticmethod(zstd_raw_blocks)

    with open(src, "rb") as fh:
        records = list(StreamReader(fh).records)
    if topics is not None:
        rank = {t: k for k, t in enumerate(topics)}
        schema_of = {r.id: r for r in records if isinstance(r, Schema)}
        chans = sorted((r for r in records if isinstance(r, Channel)), key=lambda c: rank.get(c.topic, len(rank)))
        head = [r for r in records if not isinstance(r, (Schema, Channel, Message))][:3]
        records = head + [x for c in chans for x in (schema_of[c.schema_id], c)] + \
            [r for r in records if isinstance(r, Message)] + [r for r in records[3:] if isinstance(r, Metadata)]
    if raw_zstd:
        saved, mcap.writer.zstandard = mcap.writer.zstandard, RawZstd
    with open(dst, "wb") as out:
        w = Writer(out, chunk_size=4096, compression=CompressionType.ZSTD if raw_zstd else CompressionType.NONE)
        schemas, channels = {}, {}
        for r in records:
            if isinstance(r, Header):
                w.start(profile=r.profile, library=r.library)
            elif isinstance(r, Metadata) and r.name not in ("ostlab.summary",):
                w.add_metadata(r.name, dict(r.metadata))
            elif isinstance(r, Attachment):
                w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
            elif isinstance(r, Schema) and r.id not in schemas:
                schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel) and r.id not in channels:
                channels[r.id] = w.register_channel(r.topic, r.message_encoding, schemas[r.schema_id],
                                                    dict(r.metadata))
            elif isinstance(r, Message):
                w.add_message(channels[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)
            elif isinstance(r, Metadata):
                summary = dict(r.metadata)
        w.add_metadata("ostlab.summary", summary)
        w.finish()
    if raw_zstd:
        mcap.writer.zstandard = saved


def run_badly(req):
    """Run-level misbehaviour: the trace file is missing, truncated, corrupt, differently keyed or wrong."""
    from ostlab.harness.run_level import write_reference_trace
    from ostlab.recording import record_run
    from ostlab.refimpl.engine import RunOptions
    from ostlab.runner import RunRequest
    from ostlab.spec.scenario import parse_scenario
    from ostlab.traces import TraceWriter
    from ostlab.recording import build_run_config
    from ostlab.spec.scenario import scenario_to_json
    from ostlab.runner import execute_run

    path = req["trace"]
    ok = {"in_reply_to": req["id"], "type": "run_ok", "trace": path}
    if MODE == "trace_missing":
        return ok
    if MODE == "trace_corrupt":
        with open(path, "wb") as fh:
            fh.write(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
        return ok
    if MODE == "trace_truncated":
        write_reference_trace(req["scenario"], req["options"], path)
        with open(path, "rb") as fh:
            data = fh.read()
        with open(path, "wb") as fh:
            fh.write(data[: len(data) // 2])
        return ok
    if MODE == "trace_other_keyframes":
        write_reference_trace(req["scenario"], {**req["options"], "keyframe_interval": 7}, path)
        return ok
    if MODE == "trace_from_file":  # the trace named by HOSTILE_TRACE, whatever was asked
        import shutil

        shutil.copyfile(os.environ["HOSTILE_TRACE"], path)
        return ok
    if MODE == "trace_extra_field":  # a private field in every keyframe agent: not exact, but breaks no rule
        request = RunRequest(parse_scenario(req["scenario"]), RunOptions(keyframe_interval=req["options"]["keyframe_interval"]))

        class Extra:
            def __init__(self, inner):
                self.inner = inner

            def emit(self, topic, step, record):
                if topic == "keyframe":
                    record = dict(record, agents=[dict(a, battery=100) for a in record["agents"]])
                self.inner.emit(topic, step, record)

        with TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                         keyframe_interval=request.options.keyframe_interval) as writer:
            execute_run(request, Extra(writer))
        return ok
    if MODE in ("trace_uncompressed", "trace_zstd_raw_blocks", "trace_r1101_old_order"):
        # the reference's records in uncompressed chunks or zstd frames of raw blocks (R1838), or with the
        # channels registered in the order R1101 used to list (fault before summary)
        tmp = path + ".ref"
        write_reference_trace(req["scenario"], req["options"], tmp)
        old_order = ("keyframe", "message_delivered", "fsa", "object", "message_sent", "decision", "schedule", "fault",
                     "summary")
        rewrite(tmp, path, raw_zstd=MODE == "trace_zstd_raw_blocks",
                topics=old_order if MODE == "trace_r1101_old_order" else None)
        os.unlink(tmp)
        return ok
    if MODE == "trace_bad_transition":
        request = RunRequest(parse_scenario(req["scenario"]), RunOptions(keyframe_interval=req["options"]["keyframe_interval"]))

        class Skip:
            """Records HELPING --reach--> MOVING: the agent skips WAITING in its trace."""

            def __init__(self, inner):
                self.inner = inner
                self.done = False

            def emit(self, topic, step, record):
                if (topic == "fsa" and not self.done and record["module"] == "motion"
                        and record["event"] == "reach"):
                    record = dict(record, to="MOVING")
                    self.done = True
                self.inner.emit(topic, step, record)

        with TraceWriter(path, run_config=build_run_config(request), scenario_json=scenario_to_json(request.scenario),
                         keyframe_interval=request.options.keyframe_interval) as writer:
            execute_run(request, Skip(writer))
        return ok
    raise SystemExit(f"unknown mode {MODE}")


def main():
    server = Server()
    schedules = 0
    if MODE == "leftover":
        # A helper process in our group that outlives us (never waited for, never killed).
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
    for line in sys.stdin:
        req = json.loads(line)
        if req["type"] == "init" and MODE == "init_crash":
            sys.stderr.write("hostile: cannot initialise the flux capacitor\n")
            sys.exit(7)
        if req["type"] == "init" and MODE == "wrong_protocol":
            out(json.dumps({"in_reply_to": req["id"], "type": "init_ok", "protocol": "ostlab-conform/99",
                            "implementation": {"name": "hostile", "version": "0"}, "levels": ["schedule"],
                            "features": []}) + "\n")
            continue
        if req["type"] == "run" and MODE.startswith("trace_") and valid_scenario(req["scenario"]) \
                and (req["options"]["protocol"] == "ccp" or MODE == "trace_from_file"):
            out(json.dumps(run_badly(req)) + "\n")
            continue
        if req["type"] == "schedule":
            schedules += 1
            if schedules == 2:
                if MODE == "hang":
                    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])
                    with open(os.environ["HOSTILE_PIDFILE"], "w") as fh:
                        fh.write(f"{os.getpid()} {child.pid}\n")
                    time.sleep(300)
                if MODE == "crash":
                    sys.stderr.write("hostile: about to fail\nhostile: segmentation fault (simulated)\n")
                    sys.stderr.flush()
                    os._exit(139)
                if MODE == "garbage":
                    out("Computing schedule... done!\n")
                    continue
                if MODE == "wrong_id":
                    reply = server.handle(req)
                    reply["in_reply_to"] = req["id"] + 5
                    out(json.dumps(reply) + "\n")
                    continue
                if MODE == "wrong_type":
                    out(json.dumps({"in_reply_to": req["id"], "type": "agent_end_ok"}) + "\n")
                    continue
                if MODE == "schema":
                    reply = server.handle(req)
                    reply["makespan"] = "forty-two"
                    out(json.dumps(reply) + "\n")
                    continue
                if MODE == "wrong_schedule":  # well-formed, wrong content (R1807, R1862)
                    reply = server.handle(req)
                    reply["schedule"][0]["start"] += 1
                    out(json.dumps(reply) + "\n")
                    continue
                if MODE == "huge":
                    chunk = "x" * (1 << 20)
                    for _ in range(6):
                        out(chunk)
                    out("\n")
                    continue
        reply = server.handle(req)
        out(json.dumps(reply) + "\n")
        if req["type"] == "shutdown":
            return


main()
