"""The vector corpus: rebuilt byte for byte, integrity-checked, documented (CONFORMANCE.md R1840-R1843)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from ostlab.harness import build_corpus, get_default_corpus_dir, load_corpus, write_corpus
from ostlab.harness.vectors import CORPUS_FORMAT, VECTOR_FORMAT, dump_vector_json
from ostlab.spec.coordination import parse_problem
from ostlab.spec.errors import InputError
from ostlab.spec.scenario import parse_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_rebuilding_gives_exactly_the_committed_corpus_R1842():
    committed = ROOT / "vectors"
    built = build_corpus()
    on_disk = {p.relative_to(committed).as_posix(): p.read_bytes() for p in sorted(committed.rglob("*")) if p.is_file()}
    assert sorted(on_disk) == sorted(built), "files differ: run `ostlab vectors build`"
    changed = [name for name in built if built[name] != on_disk[name]]
    assert not changed, f"stale vectors (run `ostlab vectors build`): {changed[:5]}"


def test_corpus_is_small_and_canonical_R1841():
    files = build_corpus()
    assert sum(map(len, files.values())) < 8_000_000  # a few MB (the Foxglove channels, R1260, double a trace): coverage decides the size (R1873)
    for name, data in files.items():
        if name.endswith(".json"):
            assert dump_vector_json(json.loads(data)) == data, name
        else:
            assert name.endswith(".mcap") and data.startswith(b"\x89MCAP0\r\n"), name
    manifest = json.loads(files["MANIFEST.json"])
    assert manifest["format"] == CORPUS_FORMAT and manifest["protocol"] == "ostlab-conform/2"
    for entry in manifest["vectors"]:
        body = json.loads(files[entry["file"]])
        assert body["format"] == VECTOR_FORMAT and body["id"] + ".json" == entry["file"]
        assert (body["level"], body["kind"]) == (entry["level"], entry["kind"])


def test_vectors_are_valid_inputs_and_negatives_are_invalid_R1812():
    """Positive vectors hold problems R711 accepts; every negative schedule problem R711 rejects."""
    corpus = load_corpus(get_default_corpus_dir())
    seen = {"positive": 0, "negative": 0}
    for v in corpus.vectors:
        if v.level == "schedule":
            seen[v.kind] += 1
            if v.kind == "positive":
                parse_problem(v.data["request"]["problem"])
            else:
                with pytest.raises(InputError):
                    parse_problem(v.data["request"]["problem"])
        elif v.level == "agent" and v.kind == "positive":
            parse_scenario(v.data["scenario"])
    assert seen["positive"] >= 15 and seen["negative"] >= 10


def test_hand_made_tie_vectors_match_hand_computed_schedules_R704_R705():
    """Expected results worked out by hand from R703-R705, not copied from the reference."""
    corpus = {v.id: v for v in load_corpus(get_default_corpus_dir()).vectors}
    # One agent at (0,0): C = 3 to (3,0), finish 3 + 5.
    assert corpus["schedule/001-single-object"].data["expect"]["schedule"] == [
        {"object": 0, "agents": [0], "start": 3, "finish": 8}]
    # Three agents 5 cells from a 2-agent object: the lowest ids 0 and 1, start M = 5, finish 5 + 4.
    assert corpus["schedule/004-assigned-tie-lowest-agent-ids"].data["expect"]["schedule"] == [
        {"object": 0, "agents": [0, 1], "start": 5, "finish": 9}]
    # Equal M = 2 for objects 0 and 1: object 0 first; both finish at 2 + 6.
    assert [e["object"] for e in corpus["schedule/003-opt-tie-lowest-id"].data["expect"]["schedule"]] == [0, 1]
    # No objects: makespan = max CA_j = 7.
    assert corpus["schedule/008-no-objects"].data["expect"] == {"reply": "schedule_ok", "schedule": [], "makespan": 7}


def _copy(tmp_path) -> Path:
    dst = tmp_path / "corpus"
    shutil.copytree(get_default_corpus_dir(), dst)
    return dst


def test_edited_vector_is_refused_R1843(tmp_path):
    root = _copy(tmp_path)
    target = root / "schedule" / "001-single-object.json"
    target.write_bytes(target.read_bytes().replace(b'"finish":8', b'"finish":9'))
    with pytest.raises(InputError, match="digest differs from MANIFEST.json"):
        load_corpus(root)


def test_missing_vector_and_bad_manifest_are_refused_R1840_R1843(tmp_path):
    root = _copy(tmp_path)
    (root / "schedule" / "002-selection-tie-lowest-id.json").unlink()
    with pytest.raises(InputError, match="listed vector missing"):
        load_corpus(root)
    manifest = json.loads((root / "MANIFEST.json").read_text())
    (root / "MANIFEST.json").write_text(json.dumps({**manifest, "format": "ostlab-vectors/9"}))
    with pytest.raises(InputError, match="this ostlab reads ostlab-vectors/2"):
        load_corpus(root)
    with pytest.raises(InputError, match="cannot read the corpus manifest"):
        load_corpus(tmp_path / "nowhere")


def test_unlisted_file_is_not_consumed_R1831(tmp_path):
    root = _copy(tmp_path)
    (root / "schedule" / "999-stray.json").write_text("{}\n")
    assert load_corpus(root).unlisted == ("schedule/999-stray.json",)


def test_write_corpus_removes_only_stale_listed_vectors_R1844(tmp_path):
    ids = _ids()[:3]
    write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids))
    mine = tmp_path / "schedule" / "my-notes.json"  # the user's files, never listed by a manifest
    mine.write_text("{}")
    (tmp_path / "scenario.json").write_text('{"agents": 2}')
    report = write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids[:1]))
    remaining = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.json"))
    assert remaining == sorted(["MANIFEST.json", ids[0] + ".json", "schedule/my-notes.json", "scenario.json"])
    assert sorted(report.removed) == sorted(str(tmp_path / (i + ".json")) for i in ids[1:])
    assert mine.read_text() == "{}"
    with pytest.raises(ValueError, match="no such vectors"):
        build_corpus(ids=["schedule/nope"])


def _ids() -> list[str]:
    return [v.id for v in load_corpus(get_default_corpus_dir()).vectors if v.level == "schedule"
            and v.kind == "positive"]


def test_write_corpus_keeps_an_edited_stale_vector_R1844(tmp_path):
    ids = _ids()[:2]
    write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids))
    edited = tmp_path / (ids[1] + ".json")
    edited.write_text(edited.read_text() + " ")
    report = write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids[:1]))
    assert edited.exists() and report.kept == (str(edited),) and not report.removed


def test_write_corpus_refuses_a_foreign_file_in_the_way_R2201_R2202(tmp_path):
    ids = _ids()[:1]
    target = tmp_path / (ids[0] + ".json")
    target.parent.mkdir(parents=True)
    target.write_text("my own file")
    with pytest.raises(InputError, match="not written by ostlab.*--force"):
        write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids))
    assert target.read_text() == "my own file" and not (tmp_path / "MANIFEST.json").exists()
    write_corpus(tmp_path, build_corpus(levels=("schedule",), ids=ids), force=True)
    assert target.read_text() != "my own file"


def test_a_forged_manifest_deletes_nothing_R1844_R2227(tmp_path, cli):
    """Issue 21's reproduction: a MANIFEST.json the folder supplies lists a symlink to a file outside
    it, with that file's digest; the build refuses the manifest it did not write, and with --force it
    still neither follows the link nor deletes the file."""
    import hashlib

    outside = tmp_path / "outside"
    outside.mkdir()
    precious = outside / "p.txt"
    precious.write_text("precious\n")
    v = tmp_path / "v"
    v.mkdir()
    (v / "x.json").symlink_to("../outside/p.txt")
    (v / "MANIFEST.json").write_text(json.dumps({
        "format": "ostlab-vectors/2", "protocol": "ostlab-conform/2", "spec_version": "2.0.0", "invalid": [],
        "vectors": [{"file": "x.json", "sha256": hashlib.sha256(precious.read_bytes()).hexdigest()}]}))
    r = cli("vectors", "build", "--out", str(v))
    assert r.returncode == 2 and "MANIFEST.json" in r.stderr and "--force" in r.stderr, r.stderr
    assert precious.read_text() == "precious\n" and (v / "x.json").is_symlink()
    r = cli("vectors", "build", "--out", str(v), "--force")
    assert r.returncode == 0, r.stderr
    assert precious.read_text() == "precious\n" and (v / "x.json").is_symlink()
    assert "removed" not in r.stdout


def test_vectors_build_cli_never_deletes_user_files_R1844(tmp_path, cli):
    (tmp_path / "scenario.json").write_text('{"agents": 2}')
    (tmp_path / "trace.mcap").write_bytes(b"\x89MCAP0\r\n")
    r = cli("vectors", "build", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "scenario.json").read_text() == '{"agents": 2}'
    assert (tmp_path / "trace.mcap").read_bytes() == b"\x89MCAP0\r\n"
    again = cli("vectors", "build", "--out", str(tmp_path))  # its own corpus: rebuilt without --force
    assert again.returncode == 0, again.stderr


def test_spec_documents_every_vector_field_R1841():
    text = (ROOT / "spec" / "CONFORMANCE.md").read_text(encoding="utf-8")
    corpus = load_corpus(get_default_corpus_dir())
    fields = set()
    for v in corpus.vectors:
        fields |= set(v.data)
    missing = sorted(f for f in fields if f"`{f}`" not in text)
    assert not missing, f"vector fields CONFORMANCE.md does not document: {missing}"
