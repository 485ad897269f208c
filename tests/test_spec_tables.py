"""SPEC.md's tables are the one source of every protocol's machines (R615-R619, R1351, R1430).

The parse of SPEC.md must equal, field for field, the tables the engines ran before the tables
moved into SPEC.md (``tests/data/machines-frozen.json``, dumped from the hand-written
``spec/machines.py`` of that commit): markdown and data cannot differ, because the data is the
markdown's parse, and the parse cannot drift, because this test pins it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.spec.events import ListSink
from ostlab.spec.machines import (
    PROTOCOLS,
    RecordPattern,
    SpecTableError,
    compute_protocols,
    compute_protocols_json,
    get_protocol,
    get_protocols,
    get_spec_tables,
    is_records_match,
    parse_spec_tables,
)
from ostlab.spec.scenario import generate_scenario
from ostlab.spec.world import Area

FROZEN = Path(__file__).parent / "data" / "machines-frozen.json"


def _protocols_json(protocols):
    return compute_protocols_json(protocols)


def test_R615_parse_of_spec_equals_the_frozen_tables():
    from importlib import resources

    fresh = parse_spec_tables(resources.files("ostlab.spec").joinpath("SPEC.md").read_text(encoding="utf-8"))
    assert _protocols_json(compute_protocols(fresh)) == json.loads(FROZEN.read_text())
    assert _protocols_json(get_protocols()) == json.loads(FROZEN.read_text())


def test_R615_the_table_cache_returns_the_parse_and_survives_damage(tmp_path, monkeypatch):
    from importlib import resources

    from ostlab.spec import machines

    monkeypatch.setenv("OSTLAB_CACHE_DIR", str(tmp_path))
    fresh = parse_spec_tables(resources.files("ostlab.spec").joinpath("SPEC.md").read_text(encoding="utf-8"))
    assert machines.get_spec_tables.__wrapped__() == fresh  # parses and writes the cache
    (cache,) = tmp_path.glob("spec-tables-*.json")
    assert machines.get_spec_tables.__wrapped__() == fresh  # read from the cache
    cache.write_text('{"format": "ostlab-spec-tables/1", "key": "x"')  # damaged: parsed again, rewritten
    assert machines.get_spec_tables.__wrapped__() == fresh
    assert json.loads(cache.read_text())["format"] == "ostlab-spec-tables/1"
    monkeypatch.setenv("OSTLAB_CACHE_DIR", str(tmp_path / "file-not-dir"))
    (tmp_path / "file-not-dir").write_text("")
    assert machines.get_spec_tables.__wrapped__() == fresh  # an unwritable cache only costs a parse


def test_R615_negative_control_a_changed_cell_is_seen():
    tables = dict(get_spec_tables())
    t = tables["ccp motion rows"]
    rows = list(t.rows)
    rows[0] = (rows[0][0], rows[0][1], rows[0][2], rows[0][3], "DECISION") + rows[0][5:]  # SWEEPING -> DECISION
    tables[t.name] = type(t)(t.name, t.columns, tuple(rows), t.line)
    assert _protocols_json(compute_protocols(tables)) != json.loads(FROZEN.read_text())


def test_R615_parse_is_lazy_and_cached(tmp_path):
    import os

    code = ("import sys, ostlab.spec.machines as m, ostlab.refimpl.engine; print('markdown_it' in sys.modules); "
            "m.get_protocol('ccp'); print('markdown_it' in sys.modules)")
    env = {**os.environ, "OSTLAB_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
            .stdout.split() for _ in range(2)]
    assert runs == [["False", "True"], ["False", "False"]]  # parsed once; the next process reads the cache
    assert get_protocols() is get_protocols() and PROTOCOLS["ccp"] is get_protocol("ccp")


def test_R615_spec_is_read_as_package_data():
    from importlib import resources

    text = resources.files("ostlab.spec").joinpath("SPEC.md").read_text(encoding="utf-8")
    assert set(parse_spec_tables(text)) == set(get_spec_tables())


def _doc(*tables: str) -> str:
    return "# t\n\nSome prose.\n\n" + "\n\n".join(tables) + "\n"


BASE = (
    "<!-- table: protocols -->\n| protocol | base | modules |\n|---|---|---|\n| `p` | | `m` |\n| `q` | `p` | `m` |",
    "<!-- table: p global states -->\n| state | role |\n|---|---|\n| `A` | initial |\n| `B` | final |",
    "<!-- table: p global rows -->\n| source | event | guard | action | target |\n|---|---|---|---|---|\n"
    "| `A` | `go` | | | `B` |",
    "<!-- table: p m states -->\n| state | role | activity |\n|---|---|---|\n| `A` | initial | `walk` |\n"
    "| `B` | final | |",
    "<!-- table: p m rows -->\n| source | event | guard | action | target | realizes | records |\n"
    "|---|---|---|---|---|---|---|\n| `A` | `e1` | `g` | `a` | `A` | | `object` found + |\n"
    "| `A` | `go` | | | `B` | `go` | |",
    "<!-- table: p projection -->\n| search | comm | motion | state |\n|---|---|---|---|\n| | | `B` | `B` |\n"
    "| | | | `A` |",
)


def test_R616_columns_states_roles_activities_and_blank_cells():
    p = compute_protocols(parse_spec_tables(_doc(*BASE)))["p"]
    m = p.module("m")
    assert (m.states, m.initial, m.final, m.activities) == (("A", "B"), "A", ("B",), (("A", "walk"),))
    assert m.transitions[0].guard == "g" and m.transitions[1].guard is None and m.transitions[1].realizes == "go"
    assert m.transitions[0].records == (RecordPattern("object", ("found",), "+"),)
    assert p.projection[1].motion is None and p.global_machine.name == "p"


@pytest.mark.parametrize("bad, message", [
    (BASE[3].replace("| `B` | final |", "| `B` | last |"), "bad state or role"),
    (BASE[4].replace("| records |", "| recs |"), "unknown columns"),
    (BASE[4].replace("| `A` | `go` |", "| `C` | `go` |"), "not in its states table"),
    (BASE[4].replace("`object` found +", "object found!"), "records item"),
    (BASE[0] + "\n\n<!-- table: p extra rows -->\n| a |\n|---|\n| b |", "tables no protocol reads"),
    (BASE[0].replace("| `q` | `p` |", "| `q` | `r` |"), "is not listed before it"),
    (BASE[0] + "\n\n<!-- table: p projection -->\nno table here", "not followed by a table"),
    (BASE[0] + "\n\n<!-- table: Bad_Name -->\n| a |\n|---|\n| b |", "malformed table marker"),
    # a row with any one of source, event and target blank (each alone: the others present)
    (BASE[4].replace("| `A` | `go` | | | `B` | `go` |", "| | `go` | | | `B` | `go` |"), "needs a source, an event"),
    (BASE[4].replace("| `A` | `go` | | | `B` | `go` |", "| `A` | | | | `B` | `go` |"), "needs a source, an event"),
    (BASE[4].replace("| `A` | `go` | | | `B` | `go` |", "| `A` | `go` | | | | `go` |"), "needs a source, an event"),
])
def test_R615_R616_malformed_tables_are_spec_errors(bad, message):
    parts = [bad if b.split("\n")[0] == bad.split("\n")[0] else b for b in BASE]
    if bad.split("\n")[0] not in {b.split("\n")[0] for b in BASE}:
        parts.append(bad)
    with pytest.raises(SpecTableError, match=message):
        compute_protocols(parse_spec_tables(_doc(*parts)))


def test_R615_a_table_defined_twice_is_an_error():
    with pytest.raises(SpecTableError, match="defined twice"):
        parse_spec_tables(_doc(*BASE, BASE[5]))


CHANGES = ("<!-- table: q m changes -->\n| change | at | source | event | guard | action | target | realizes |\n"
           "|---|---|---|---|---|---|---|---|\n")


@pytest.mark.parametrize("rows, want", [
    ("| remove | `A e1` | | | | | | |", [("A", "go")]),
    ("| replace | `A e1` | `A` | `e2` | | | `A` | |", [("A", "e2"), ("A", "go")]),
    ("| insert | `A go` | `A` | `e3` | | | `B` | |", [("A", "e1"), ("A", "e3"), ("A", "go")]),
    ("| append | | `B` | `back` | | | `A` | |", [("A", "e1"), ("A", "go"), ("B", "back")]),
    ("| insert | `A go` | `A` | `x` | | | `A` | |\n| insert | `A go` | `A` | `y` | | | `A` | |",
     [("A", "e1"), ("A", "x"), ("A", "y"), ("A", "go")]),
])
def test_R618_changes_apply_in_order_to_the_base_rows(rows, want):
    ps = compute_protocols(parse_spec_tables(_doc(*BASE, CHANGES + rows)))
    assert [(t.source, t.event) for t in ps["q"].module("m").transitions] == want
    assert ps["q"].global_machine.name == "q" and ps["q"].projection == ps["p"].projection


def test_R618_a_variant_without_changes_shares_the_base_table():
    ps = compute_protocols(parse_spec_tables(_doc(*BASE)))
    assert ps["q"].module("m") is ps["p"].module("m")
    assert PROTOCOLS["ccp-coordinator"].module("motion") is PROTOCOLS["ccp"].module("motion")


@pytest.mark.parametrize("rows, message", [
    ("| remove | `A nope` | | | | | | |", "names 0 rows"),
    ("| remove | `A e1` | `A` | | | | | |", "remove takes only"),
    ("| append | `A e1` | `A` | `z` | | | `A` | |", "append takes no"),
    ("| move | `A e1` | `A` | `z` | | | `A` | |", "is not append"),
])
def test_R618_bad_changes_are_spec_errors(rows, message):
    with pytest.raises(SpecTableError, match=message):
        compute_protocols(parse_spec_tables(_doc(*BASE, CHANGES + rows)))


def test_R618_rows_and_changes_together_are_an_error():
    rows = BASE[4].replace("p m rows", "q m rows")
    with pytest.raises(SpecTableError, match="both a rows and a changes"):
        compute_protocols(parse_spec_tables(_doc(*BASE, rows, CHANGES + "| remove | `A e1` | | | | | | |")))


# -- R617, R619: the records and realized events of a real run fit the tables -------------------------------
RUNS = [("ccp", ()), ("ccp-coordinator", ()), ("ccp-batch", (("batch_size", 1),)), ("ccp-batch", (("batch_size", 3),)),
        ("hcp", (("deadlock", "priority"),)), ("hcp", (("deadlock", "timeout"),)), ("hcp", (("deadlock", "none"),))]
SCENARIOS = [(2, 2, 0, 10, 10), (3, 6, 1, 20, 10), (4, 9, 2, 24, 16), (5, 12, 3, 30, 20)]


@pytest.fixture(scope="module")
def streams():
    out = []
    for protocol, extra in RUNS:
        for n, m, seed, w, h in SCENARIOS:
            sink = ListSink()
            run_scenario(generate_scenario(n, m, seed, area=Area(w, h)), RunOptions(protocol=protocol, extra=extra),
                         sink)
            out.append((protocol, dict(extra), sink.events))
    return out


def _row_of(protocol, rec):
    machine = protocol.module(rec["module"])
    return next(t for t in machine.transitions if (t.source, t.event, t.target) == (rec["from"], rec["event"],
                                                                                     rec["to"]))


def compute_table_violations(protocol, events) -> list[str]:
    """R617, R619: the records before each module fsa fit its row; agent records follow realizing rows only."""
    bad = []
    pending: list[tuple[str, str | None]] = []
    step = None
    previous = None  # the last module row fired, until the next record
    for topic, s, rec in events:
        if s != step:
            pending, step, previous = [], s, None
        if topic in ("keyframe", "message_delivered", "summary"):
            continue
        if topic != "fsa":
            pending.append((topic, rec.get("kind") if topic == "message_sent" else rec.get("event")))
            previous = None
            continue
        if rec["module"] == "agent":
            if previous is None or previous[1].realizes != rec["event"] or previous[0] != rec["agent"]:
                bad.append(f"step {s}: agent {rec['agent']} {rec['event']} follows no realizing row")
            previous = None
            continue
        row = _row_of(protocol, rec)
        if not is_records_match(row.records, pending):
            bad.append(f"step {s}: {rec['module']} {row.source} {row.event}: records {pending} do not fit "
                       f"{row.records}")
        pending, previous = [], (rec["agent"], row)
    return bad


def _realizing_rows_followed(protocol, events) -> list[str]:
    """R619: every fired realizing row is followed at once by its agent record."""
    bad = []
    for (t1, s1, r1), nxt in zip(events, events[1:] + [("end", None, {})]):
        if t1 == "fsa" and r1["module"] != "agent" and _row_of(protocol, r1).realizes:
            t2, _, r2 = nxt
            if not (t2 == "fsa" and r2.get("module") == "agent" and r2["event"] == _row_of(protocol, r1).realizes):
                bad.append(f"step {s1}: {r1['module']} {r1['event']} is not followed by its agent record")
    return bad


def test_R617_R619_every_run_fits_the_records_and_realizes_columns(streams):
    for name, _, events in streams:
        p = PROTOCOLS[name]
        assert compute_table_violations(p, events) == [], name
        assert _realizing_rows_followed(p, events) == [], name


def test_R617_negative_control_a_tightened_records_cell_is_caught(streams):
    from dataclasses import replace

    ccp = PROTOCOLS["ccp"]
    comm = ccp.module("comm")
    tight = tuple(replace(t, records=(RecordPattern("decision"), RecordPattern("message_sent", ("select",))))
                  if t.event == "round_closed" else t for t in comm.transitions)  # drops the '?' of the last round
    wrong = replace(ccp, modules=tuple(replace(m, transitions=tight) if m.name == "comm" else m for m in ccp.modules))
    events = next(e for n, _, e in streams if n == "ccp")
    assert any("round_closed" in v for v in compute_table_violations(wrong, events))


def test_R619_negative_control_an_agent_record_after_a_non_realizing_row_is_caught(streams):
    events = list(next(e for n, _, e in streams if n == "ccp"))
    k = next(i for i, (t, _, r) in enumerate(events) if t == "fsa" and r["module"] == "search")
    rec = events[k][2]
    events.insert(k + 1, ("fsa", events[k][1], {"step": rec["step"], "agent": rec["agent"], "module": "agent",
                                                "from": "SEARCHING", "event": "object_found", "to": "SEARCHING"}))
    assert any("follows no realizing row" in v for v in compute_table_violations(PROTOCOLS["ccp"], events))


def test_R619_ccp_realizing_rows():
    ccp = PROTOCOLS["ccp"]
    by = {m.name: {t.event for t in m.transitions if t.realizes} for m in ccp.modules}
    assert by == {"search": set(), "comm": {"object_found", "search_complete", "all_searched", "round_closed"},
                  "motion": {"schedule_complete", "next_object", "all_finished", "reach", "enough_agents", "arrive"}}


#: R1351: the rows a scheme can never fire.
NEVER = {"none": {("comm", "outranked"), ("comm", "timed_out"), ("motion", "back_off"), ("motion", "backoff_over")},
         "priority": {("comm", "timed_out")}, "timeout": {("comm", "outranked")}}


def _fired(events):
    return {(r["module"], r["event"]) for t, _, r in events if t == "fsa" and r["module"] != "agent"}


def test_R1351_each_deadlock_scheme_fires_only_its_rows(streams):
    seen = {}
    for name, extra, events in streams:
        if name == "hcp":
            fired = _fired(events)
            assert not fired & NEVER[extra["deadlock"]], extra
            seen.setdefault(extra["deadlock"], set()).update(fired)
    assert all(seen.values()) and set(seen) == set(NEVER)


def test_R1351_negative_control_a_forbidden_row_is_seen():
    events = [("fsa", 3, {"step": 3, "agent": 0, "module": "comm", "from": "REQUESTING", "event": "timed_out",
                          "to": "LISTENING"})]
    assert _fired(events) & NEVER["priority"]


def test_R1430_batch_comm_is_its_own_and_realizes_nothing():
    comm = PROTOCOLS["ccp-batch"].module("comm")
    assert comm.states == ("LISTENING", "SELECTING", "SCHEDULED") and comm.initial == "LISTENING"
    assert all(t.realizes is None for t in comm.transitions)
    assert comm is not PROTOCOLS["ccp"].module("comm")


# -- R620, R1352, R1431, R1432: every name of every table has a meaning ---------------------------------------
def test_R620_R1352_R1431_R1432_every_protocol_says_what_each_of_its_names_means():
    for name, p in PROTOCOLS.items():
        assert p.names, name
        for m in p.modules:
            for t in m.transitions:
                for kind, n in (("event", t.event), ("guard", t.guard), ("action", t.action)):
                    if n:
                        assert p.meaning(kind, n, m.name) is not None, (name, m.name, kind, n)
    ccp, coord = PROTOCOLS["ccp"], PROTOCOLS["ccp-coordinator"]
    assert ccp.meaning("event", "object_found", "search").meaning != ccp.meaning("event", "object_found", "comm").meaning
    assert ccp.meaning("event", "search_complete", "motion") is ccp.meaning("event", "search_complete", "comm")
    # R618: a variant's entry replaces its base's; the others are inherited
    assert coord.meaning("guard", "no_objects_remain", "comm") != ccp.meaning("guard", "no_objects_remain", "comm")
    assert coord.meaning("action", "join", "motion") == ccp.meaning("action", "join", "motion")


NAMES = ("<!-- table: p names -->\n| name | kind | module | meaning | rules |\n|---|---|---|---|---|\n"
         "| `e1` | event | | e1 holds | R1 |\n| `g` | guard | | g holds | R1 |\n| `a` | action | | does a | R1 |\n"
         "| `go` | event | `m` | go holds | R1 |\n| `walk` | activity | | walks | R1 |")


def test_R620_names_tables_cover_exactly_the_names_used():
    ps = compute_protocols(parse_spec_tables(_doc(*BASE, NAMES)))
    assert ps["q"].meaning("event", "go", "m").meaning == "go holds"  # inherited by the variant
    with pytest.raises(SpecTableError, match="has no entry in a names table"):
        compute_protocols(parse_spec_tables(_doc(*BASE, NAMES.replace("| `g` | guard | | g holds | R1 |\n", ""))))
    with pytest.raises(SpecTableError, match="no row uses"):
        compute_protocols(parse_spec_tables(_doc(*BASE, NAMES + "\n| `zzz` | event | | never | R1 |")))
    with pytest.raises(SpecTableError, match="bad or repeated"):
        compute_protocols(parse_spec_tables(_doc(*BASE, NAMES + "\n| `e1` | event | | again | R1 |")))


def _same_code(f, g) -> bool:
    def body(fn):
        c = fn.__code__
        consts = c.co_consts[1:] if c.co_consts[:1] in ((None,), (fn.__doc__,)) else c.co_consts  # no docstring
        return c.co_code, consts, c.co_names

    return body(f) == body(g)


def _binding_splits(protocol, logic) -> list[str]:
    """R602, R620: a name the reference binds per module with other code than its generic binding has a
    per-module entry (what it means differs by module)."""
    bad = []
    for m in protocol.modules:
        for t in m.transitions:
            for kind, name in (("event", t.event), ("guard", t.guard), ("action", t.action)):
                own, generic = getattr(logic, f"{kind}_{m.name}_{name}", None), getattr(logic, f"{kind}_{name}", None)
                if name and own is not None and generic is not None and not _same_code(own, generic):
                    if protocol.meaning(kind, name, m.name).module != m.name:
                        bad.append(f"{protocol.name}: {kind} {name} in {m.name}")
    return bad


def test_R620_R602_names_bound_per_module_have_per_module_meanings():
    from ostlab.refimpl.protocols import LOGICS

    for name in ("ccp", "hcp", "ccp-coordinator", "ccp-batch"):
        assert _binding_splits(PROTOCOLS[name], LOGICS[name]) == [], name


def test_R620_negative_control_a_module_split_without_its_own_entry_is_caught():
    from dataclasses import replace

    from ostlab.refimpl.protocols import LOGICS

    hcp = PROTOCOLS["hcp"]
    merged = replace(hcp, names=tuple(n for n in hcp.names if not (n.name == "accepted" and n.module == "comm")))
    merged = replace(merged, names=tuple(replace(n, module="") if (n.name, n.module) == ("accepted", "motion") else n
                                         for n in merged.names))
    assert any("accepted" in v for v in _binding_splits(merged, LOGICS["hcp"]))


def test_R615_bench_spec_prints_each_case(capsys):
    from ostlab.bench.spec import CASES, main

    main(["--runs", "2"])
    out = capsys.readouterr().out
    assert all(label in out for label, _, _ in CASES) and "cold / warm" in out
