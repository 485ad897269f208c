"""Versions: SPEC_VERSION, the format tags and spec/CHANGES.md (SPEC.md chapter 24, R2401-R2411;
CONFORMANCE.md R1845)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from ostlab.harness import get_default_corpus_dir, load_corpus
from ostlab.harness.report import format_table
from ostlab.harness.runner import SuiteReport
from ostlab.spec import SPEC_VERSION
from ostlab.spec.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "spec" / name for name in ("SPEC.md", "TRACE.md", "CONFORMANCE.md")]
RULE = re.compile(r"^\*\*(R\d{3,4})\*\*", re.M)
ID = re.compile(r"R(\d{3,4})(?:-R(\d{3,4}))?")


def get_document_rules() -> set[str]:
    """Every rule id the three documents define."""
    return {m.group(1) for p in DOCS for m in RULE.finditer(p.read_text(encoding="utf-8"))}


def parse_changes(text: str) -> list[tuple[str, dict[str, set[str]]]]:
    """R2410: spec/CHANGES.md as [(version, {added, changed, removed: rule ids})], newest first.

    A list line ``- R701 ...: text`` belongs to the latest heading if it names Added, Changed or Removed
    (a ``####`` heading); ``- added R701 ...`` names its kind itself; lines under other headings (the pending
    reports of other branches) do not count.  Ids before the first ``:`` or `` (`` count, and
    ``R1-R5`` spans every id between.

    >>> parse_changes("## 2.0.0\\n#### Added\\n- R701-R703 (SPEC.md)\\n- changed R301 (x): y\\n#### Pending\\n- R401 added: z\\n")
    [('2.0.0', {'added': {'R701', 'R702', 'R703'}, 'changed': {'R301'}, 'removed': set()})]
    """
    out: list[tuple[str, dict[str, set[str]]]] = []
    kind = None
    for line in text.splitlines():
        head = re.match(r"^## (\d+\.\d+\.\d+)\b", line)
        if head:
            out.append((head.group(1), {"added": set(), "changed": set(), "removed": set()}))
            kind = None
            continue
        if line.startswith("#"):  # a heading names its lines' kind, or none (their lines then name it or do not count)
            named = [k for k in ("added", "changed", "removed") if re.search(rf"\b{k}\b", line.lower())]
            kind = named[0] if len(named) == 1 and line.startswith("#### ") else None
            continue
        if not line.startswith("- ") or not out:
            continue
        body = line[2:]
        own = re.match(r"(added|changed|removed) ", body)
        k = own.group(1) if own else kind
        ids_part = re.split(r":| \(", body[own.end():] if own else body, maxsplit=1)[0]
        ids = set()
        for m in ID.finditer(ids_part):
            lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
            width = 3 if len(m.group(1)) == 3 else 4
            ids |= {f"R{n:0{width}d}" if n < 1000 else f"R{n}" for n in range(lo, hi + 1)}
        if ids and k is not None:
            out[-1][1][k] |= ids
    return out


CHANGES = ROOT / "spec" / "CHANGES.md"


def test_spec_version_is_stated_once_everywhere_R2401():
    assert re.fullmatch(r"\d+\.\d+\.\d+", SPEC_VERSION)
    title = DOCS[0].read_text(encoding="utf-8").splitlines()[0]
    assert title == f"# ostlab specification (SPEC_VERSION {SPEC_VERSION})"
    assert parse_changes(CHANGES.read_text(encoding="utf-8"))[0][0] == SPEC_VERSION
    manifest = json.loads((get_default_corpus_dir() / "MANIFEST.json").read_text())
    assert manifest["spec_version"] == SPEC_VERSION  # R1845: the corpus is built for this version


def test_changes_account_for_every_rule_R2410_R2411():
    """The documents' rules are exactly 1.0.0's plus every later addition minus every removal."""
    sections = parse_changes(CHANGES.read_text(encoding="utf-8"))
    assert [v for v, _ in sections][-1] == "1.0.0"
    have: set[str] = set()
    for version, kinds in reversed(sections):
        assert not kinds["removed"] & kinds["added"], version
        have = (have | kinds["added"]) - kinds["removed"]
    rules = get_document_rules()
    assert not sorted(rules - have), f"rules not in spec/CHANGES.md: {sorted(rules - have)}"
    assert not sorted(have - rules), f"rules spec/CHANGES.md lists that the documents lack: {sorted(have - rules)}"
    changed = set().union(*(k["changed"] for _, k in sections))
    assert changed <= rules


def test_negative_control_a_rule_missing_from_changes_is_named_R2410():
    sections = parse_changes(CHANGES.read_text(encoding="utf-8").replace("- R2411 (SPEC.md)", "- (dropped)"))
    have = set().union(*(k["added"] for _, k in sections))
    assert "R2411" in get_document_rules() - have


def _format_tags() -> dict[str, str]:
    """The tags the code writes, by the formats table's names."""
    from ostlab.experiments.paper import RESULTS_FORMAT as PAPER
    from ostlab.experiments.sensitivity import RESULTS_FORMAT as SENSITIVITY
    from ostlab.harness.vectors import CORPUS_FORMAT, VECTOR_FORMAT
    from ostlab.harness.wire import PROTOCOL
    from ostlab.mutation import MUTANTS_FORMAT
    from ostlab.spec.faults import FAULTS_FORMAT
    from ostlab.spec.scenario import SCENARIO_FORMAT
    from ostlab.traces.diff import DIFF_FORMAT
    from ostlab.traces.format import TRACE_FORMAT
    from ostlab.traces.view import VIEW_FORMAT

    return {"trace": TRACE_FORMAT, "wire protocol": PROTOCOL, "vector corpus manifest": CORPUS_FORMAT,
            "vector file": VECTOR_FORMAT, "scenario": SCENARIO_FORMAT, "fault schedule": FAULTS_FORMAT,
            "diff report": DIFF_FORMAT, "viewer data": VIEW_FORMAT, "mutants file": MUTANTS_FORMAT,
            "experiment results": f"{PAPER}, {SENSITIVITY}"}


def test_formats_table_is_the_tags_the_code_writes_R2403():
    text = DOCS[0].read_text(encoding="utf-8")
    table = text.split("<!-- table: formats -->", 1)[1].strip().split("\n\n", 1)[0].splitlines()[2:]
    rows = {cells[0]: cells[1].replace("`", "") for cells in
            ([c.strip() for c in row.strip("|").split("|")] for row in table)}
    assert rows == _format_tags()
    for tag in ", ".join(rows.values()).split(", "):
        assert re.fullmatch(r"ostlab-[a-z-]+/\d+", tag), tag


def test_a_corpus_of_another_major_version_is_refused_R1845_R2408(tmp_path):
    root = tmp_path / "c"
    shutil.copytree(get_default_corpus_dir(), root)
    manifest = json.loads((root / "MANIFEST.json").read_text())
    (root / "MANIFEST.json").write_text(json.dumps({**manifest, "spec_version": f"{SPEC_VERSION.split('.')[0]}.9.9"}))
    assert load_corpus(root).manifest["spec_version"].endswith(".9.9")  # another MINOR loads
    (root / "MANIFEST.json").write_text(json.dumps({**manifest, "spec_version": "1.0.0"}))
    with pytest.raises(InputError, match=r"built for SPEC_VERSION '1.0.0'.*another major version"):
        load_corpus(root)


def test_init_carries_the_versions_and_the_report_shows_them_R1804_R2408_R2409():
    from ostlab.harness.serve import Server

    reply = Server().handle({"id": 0, "type": "init", "protocol": "ostlab-conform/2", "spec_version": SPEC_VERSION,
                             "levels": ["schedule"]})
    assert reply["spec_version"] == SPEC_VERSION
    from ostlab.harness.wire import check_reply

    check_reply(reply, 0, "init_ok")  # the reply schema allows it
    report = SuiteReport(["impl"], implementation={"name": "x", "version": "1", "spec_version": "1.4.0"},
                         corpus_spec_version=SPEC_VERSION)
    line = format_table(report).splitlines()[1]
    assert f"checked against SPEC_VERSION {SPEC_VERSION}" in line and f"corpus built for {SPEC_VERSION}" in line
    assert "implementation targets 1.4.0 (another major version" in line
    same = SuiteReport(["impl"], implementation={"name": "x", "version": "1", "spec_version": SPEC_VERSION})
    assert "another major" not in format_table(same).splitlines()[1]  # negative control
    js = report.to_json()
    assert js["spec_version"] == SPEC_VERSION and js["implementation"]["spec_version"] == "1.4.0"


def test_a_moved_format_moves_the_major_version_R2402_R2403():
    """R2402: a format whose tag differs from 1.0.0's makes SPEC_VERSION's MAJOR larger than 1; the tags
    1.0.0 had are named in its section of spec/CHANGES.md."""
    text = CHANGES.read_text(encoding="utf-8")
    old = set(re.findall(r"`(ostlab-[a-z-]+/\d+)`", text.split("\n## 1.0.0", 1)[1]))
    assert {"ostlab-trace/1", "ostlab-conform/1", "ostlab-vectors/1", "ostlab-scenario/1"} <= old
    now = set(", ".join(_format_tags().values()).split(", "))
    moved = {t for t in old if t.rsplit("/", 1)[0] in {n.rsplit("/", 1)[0] for n in now} and t not in now}
    assert moved and int(SPEC_VERSION.split(".")[0]) > 1
    for tag in moved:  # each moved format is listed under 2.0.0's Formats with both tags
        new = next(n for n in now if n.rsplit("/", 1)[0] == tag.rsplit("/", 1)[0])
        assert f"`{tag}` -> `{new}`" in text, tag


def test_the_trace_format_does_not_change_the_events_R2404():
    """R2404: the event digest does not depend on the trace format: the committed run vectors' traces
    (recorded in this format) hold the events the reference reports, whose digest the vector holds."""
    from ostlab.harness.checks import compute_events_digest
    from ostlab.refimpl.engine import run_scenario
    from ostlab.harness.run_level import get_run_options
    from ostlab.spec.events import ListSink
    from ostlab.spec.scenario import parse_scenario
    from ostlab.traces import open_trace
    from ostlab.traces.format import TRACE_FORMAT

    corpus = load_corpus(get_default_corpus_dir())
    v = next(v for v in corpus.vectors if v.id == "run/001-two-agents")
    with open_trace(str(corpus.root / v.data["expect"]["trace"])) as reader:
        assert reader.run_config["format"] == TRACE_FORMAT
        events = list(reader.events())
    sink = ListSink()
    run_scenario(parse_scenario(v.data["request"]["scenario"]), get_run_options(v.data["request"]["options"]), sink)
    assert compute_events_digest(events) == compute_events_digest(sink.events) == v.data["expect"]["digest"]


def test_the_wire_protocol_version_is_checked_R2405():
    """R2405: ostlab-conform/2 on both sides; an init of another version is refused (R1801)."""
    from ostlab.harness.serve import Server
    from ostlab.harness.wire import PROTOCOL

    assert PROTOCOL == "ostlab-conform/2"
    refused = Server().handle({"id": 0, "type": "init", "protocol": "ostlab-conform/1", "levels": ["schedule"]})
    assert refused["type"] == "error" and "ostlab-conform/2" in refused["message"]


def test_agent_vectors_carry_the_all_reference_digest_R1846_R2406():
    """R1846, R2406: every positive agent vector's expect.digest is the digest of its all-reference run."""
    from ostlab.harness.checks import compute_events_digest
    from ostlab.harness.run_level import get_run_options
    from ostlab.refimpl.engine import run_scenario
    from ostlab.spec.events import ListSink
    from ostlab.spec.scenario import parse_scenario

    corpus = load_corpus(get_default_corpus_dir())
    agent = [v for v in corpus.vectors if v.level == "agent" and v.kind == "positive"]
    assert agent and all(isinstance(v.data["expect"].get("digest"), str) for v in agent)
    for v in agent[::7]:
        sink = ListSink()
        options = get_run_options({"protocol": v.data["protocol"], "keyframe_interval": 100,
                                   "protocol_options": v.data.get("protocol_options") or {}})
        run_scenario(parse_scenario(v.data["scenario"]), options, sink)
        assert compute_events_digest(sink.events) == v.data["expect"]["digest"], v.id


def test_an_optional_scenario_field_at_its_default_keeps_the_format_R2407():
    """R2407: ``moves``, ``start`` and ``sweep`` were added under ostlab-scenario/1: written at their defaults
    they mean what their absence means (the same canonical scenario); another value means something else."""
    from ostlab.spec.scenario import SCENARIO_FORMAT, parse_scenario, scenario_to_json

    base = {"format": SCENARIO_FORMAT, "agents": 2, "area": {"width": 6, "height": 4},
            "objects": [{"location": [1, 1], "destination": [4, 2], "agents_needed": 1}]}
    same = dict(base, moves=8, start="base", sweep="long")
    assert scenario_to_json(parse_scenario(base)) == scenario_to_json(parse_scenario(same))
    assert scenario_to_json(parse_scenario(dict(base, moves=4))) != scenario_to_json(parse_scenario(base))
