"""Fleets at R205's limits: broadcasts held once, the fleet's tables and their views (SPEC.md R1988-R1994)."""

from __future__ import annotations

import gc
import os
import sys
import tracemalloc

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ostlab.refimpl.configuration import Broadcast
from ostlab.refimpl.engine import RunOptions, run_scenario
from ostlab.refimpl.fast import coord as fastcoord
from ostlab.refimpl.fast import engine as fast_engine
from ostlab.refimpl.fast import logics as fastlogics
from ostlab.refimpl.fast.engine import FastEngine, run_scenario_fast
from ostlab.refimpl.fast.logics import FastCCPLogic, compute_sense_steps
from ostlab.refimpl.fast.shared import CountsView, HeldView, KnownView, RosterView, SharedTables
from ostlab.spec.errors import InterpreterBug
from ostlab.spec.events import TOPIC_DELIVERED, ListSink
from ostlab.spec.scenario import Scenario, ScenarioObject, generate_scenario
from ostlab.spec.search import compute_sweep_path
from ostlab.spec.world import Area, Rect

sys.path.insert(0, os.path.dirname(__file__))  # the stream comparison and the rounds strategies, reused
from test_fastengine import first_difference, get_stream  # noqa: E402
from test_scale import _count_caught, fleets, get_shared_rounds, get_spec_rounds  # noqa: E402


