"""The tables of HCP and the CCP variants (R1310-R1314, R1410-R1411, R1420, R1425).

The structural facts every protocol satisfies (reachability, FINISH reachable, named events, bound
names, realized rows) are checked for all protocols alike in ``test_machines.py`` (R601-R614).
"""

from __future__ import annotations

import itertools

import pytest

from ostlab.spec.machines import CCP, PROTOCOLS, compute_global_state

HCP = PROTOCOLS["hcp"]
COORD = PROTOCOLS["ccp-coordinator"]
BATCH = PROTOCOLS["ccp-batch"]


def _rows(m):
    return {(t.source, t.event, t.target) for t in m.transitions}


def test_R1310_hcp_global_fsa():
    m = HCP.global_machine
    assert m.states == ("SEARCHING", "DECISION", "HELPING", "WAITING", "MOVING", "OFFERING", "BACKOFF", "IDLE",
                        "FINISH")
    assert ("SEARCHING", "object_found", "DECISION") in _rows(m)
    assert ("OFFERING", "accepted", "HELPING") in _rows(m) and ("OFFERING", "released", "DECISION") in _rows(m)
    assert {t.source for t in m.transitions if t.target == "FINISH"} == {"IDLE"}  # R1341: only an idle agent finishes
    assert {t.source for t in m.transitions if t.event == "offer"} == {"SEARCHING", "BACKOFF", "IDLE"}  # R1322


def test_R1311_hcp_search_senses_only_while_sweeping():
    m = HCP.module("search")
    assert _rows(m) == {("SEARCHING", "object_found", "SEARCHING"), ("SEARCHING", "search_complete", "DONE")}
    assert m.outgoing("SEARCHING")[0].guard == "is_sweeping"


def test_R1312_hcp_motion_module():
    m = HCP.module("motion")
    assert dict(m.activities) == {"SWEEPING": "sweep", "RETURNING": "return_to_sweep",
                                  "HELPING": "go_to_object", "MOVING": "carry"}
    # the DECISION dispatch order: own object, back off, resume the sweep, idle (R1325)
    assert [t.event for t in m.outgoing("DECISION")] == ["next_object", "back_off", "resume_search",
                                                         "search_finished"]
    # a found object comes before an offer and before the end of the sweep
    assert [t.event for t in m.outgoing("SWEEPING")] == ["object_found", "offer_sent", "search_complete"]
    # free states are exactly those that may pause to offer (R1322)
    assert {t.source for t in m.transitions if t.event == "offer_sent"} == {"SWEEPING", "RETURNING", "BACKOFF", "IDLE"}
    # only an abandoned group sends a helper or a requester back from HELPING / WAITING (R1331, R1332)
    assert {t.source for t in m.transitions if t.event == "dismissed"} == {"HELPING", "WAITING"}


def test_R1313_hcp_comm_module():
    m = HCP.module("comm")
    assert m.states == ("LISTENING", "OFFERING", "PARTNER", "REQUESTING", "GROUPED", "DONE")
    # a request ended by a delivery (faults only, R2059) first; abandonment is tried before the
    # window closes or late offers are taken (table order, R603)
    assert [t.event for t in m.outgoing("REQUESTING")] == ["job_over", "outranked", "timed_out", "window_closed",
                                                           "late_offer", "group_complete"]
    assert all(t.guard == "is_short" for t in m.outgoing("REQUESTING")[1:3])
    # stale offers are released in every state but REQUESTING, which answers offers itself (R1323)
    assert {t.source for t in m.transitions if t.event == "stale_offer"} == {"LISTENING", "OFFERING", "PARTNER",
                                                                            "GROUPED"}


def test_R1314_hcp_projection_follows_the_motion_module():
    assert compute_global_state(HCP, "SEARCHING", "LISTENING", "RETURNING") == "SEARCHING"
    assert compute_global_state(HCP, "DONE", "OFFERING", "PAUSED") == "OFFERING"
    assert compute_global_state(HCP, "DONE", "REQUESTING", "WAITING") == "WAITING"


@pytest.mark.parametrize("protocol", [HCP, BATCH, COORD], ids=lambda p: p.name)
def test_R1314_R1425_projection_is_total(protocol):
    search, motion, comm = (protocol.module(n) for n in ("search", "motion", "comm"))
    for s, c, mo in itertools.product(search.states, comm.states, motion.states):
        assert compute_global_state(protocol, s, c, mo) in protocol.global_machine.states


def test_R1410_coordinator_global_is_ccps_with_split_rounds():
    ccp_rows = _rows(CCP.global_machine) - {("SELECTING", "round_closed", "SELECTING")}
    assert _rows(COORD.global_machine) == ccp_rows | {("SELECTING", "selections_in", "SELECTING"),
                                                      ("SELECTING", "result_in", "SELECTING")}
    assert COORD.module("search") is CCP.module("search") and COORD.module("motion") is CCP.module("motion")


def test_R1411_coordinator_comm_module():
    m = COORD.module("comm")
    sel = m.outgoing("SELECTING")
    assert [(t.event, t.guard) for t in sel] == [("selections_in", "is_coordinator"), ("result_in", "round_pending"),
                                                 ("schedule_complete", "no_objects_remain")]


def test_R1420_batch_global_and_comm():
    g = BATCH.global_machine
    assert ("DECISION", "await_batch", "SELECTING") in _rows(g)
    m = BATCH.module("comm")
    assert [t.event for t in m.outgoing("LISTENING")] == ["object_found", "search_complete", "batch_due",
                                                          "all_scheduled"]
    # found objects are announced while a batch is being coordinated too
    assert ("SELECTING", "object_found", "SELECTING") in _rows(m)


def test_R1425_batch_motion_waits_for_batches():
    m = BATCH.module("motion")
    assert [t.event for t in m.outgoing("DECISION")] == ["next_object", "all_finished", "await_batch"]
    assert ("SWEEPING", "search_complete", "IDLE") in _rows(m) and ("IDLE", "tasks_ready", "DECISION") in _rows(m)
    assert compute_global_state(BATCH, "DONE", "SELECTING", "IDLE") == "SELECTING"
    assert compute_global_state(BATCH, "SEARCHING", "SELECTING", "SWEEPING") == "SEARCHING"