def get_one_object_fleet(n: int, width: int = 500, height: int = 200) -> Scenario:
    """N agents on the map and one object in its middle that needs all of them (issue 22's fleet)."""
    return Scenario(agents=n, objects=(ScenarioObject(0, (width // 2, height // 2), (1, 1), n),),
                    area=Area(width, height))


# -- R1988: a broadcast's recipients in O(1) -------------------------------------------------------

@given(st.integers(1, 40), st.data())
def test_broadcast_is_the_tuple_of_every_other_agent_R1988(n, data):
    """R1988: Broadcast(N, sender) is the sequence of every agent but the sender, in id order."""
    sender = data.draw(st.integers(0, n - 1))
    b, expected = Broadcast(n, sender), tuple(j for j in range(n) if j != sender)
    assert tuple(b) == expected and b == expected and len(b) == len(expected)
    assert [b[i] for i in range(len(b))] == list(expected) and b[-1:] == expected[-1:]
    assert all((j in b) == (j in expected) for j in range(-1, n + 1))
    assert sorted(b) == list(expected) and hash(b) == hash(expected)
    assert b != tuple(range(n)) or n == 0  # the sender is never a recipient


def test_a_broadcast_message_holds_its_recipients_in_constant_memory_R1988():
    """R1988: every broadcast of a run is a Broadcast of two numbers, whatever N (counted on a real run)."""
    s = get_one_object_fleet(300)
    sink = ListSink()
    engine = FastEngine(s, RunOptions(), sink)
    sent = []
    real = engine.channel.send
    engine.channel.send = lambda msg, extra=None: (sent.append(msg), real(msg, extra))[1]
    engine.run()
    broadcasts = [m for m in sent if m.kind in ("search_done", "select", "found")]
    assert len(broadcasts) == 2 * 300 + 1
    assert all(isinstance(m.recipients, Broadcast) and len(m.recipients) == 299 for m in broadcasts)
    assert {len(m.recipients.__slots__) for m in broadcasts} == {2}


def _peak_traced(n: int, protocol: str) -> int:
    s = get_one_object_fleet(n)
    gc.collect()
    tracemalloc.start()
    try:
        run_scenario_fast(s, RunOptions(protocol=protocol))
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _growth(protocol: str) -> float:
    """How the fast run's peak traced memory grows from N = 150 to N = 600 agents (x4 agents)."""
    return _peak_traced(600, protocol) / _peak_traced(150, protocol)


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_a_fleet_run_grows_linearly_in_n_R1988(protocol):
    """R1988-R1993: with one object needing all N agents, memory grows as N, not N^2 (x4 agents: under x5)."""
    assert _growth(protocol) < 5


@pytest.mark.parametrize("protocol", ["ccp", "hcp"])
def test_negative_control_per_agent_tables_grow_quadratically_R1988(monkeypatch, protocol):
    """Negative control: with every agent filing each broadcast into its own tables the growth test fails."""
    monkeypatch.setattr(fast_engine, "SharedTables", lambda n: None)
    assert _growth(protocol) > 5


# -- the views against each agent's own table (R1990-R1993) -----------------------------------------

def _roster_events(draw, n: int) -> list:
    """A CCP-like order: each agent files its own end, broadcasts it, and it is delivered later."""
    pending, events, ends = list(range(n)), [], {}
    sent = []
    while pending or sent:
        if pending and (not sent or draw(st.booleans())):
            j = pending.pop(draw(st.integers(0, len(pending) - 1)))
            ends[j] = (draw(st.integers(0, 50)), (j, j + 1))
            events.append(("own", j, ends[j]))
            sent.append(j)
        else:
            j = sent.pop(draw(st.integers(0, len(sent) - 1)))
            events.append(("deliver", j, ends[j]))
    return events


class _WrongRosterView(RosterView):
    """Wrong on purpose: counts the owner's own delivered entry twice (a view that is not the agent's table)."""

    __slots__ = ()

    def __len__(self) -> int:
        return len(self.shared.roster) + (self.own is not None)


def _check_rosters(events, n: int, view_class=RosterView) -> bool:
    shared = SharedTables(n)
    views = [view_class(shared, j) for j in range(n)]
    own: list[dict] = [{} for _ in range(n)]
    for kind, j, entry in events:
        if kind == "own":
            views[j][j] = entry
            own[j][j] = entry
        else:
            shared.file_search_end(j, entry)
            for r in range(n):
                if r != j:
                    own[r][j] = entry
        for r in range(n):
            v, d = views[r], own[r]
            if len(v) != len(d) or dict(v) != d or any((x in v) != (x in d) for x in range(n)):
                return False
            if d and v.get_latest_end() != max(t for t, _ in d.values()):
                return False
    return True


@given(st.integers(1, 7), st.data())
def test_roster_views_are_each_agents_roster_R1990(n, data):
    """R1990: after every own entry and every delivery, each view equals the agent's own roster (R701)."""
    assert _check_rosters(_roster_events(data.draw, n), n)


def test_negative_control_a_wrong_roster_view_is_caught_R1990():
    """Negative control: a view whose size counts the owner's delivered entry again is caught."""
    events = [("own", 0, (1, (0, 0))), ("own", 1, (2, (1, 1))), ("deliver", 0, (1, (0, 0)))]
    assert _check_rosters(events, 2) and not _check_rosters(events, 2, _WrongRosterView)


@given(st.integers(1, 6), st.data())
def test_counts_and_known_views_are_each_agents_tables_R1991_R1993(n, data):
    """R1991, R1993: known objects and HCP found counts: own entries plus the delivered broadcasts of the others."""
    shared = SharedTables(n)
    known = [KnownView(shared) for _ in range(n)]
    counts = [CountsView(shared, j) for j in range(n)]
    ref_known: list[set] = [set() for _ in range(n)]
    ref_counts: list[dict] = [{} for _ in range(n)]
    for _ in range(data.draw(st.integers(0, 20))):
        j = data.draw(st.integers(0, n - 1))
        kind = data.draw(st.sampled_from(["find", "found", "count"]))
        if kind == "find":  # an own find (action_record_found), broadcast later
            key = data.draw(st.integers(0, 9))
            known[j].add(key)
            ref_known[j].add(key)
        elif kind == "found" and known[j].own:  # j broadcasts one of its finds; delivered to every other agent
            key = data.draw(st.sampled_from(sorted(known[j].own)))
            shared.file_found(key)
            for r in range(n):
                if r != j:
                    ref_known[r].add(key)
        elif kind == "count" and j not in ref_counts[j]:  # j's own count, then its search_done delivered
            found = data.draw(st.integers(0, 5))
            counts[j][j] = found
            ref_counts[j][j] = found
            shared.file_count(j, found)
            for r in range(n):
                if r != j:
                    ref_counts[r][j] = found
        for r in range(n):
            assert set(known[r]) == ref_known[r] and len(known[r]) == len(ref_known[r])
            assert all((k in known[r]) == (k in ref_known[r]) for k in range(10))
            assert dict(counts[r]) == ref_counts[r] and len(counts[r]) == len(ref_counts[r])
            assert counts[r].get_total() == sum(ref_counts[r].values())


class _NoDropHeldView(HeldView):
    """Wrong on purpose: a dropped request stays held (R1323's drop ignored)."""

    __slots__ = ()

    def __delitem__(self, r):
        self[r]  # (still present: nothing is noted)


def _check_held(ops, n: int, view_class=HeldView) -> bool:
    """Apply help/closed deliveries and drops to the views and to per-agent dicts as HCPLogic files them."""
    shared = SharedTables(n)
    views = [view_class(shared, j) for j in range(n)]
    held: list[dict] = [{} for _ in range(n)]
    for kind, j, attempt, other in ops:
        if kind == "help":
            shared.file_help(j, (attempt, j), attempt)
            for r in range(n):
                if r != j:
                    held[r][j] = ((attempt, j), attempt)
        elif kind == "closed":
            shared.file_closed(j, attempt)
            for r in range(n):
                if r != j and held[r].get(j, (None, None))[1] == attempt:
                    del held[r][j]
        else:  # agent ``other`` is released by requester j for ``attempt`` (action_drop_request)
            for table in (views[other], held[other]):
                if table.get(j, (None, None))[1] == attempt:
                    del table[j]
        for r in range(n):
            if dict(views[r]) != held[r] or len(views[r]) != len(held[r]) or bool(views[r]) != bool(held[r]):
                return False
    return True


@st.composite
def held_ops(draw):
    n = draw(st.integers(2, 5))
    ops = draw(st.lists(st.tuples(st.sampled_from(["help", "closed", "drop"]), st.integers(0, n - 1),
                                  st.integers(0, 2), st.integers(0, n - 1)), max_size=25))
    return n, ops


@given(held_ops())
def test_held_views_are_each_agents_held_requests_R1993(case):
    """R1993: after every help, closed and drop, each held view equals the agent's own held table (R1322-R1323)."""
    n, ops = case
    assert _check_held(ops, n)


def test_negative_control_held_view_ignoring_drops_is_caught_R1993():
    """Negative control: a view that keeps a dropped request is caught by the same comparison."""
    ops = [("help", 0, 1, 0), ("drop", 0, 1, 1)]
    assert _check_held(ops, 3) and not _check_held(ops, 3, _NoDropHeldView)


# -- the fast engine with the views: streams identical (R1901, R1988-R1993) ----------------------

def _stream_equal(s, o, run=run_scenario_fast) -> bool:
    return first_difference(get_stream(run_scenario, s, o), get_stream(run, s, o)) is None


@pytest.mark.parametrize("protocol", ["ccp", "ccp-coordinator", "ccp-batch", "hcp"])
@pytest.mark.parametrize("n,latency", [(1, 1), (7, 1), (7, 3)])
def test_one_object_fleets_stream_identical_R1988(protocol, n, latency):
    """R1901, R1988: one object that needs the whole fleet: the fast engine's stream is the step engine's."""
    s = Scenario(agents=n, objects=(ScenarioObject(0, (12, 5), (1, 1), n),), area=Area(30, 12), latency=latency)
    assert _stream_equal(s, RunOptions(protocol=protocol))


class _LateLastRoster(FastCCPLogic):
    """Wrong on purpose: only the N-th search end wakes anyone (R1990's (N-1)-th case left out)."""

    def touch_complete_rosters(self, msg, hot):
        if len(self.engine.shared_tables.roster) == self.n:
            hot.update(msg.recipients)


def _with_logic(logic, protocol="ccp"):
    def run(scenario, options, sink):
        saved = fast_engine.FAST_LOGICS[protocol]
        fast_engine.FAST_LOGICS[protocol] = logic
        try:
            return FastEngine(scenario, options, sink).run()
        finally:
            fast_engine.FAST_LOGICS[protocol] = saved
    return run


def test_negative_control_roster_completion_left_out_is_caught_R1990():
    """Negative control: without the (N-1)-th end's wake-up the last searcher never starts coordinating."""
    s = generate_scenario(4, 6, 2, area=Area(40, 20))
    o = RunOptions()
    assert _stream_equal(s, o)
    try:
        assert not _stream_equal(s, o, _with_logic(_LateLastRoster))
    except InterpreterBug:
        pass


def _corrupt_selections(monkeypatch) -> None:
    """Agent 1 broadcasts another object than the group's selection in its first round (a bug to detect)."""
    real = FastCCPLogic._select_and_broadcast

    def corrupt(self, a):
        real(self, a)
        if a.id == 1 and a.mem["round"] == 0:
            e = self.engine
            for msg in e.pending[e.step_no + self.latency]:
                if msg.sender == 1 and msg.kind == "select":
                    others = [k for k in a.mem["key_of"] if k != msg.payload["object"]]
                    msg.payload = {"round": 0, "object": others[0]}
    monkeypatch.setattr(FastCCPLogic, "_select_and_broadcast", corrupt)


def _detects_corruption(monkeypatch) -> bool:
    _corrupt_selections(monkeypatch)
    try:
        run_scenario_fast(generate_scenario(5, 6, 1, area=Area(40, 20)), RunOptions())
    except InterpreterBug as err:
        return "ballot" in str(err)
    return False


def test_a_fleet_ballot_unlike_the_group_s_is_a_bug_R1989(monkeypatch):
    """R1989: the once-per-round comparison of the fleet's ballot with the group's catches a wrong selection."""
    assert _detects_corruption(monkeypatch)


def test_negative_control_a_lax_ballot_check_misses_it_R1989(monkeypatch):
    """Negative control: a check that trusts the fleet's ballot without comparing it misses the same bug."""
    monkeypatch.setattr(SharedTables, "is_ballot_shared", lambda self, k, ballot, group, expected: True)
    assert not _detects_corruption(monkeypatch)


def test_the_object_table_and_locations_are_the_fleet_s_R1991():
    """R1991: at coordination start every replica has the fleet's sorted objects and one list of locations."""
    s = generate_scenario(6, 12, 4, area=Area(60, 20))
    e = FastEngine(s, RunOptions())
    e.run()
    tables = e.shared_tables
    assert all(a.mem["key_of"] is tables.get_known_sorted() for a in e.agents)
    assert len(e.coord_groups) == 1 and len(e.roster_lists) == 1
    assert e.agents[0].mem["key_of"] == sorted(o.key for o in s.objects)


class _ForgetfulLog(fastcoord.SelectionLog):
    """Wrong on purpose: records the agents that select again with their new selections, not their old ones."""

    __slots__ = ()

    def __getitem__(self, k):
        return list(self.current)


class _ForgetfulRounds(fastcoord.SharedRounds):
    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.selections = _ForgetfulLog(self.current)


@given(fleets())
def test_selection_log_gives_every_round_R1992(fleet):
    """R1992: every round's selections, recovered from the log of changes, are R704's (and one agent's alone too)."""
    keys, base, cells = fleet
    g = fastcoord.SharedRounds(keys, base, cells, len(cells))
    g.close_rounds(len(keys) - 1)
    spec = get_spec_rounds(*fleet)
    assert [g.selections[k] for k in range(len(keys))] == [r[0] for r in spec]
    assert all(g.get_selection(k, j) == spec[k][0][j] for k in range(len(keys)) for j in range(len(cells)))
    log, n = g.selections, len(g.selections)  # a list's indexes: from the end too, and none past either end
    assert n == len(keys) and log[-1] == spec[-1][0] and log[-n] == spec[0][0]
    assert [log.get(-1, j) for j in range(len(cells))] == spec[-1][0]
    for k in (n, -n - 1):
        with pytest.raises(IndexError):
            log[k]


def test_negative_control_a_log_without_the_old_selections_is_caught_R1992():
    """Negative control: a log that answers every round with the newest selections is caught."""
    assert _count_caught(_ForgetfulRounds, seeds=60, agents=6, side=6, objects=8) > 0
    assert get_shared_rounds([(0, 0, 1, 1, 1)], 0, [(0, 0)]) == get_spec_rounds([(0, 0, 1, 1, 1)], 0, [(0, 0)])


def test_negative_control_hcp_requests_never_closed_are_caught_R1993(monkeypatch):
    """Negative control: on the paper map, HCP whose fleet table of open requests ignores ``closed`` is caught
    (over the perfect channel a drop always comes with its request's ``closed``: the unit test above checks it)."""
    s, o = generate_scenario(10, 20, 0), RunOptions(protocol="hcp")
    assert _stream_equal(s, o)
    monkeypatch.setattr(SharedTables, "file_closed", lambda self, sender, attempt: None)
    try:
        assert not _stream_equal(s, o)
    except InterpreterBug:
        pass


# -- R1994: sensing in blocks ----------------------------------------------------------------------

@settings(max_examples=40)
@given(st.integers(0, 3), st.integers(2, 30), st.integers(2, 30), st.data())
def test_first_sensings_in_blocks_are_the_same_R1994(r, w, h, data):
    """R1994: the first sensing steps computed in blocks of any size are those of one block."""
    path = compute_sweep_path(Rect(0, 0, w - 1, h - 1), r)
    cells = data.draw(st.lists(st.tuples(st.integers(0, w - 1), st.integers(0, h - 1)), max_size=30))
    whole = compute_sense_steps((0, 0), path, cells, r)
    for block in (1, 3, 17):
        saved = fastlogics.SENSE_BLOCK
        fastlogics.SENSE_BLOCK = block
        try:
            assert compute_sense_steps((0, 0), path, cells, r) == whole
        finally:
            fastlogics.SENSE_BLOCK = saved


def test_negative_control_blocks_that_lose_cells_are_caught_R1994(monkeypatch):
    """Negative control: a blocking that drops the last cell of each block differs from one block."""
    path = compute_sweep_path(Rect(0, 0, 9, 5), 1)
    cells = [(x, y) for x in range(10) for y in range(6)]
    whole = compute_sense_steps((0, 0), path, cells, 1)
    real = fastlogics._first_sensings

    def lossy(t0, x0, y0, dx, dy, ln, ox, oy, r, big):
        out = real(t0, x0, y0, dx, dy, ln, ox, oy, r, big)
        return out[:-1] + [float("inf")]
    monkeypatch.setattr(fastlogics, "_first_sensings", lossy)
    monkeypatch.setattr(fastlogics, "SENSE_BLOCK", 50)
    assert compute_sense_steps((0, 0), path, cells, 1) != whole


# -- R210, R211, R1995: the memory need, computed before a run, and the limit --------------------

def _expected_need(s, pair: int, object_pair: int, recorded: bool = False) -> int:
    """R1995's table, by hand: base + N x 4096 + M x 3072 + P x 160 + S x 128 (+ pairs, + the trace's part)."""
    n, m = s.agents, len(s.objects)
    p = sum(len(path) for path in s.sweep_paths)
    total = (80 << 20) + n * 4096 + m * 3072 + p * 160 + sum(o.agents_needed for o in s.objects) * 128
    total += n * n * pair + n * m * object_pair
    if recorded:
        total += (16 << 20) + n * 49152 + m * 32768
    return total


def test_memory_need_is_the_table_s_R1995():
    """R1995: the need of each engine and protocol is the table's sum; the pair terms are 0 exactly where the
    fleet's tables hold the broadcasts (the fast engine over the perfect channel, R1988)."""
    from ostlab.refimpl.memory import compute_memory_need
    from ostlab.spec.faults import parse_fault_schedule

    s = generate_scenario(12, 30, 1, area=Area(60, 20), sensor_range=0)
    faults = parse_fault_schedule({"format": "ostlab-faults/1", "crash": [{"agent": 1, "step": 5}]})
    cases = [("fast", "ccp", None, 0, 0), ("fast", "hcp", None, 0, 0), ("fast", "ccp-coordinator", None, 0, 0),
             ("fast", "ccp-batch", None, 160, 256), ("step", "ccp", None, 320, 768), ("step", "hcp", None, 64, 64),
             ("step", "ccp-batch", None, 320, 768), ("fast", "ccp", faults, 768, 768), ("fast", "hcp", faults, 128, 256),
             ("step", "hcp", faults, 128, 256), ("fast", "ccp-batch", faults, 768, 768)]
    for engine, protocol, f, pair, object_pair in cases:
        need = compute_memory_need(s, RunOptions(protocol=protocol, faults=f), engine)
        assert need.total == _expected_need(s, pair, object_pair), (engine, protocol, f)
        assert need.shared == (pair == 0)
    recorded = compute_memory_need(s, RunOptions(), "fast", recording=True)
    assert recorded.total == _expected_need(s, 0, 0, recorded=True)


@settings(max_examples=60)
@given(st.integers(1, 30), st.integers(1, 40), st.integers(1, 40), st.integers(0, 4), st.sampled_from(["long", "short"]))
def test_waypoints_are_counted_without_building_the_sweeps_R1995(n, w, h, r, sweep):
    """R1995, R403: the waypoint count is the sweeps' length, for every subarea shape."""
    from ostlab.refimpl.memory import get_waypoint_count
    from ostlab.spec.search import compute_partition_shape
    from ostlab.spec.errors import InputError

    try:
        compute_partition_shape(n, w, h)
    except InputError:
        return
    s = Scenario(agents=n, objects=(), area=Area(w, h), sensor_range=r, sweep=sweep)
    assert get_waypoint_count(s) == sum(len(p) for p in s.sweep_paths)


def test_negative_control_a_lane_miscount_is_caught_R1995(monkeypatch):
    """Negative control: a count one lane short disagrees with the sweeps on the paper map."""
    from ostlab.refimpl import memory

    s = generate_scenario(10, 0, 0)
    monkeypatch.setattr(memory, "get_sweep_waypoint_count", lambda rect, r, sweep: len(compute_sweep_path(
        rect, r, sweep)) - 2)
    assert memory.get_waypoint_count(s) != sum(len(p) for p in s.sweep_paths)


def test_the_step_engine_is_refused_for_a_fleet_the_fast_engine_runs_R210(tmp_path):
    """R210: N = 10,000 agents with one object: refused on the step engine (one line, exit 2, the need and the
    way around it), run on the fast engine within the default limit (the refusal comes before any run)."""
    import json

    from click.testing import CliRunner

    from ostlab.cli import cli

    path = tmp_path / "fleet.json"
    path.write_text(json.dumps({"format": "ostlab-scenario/1", "agents": 10000, "objects": [
        {"location": [250, 100], "destination": [10, 10], "agents_needed": 10000}]}))
    refused = CliRunner().invoke(cli, ["run", str(path), "--engine", "step", "--no-trace"])
    assert refused.exit_code == 2, refused.output
    line = refused.stderr.strip()
    assert "\n" not in line and "would need about" in line and "GiB" in line and "--engine fast" in line
    trace = tmp_path / "t.mcap"
    recorded = CliRunner().invoke(cli, ["run", str(path), "--trace", str(trace), "--max-memory", "300MiB"])
    assert recorded.exit_code == 2 and "--no-trace" in recorded.stderr and not trace.exists()


def test_the_limit_and_its_sources_R210(tmp_path, monkeypatch):
    """R210: --max-memory, else OSTLAB_MAX_MEMORY, else 2 GiB; none lifts it."""
    from click.testing import CliRunner

    from ostlab.cli import cli
    from ostlab.runner import DEFAULT_MEMORY_LIMIT, get_memory_limit

    monkeypatch.delenv("OSTLAB_MAX_MEMORY", raising=False)
    assert get_memory_limit() == DEFAULT_MEMORY_LIMIT == 2 << 30
    monkeypatch.setenv("OSTLAB_MAX_MEMORY", "1K")
    assert get_memory_limit() == 1024 and get_memory_limit("none") is None
    small = CliRunner().invoke(cli, ["run", "--no-trace", "--json"])
    assert small.exit_code == 2 and "memory:" in small.stderr and "1.0 KiB" in small.stderr
    lifted = CliRunner().invoke(cli, ["run", "--no-trace", "--json", "--max-memory", "none"])
    assert lifted.exit_code == 0, lifted.output


@pytest.mark.parametrize("text,size", [("2GiB", 2 << 30), ("2g", 2 << 30), ("2GB", 2 << 30), ("512MiB", 512 << 20),
                                        ("7", 7), ("1 KiB", 1024), ("3T", 3 << 40), ("1.5K", 1536), ("1e9", 10 ** 9),
                                        ("NONE", None)])
def test_sizes_R211(text, size):
    """R211: bytes with an optional binary unit (iB or B after it), any case, a fraction allowed; or none."""
    from ostlab.runner import parse_memory_size

    assert parse_memory_size(text) == size


@pytest.mark.parametrize("text", ["", "0", "0GiB", "-1", "0.5", "x", "2X", "nan", "inf", "1e30", "2 G i B"])
def test_bad_sizes_are_refused_naming_the_option_R211(text):
    """R211: anything else is one InputError naming the option."""
    from ostlab.runner import parse_memory_size
    from ostlab.spec.errors import InputError

    with pytest.raises(InputError) as err:
        parse_memory_size(text)
    assert err.value.field == "--max-memory"


def test_one_size_parser_for_run_and_check_R211():
    """R211: ostlab check's --max-memory (R1720) reads sizes with the same parser."""
    from ostlab.properties._search import parse_memory_size as check_size
    from ostlab.runner import parse_memory_size as run_size

    for text in ("4G", "3.5GiB", "512m", "1048576"):
        assert check_size(text) == run_size(text)


# -- R1996: the ladders of bench scale ------------------------------------------------------------

def test_power_fit_recovers_a_growth_exponent_R1996():
    """R1996: the exponent of y ~ x^a from the logs (and its bootstrap interval holds it)."""
    from ostlab.bench.scale import bootstrap_power, fit_power

    xs = [10, 100, 1000, 10000]
    assert fit_power(xs, [3 * x ** 1.5 for x in xs]) == pytest.approx(1.5)
    lo, hi = bootstrap_power(xs, [3 * x ** 1.5 * (1.1 if i % 2 else 0.9) for i, x in enumerate(xs)])
    assert lo <= 1.5 <= hi


def test_ladder_scenarios_R1996():
    """R1996: one: one object needing all N on 500 x 200; tenfold: M = 10 N on the map scaled to the fleet."""
    from ostlab.bench.scale import get_ladder_scenario

    one = get_ladder_scenario("one", 1000, 0)
    assert (one.agents, len(one.objects), one.objects[0].agents_needed, one.area) == (1000, 1, 1000, Area(500, 200))
    ten = get_ladder_scenario("tenfold", 1000, 0)
    assert (ten.agents, len(ten.objects), ten.area) == (1000, 10000, Area(5000, 2000))


def test_bench_scale_quick_prints_the_ladders_R1996(capsys):
    """R1996: the quick ladders run (CCP, one object) and print sizes, the need's share and the exponents."""
    from ostlab.bench.scale import main

    main(["--quick", "--repeat", "1", "--protocol", "ccp", "--ladder", "one"])
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.split()[:2] == ["one", "ccp"]]
    assert [int(r[2]) for r in rows] == [10, 30, 100] and all(r[5] == "finished" for r in rows)
    assert "growth one ccp: run cpu ~ N^" in out and "run memory ~ N^" in out and "peak/need" in out


def test_ladder_plan_by_default_and_quick_R1996():
    """R1996: half-decade sizes; one up to 10,000; tenfold up to 1,000 (CCP) and 300 (HCP); --quick and --max-n cut."""
    from ostlab.bench.scale import get_ladder_plan

    plan = get_ladder_plan(("one", "tenfold"), ("ccp", "hcp"))
    sizes = {(lad, p): [n for lad_, p_, n in plan if (lad_, p_) == (lad, p)] for lad in ("one", "tenfold")
             for p in ("ccp", "hcp")}
    assert sizes["one", "ccp"] == sizes["one", "hcp"] == [10, 30, 100, 300, 1000, 3000, 10000]
    assert sizes["tenfold", "ccp"] == [10, 30, 100, 300, 1000] and sizes["tenfold", "hcp"] == [10, 30, 100, 300]
    assert [n for _, _, n in get_ladder_plan(("tenfold",), ("hcp",), max_n=10000)][-1] == 10000
    assert {n for _, _, n in get_ladder_plan(("one", "tenfold"), ("ccp", "hcp"), quick=True)} == {10, 30, 100}
    assert get_ladder_plan(("one",), ("ccp",), quick=True, max_n=30) == [("one", "ccp", 10), ("one", "ccp", 30)]


def test_bench_scale_two_sizes_give_no_interval_R1996(capsys):
    """R1996: an exponent over two sizes is printed without a bootstrap interval (two points fit exactly)."""
    from ostlab.bench.scale import main

    main(["--quick", "--repeat", "1", "--protocol", "hcp", "--ladder", "one", "--max-n", "30"])
    out = capsys.readouterr().out
    assert "growth one hcp: run cpu ~ N^" in out and "(two sizes: no interval)" in out and "bootstrap" not in out


def test_over_the_perfect_channel_copies_are_reported_then_filed_once_R1936(monkeypatch):
    """R1936, R1988: FastEngine hands the due messages to the perfect channel without a receive (it reports
    each copy to the sink), then files each broadcast once: the fleet's roster holds every search end."""
    from ostlab.refimpl.channel import PerfectChannel

    receivers = []
    real = PerfectChannel.deliver

    def deliver(self, due, receive):
        receivers.append(receive)
        return real(self, due, receive)

    monkeypatch.setattr(PerfectChannel, "deliver", deliver)
    s = generate_scenario(6, 12, 3, area=Area(40, 20))
    sink = ListSink()
    engine = FastEngine(s, RunOptions(), sink)
    engine.run()
    assert receivers and all(r is None for r in receivers)
    assert sorted(engine.shared_tables.roster) == list(range(6))
    assert len(sink.of(TOPIC_DELIVERED)) == engine.messages_delivered > 0
