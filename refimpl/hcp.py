"""HCP, the help-based cooperation protocol (paper 2.3): the names in its tables, as code.

Each ``event_*``, ``guard_*``, ``action_*`` and ``activity_*`` method implements the row field of
the same name in ``ostlab.spec.machines`` (HCP_SEARCH, HCP_MOTION, HCP_COMM); the decision rules
themselves are the pure functions of ``ostlab.spec.hcp``.  Every agent keeps its own knowledge in
``agent.mem``; nothing here reads another agent's memory, except :meth:`HCPLogic.detect_deadlock`,
which is the simulator's omniscient view (R1335).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..spec.errors import InterpreterBug
from ..spec.hcp import (
    compute_backoff,
    compute_deadlock_cycle,
    compute_hcp_step_budget,
    compute_offer_choice,
    compute_partner_selection,
    compute_request_stamp,
    compute_wait_for_graph,
    get_default_backoff,
    get_default_timeout,
    is_outranked,
    is_task_done,
)
from ..spec.options import parse_protocol_options
from ..spec.search import is_sensed
from .carry import CarryLogic

if TYPE_CHECKING:
    from .configuration import Agent

__all__ = ["HCPLogic"]

#: R1322: motion states in which an agent may offer help (it works for nobody but itself).
FREE_MOTION = ("SWEEPING", "RETURNING", "IDLE", "BACKOFF")


class HCPLogic(CarryLogic):
    """R1301-R1350: HCP's events, guards, actions and activities."""

    def __init__(self, engine: Any):
        super().__init__(engine)
        given = dict(engine.options.extra)
        parse_protocol_options("hcp", given)
        self.scheme = given.get("deadlock", "priority")
        self.timeout = given.get("timeout", get_default_timeout(self.scenario))
        self.backoff = given.get("backoff", get_default_backoff(self.scenario))

    def compute_budget(self) -> int:
        """R1350: HCP's own step budget (the engine asks for it when none is given)."""
        if self.scheme == "timeout":
            return compute_hcp_step_budget(self.scenario, self.timeout, self.backoff)
        return compute_hcp_step_budget(self.scenario)

    # -- set-up ------------------------------------------------------------------------------
    def init_agent(self, a: "Agent") -> None:
        """R1301, R502: an agent knows the area, N, its subarea and the latency; no objects, no agents."""
        own = sorted(o.key for o in self.engine.objects if o.owner == a.id)
        a.mem.update(
            unfound=own,  # what its sensor can still find in its own subarea
            sensed=[],
            found=0,  # how many objects of its subarea it has found
            queue=[],  # (found step, key): own objects found and not yet delivered, in that order
            resume=None,  # R1305: where the sweep was suspended
            job=None,  # {"kind": "own"|"partner", "key", "requester", "attempt"}
            request=None,  # R1321: the agent's open help request
            next_attempt=0,
            timeouts={},  # key -> how many times its requests for it timed out
            backoff_until=None,
            held={},  # R1322: requester -> (stamp, attempt): requests heard and not closed
            offer=None,  # (requester, attempt) of the outstanding offer
            answers=[],  # (sender, kind, attempt, object) accept / release messages, in arrival order
            offers_in=[],  # (sender, attempt, position) offers received, in arrival order
            unreported=[],  # R1340: own deliveries not yet broadcast
            found_counts={},  # R1340: agent -> its found count, from search_done
            delivered=0,  # R1340: deliveries the agent knows of
            search_end=None,
            own_objects=[],  # every own object, in found order (for the summary)
        )

    def begin_step(self, a: "Agent") -> None:
        """R1304, R606 (b): sense (while sweeping) and file the delivered messages."""
        m = a.mem
        r = self.scenario.sensor_range
        sweeping = a.modules["motion"] == "SWEEPING"
        m["sensed"] = ([k for k in m["unfound"] if is_sensed(a.position, (k[0], k[1]), r)]
                       if sweeping and m["unfound"] else [])
        m["sensed"] = self.engine.channel.filter_sensed(a, m["sensed"])  # R524 (R2008: a sensor may miss)
        for msg in a.inbox:
            self.file_message(a, msg)

    def file_message(self, a: "Agent", msg) -> None:
        """R1304, R606 (b): file one delivered message into the agent's knowledge."""
        m = a.mem
        p = msg.payload
        kind = msg.kind
        if kind == "help":
            m["held"][msg.sender] = (tuple(p["stamp"]), p["attempt"])
        elif kind == "closed":
            if m["held"].get(msg.sender, (None, None))[1] == p["attempt"]:
                del m["held"][msg.sender]
        elif kind == "offer":
            m["offers_in"].append((msg.sender, p["attempt"], tuple(p["position"])))
        elif kind in ("accept", "release"):
            m["answers"].append((msg.sender, kind, p["attempt"], p.get("object")))
        elif kind == "delivered":
            m["delivered"] += 1
        elif kind == "search_done":
            m["found_counts"][msg.sender] = p["found"]

    # -- search module (R1311) ---------------------------------------------------------------
    def event_search_object_found(self, a: "Agent") -> bool:
        """R1304: the sensor shows objects of the agent's own subarea it had not found."""
        return bool(a.mem["sensed"])

    def guard_is_sweeping(self, a: "Agent") -> bool:
        """R1304: an agent senses only while it sweeps."""
        return a.modules["motion"] == "SWEEPING"

    def action_record_found(self, a: "Agent") -> None:
        """R1304: newly sensed objects join the agent's queue, in key order."""
        m = a.mem
        for key in m["sensed"]:
            m["unfound"].remove(key)
            m["queue"].append((self.engine.step_no, key))
            m["own_objects"].append(key)
            m["found"] += 1
            self.emit_found(a, key)
        m["sensed"] = []

    # -- motion module (R1312) ---------------------------------------------------------------
    def event_motion_object_found(self, a: "Agent") -> bool:
        """R1305: the agent has found objects it has not handled yet."""
        return bool(a.mem["queue"])

    def action_suspend_sweep(self, a: "Agent") -> None:
        """R1305: the sweep is suspended where the agent stands; it resumes from there."""
        a.mem["resume"] = a.position

    def event_offer_sent(self, a: "Agent") -> bool:
        """R1322: the comm module has offered help."""
        return a.modules["comm"] == "OFFERING"

    def action_pause(self, a: "Agent") -> None:
        """R1322: an offering agent stops where it is; a sweeping one remembers where it stopped."""
        if a.modules["motion"] == "SWEEPING":
            a.mem["resume"] = a.position

    def event_reach_resume_point(self, a: "Agent") -> bool:
        """R1305: the returning agent stands where its sweep was suspended."""
        return a.position == a.mem["resume"]

    def action_resume_sweep(self, a: "Agent") -> None:
        """R1305: the sweep continues toward the waypoint it was heading for."""
        a.mem["resume"] = None

    def event_next_object(self, a: "Agent") -> bool:
        return True

    def event_back_off(self, a: "Agent") -> bool:
        return True

    def event_resume_search(self, a: "Agent") -> bool:
        return True

    def event_search_finished(self, a: "Agent") -> bool:
        return True

    def _own_stamp(self, a: "Agent"):
        return compute_request_stamp(a.mem["queue"][0][0], a.id)

    def _backing_off(self, a: "Agent") -> bool:
        """R1331-R1332: whether the agent must not (re)request help for its own object now."""
        m = a.mem
        if not m["queue"]:
            return False
        if self.scheme == "priority":
            return is_outranked(self._own_stamp(a), (s for s, _ in m["held"].values()))
        if self.scheme == "timeout":
            return m["backoff_until"] is not None and self.engine.step_no < m["backoff_until"]
        return False

    def guard_may_take_own_object(self, a: "Agent") -> bool:
        """R1306: the agent handles its own found objects first, one at a time, in found order."""
        return bool(a.mem["queue"]) and not self._backing_off(a)

    def guard_is_backing_off(self, a: "Agent") -> bool:
        """R1331-R1332: an own object waits while the scheme says to back off."""
        return bool(a.mem["queue"]) and self._backing_off(a)

    def guard_sweep_unfinished(self, a: "Agent") -> bool:
        """R1305: with no own object left, an agent whose sweep is unfinished returns to it."""
        return not a.mem["queue"] and a.waypoint < len(a.path)

    def guard_sweep_finished(self, a: "Agent") -> bool:
        """R1307: with no own object left and the sweep finished, the agent is idle."""
        return not a.mem["queue"] and a.waypoint >= len(a.path)

    def action_take_own_object(self, a: "Agent") -> None:
        """R1306: the first own object in the queue becomes the agent's target."""
        key = a.mem["queue"][0][1]
        a.mem["job"] = {"kind": "own", "key": key, "requester": a.id, "attempt": None}
        a.target = key

    def action_take_partner_object(self, a: "Agent") -> None:
        """R1324: an accepted partner suspends its own work and heads for the requester's object."""
        a.target = a.mem["job"]["key"]

    def event_accepted(self, a: "Agent") -> bool:
        """R1324: the comm module has made the agent a partner."""
        job = a.mem["job"]
        return job is not None and job["kind"] == "partner"

    def event_released(self, a: "Agent") -> bool:
        """R1323: the offer was answered without a partnership."""
        return a.modules["comm"] != "OFFERING" and a.mem["job"] is None

    def event_dismissed(self, a: "Agent") -> bool:
        """R1331-R1332: the group the agent worked for was dissolved before the lift."""
        return a.mem["job"] is None

    def action_leave(self, a: "Agent") -> None:
        """R1331-R1332: the agent stops waiting for (or heading to) the object."""
        if a.modules["motion"] == "WAITING":
            self.process_unjoin(a)
        a.target = None

    def event_backoff_over(self, a: "Agent") -> bool:
        """R1331-R1332: the scheme no longer holds the agent's own object back."""
        return not self._backing_off(a)

    def action_release(self, a: "Agent") -> None:
        """R1306, R1325, R1340: delivered; the finder counts it; each carrier returns to its work."""
        m = a.mem
        self.process_delivery(a)
        job = m["job"]
        if job["kind"] == "own":
            m["queue"].pop(0)
            m["delivered"] += 1
            m["unreported"].append(a.target)
            m["request"] = None
        m["job"] = None
        a.target = None

    def event_task_done(self, a: "Agent") -> bool:
        """R1340: the agent knows every object has been delivered."""
        return is_task_done(self.n, a.mem["found_counts"], a.mem["delivered"])

    def action_finish(self, a: "Agent") -> None:
        """R1341: the agent enters FINISH; that step is its cost."""
        a.finish_step = self.engine.step_no

    def activity_return_to_sweep(self, a: "Agent") -> None:
        """R1305: move toward the point where the sweep was suspended."""
        self.engine.move_agent(a, a.mem["resume"])

    # -- comm module (R1313, R1320-R1340) ----------------------------------------------------
    def event_delivery_made(self, a: "Agent") -> bool:
        return bool(a.mem["unreported"])

    def action_broadcast_delivered(self, a: "Agent") -> None:
        """R1340: a finder broadcasts each delivery of its own objects."""
        for key in a.mem["unreported"]:
            self.engine.send(a, "delivered", {"object": key})
        a.mem["unreported"] = []

    def event_comm_search_complete(self, a: "Agent") -> bool:
        return a.modules["search"] == "DONE"

    def guard_search_unannounced(self, a: "Agent") -> bool:
        return a.mem["search_end"] is None

    def action_broadcast_search_done(self, a: "Agent") -> None:
        """R1340: the end of the search is broadcast with the number of objects found."""
        m = a.mem
        m["search_end"] = self.engine.step_no
        m["found_counts"][a.id] = m["found"]
        self.engine.send(a, "search_done", {"step": self.engine.step_no, "found": m["found"]})

    def event_stale_offer(self, a: "Agent") -> bool:
        return bool(a.mem["offers_in"])

    def action_release_stale_offers(self, a: "Agent") -> None:
        """R1323: an offer to a request that is no longer open is released."""
        for sender, attempt, _ in a.mem["offers_in"]:
            self.engine.send(a, "release", {"attempt": attempt}, recipients=(sender,))
        a.mem["offers_in"] = []

    def event_comm_task_done(self, a: "Agent") -> bool:
        return a.modules["motion"] == "FINISH"

    def event_request_due(self, a: "Agent") -> bool:
        """R1320: the agent works on an own object that needs more than one agent and has no request."""
        m = a.mem
        job = m["job"]
        return job is not None and job["kind"] == "own" and m["request"] is None and job["key"][4] > 1

    def action_broadcast_request(self, a: "Agent") -> None:
        """R1320-R1321: broadcast a help request; the offer window closes 2 latencies later."""
        m = a.mem
        key = m["job"]["key"]
        attempt = m["next_attempt"]
        m["next_attempt"] += 1
        stamp = compute_request_stamp(m["queue"][0][0], a.id)
        m["job"]["attempt"] = attempt
        now = self.engine.step_no
        m["request"] = {"attempt": attempt, "stamp": stamp, "sent": now, "window_end": now + 2 * self.latency,
                        "window_done": False, "need": key[4] - 1, "partners": []}
        self.engine.send(a, "help", {"object": key, "stamp": stamp, "attempt": attempt})

    def event_offer_due(self, a: "Agent") -> bool:
        return bool(a.mem["held"])

    def guard_is_free(self, a: "Agent") -> bool:
        """R1322: only an agent working for nobody but itself may offer."""
        return a.modules["motion"] in FREE_MOTION

    def action_send_offer(self, a: "Agent") -> None:
        """R1322: offer to the held request of highest priority, stating where the agent stands."""
        m = a.mem
        requester = compute_offer_choice(m["held"])
        attempt = m["held"][requester][1]
        m["offer"] = (requester, attempt)
        self.engine.send(a, "offer", {"attempt": attempt, "position": a.position}, recipients=(requester,))

    def get_wanted_answer(self, a: "Agent") -> tuple | None:
        """R1324: the (sender, attempt) of the answer the agent waits for: its offer's, or its partnership's."""
        m = a.mem
        return m["offer"] if m["offer"] is not None else (
            (m["job"]["requester"], m["job"]["attempt"]) if m["job"] and m["job"]["kind"] == "partner" else None)

    def _answer(self, a: "Agent", kind: str) -> bool:
        m = a.mem
        if not m["answers"]:
            return False
        want = self.get_wanted_answer(a)
        sender, got, attempt, _ = m["answers"][0]
        if want != (sender, attempt):
            raise InterpreterBug(f"agent {a.id}: {got} from {sender} attempt {attempt} matches nothing ({want})")
        return got == kind

    def event_comm_accepted(self, a: "Agent") -> bool:
        return self._answer(a, "accept")

    def event_comm_released(self, a: "Agent") -> bool:
        return self._answer(a, "release")

    def action_become_partner(self, a: "Agent") -> None:
        """R1324: accepted: the agent joins the requester's group."""
        m = a.mem
        sender, _, attempt, key = m["answers"].pop(0)
        m["offer"] = None
        m["job"] = {"kind": "partner", "key": key, "requester": sender, "attempt": attempt}

    def action_drop_request(self, a: "Agent") -> None:
        """R1323: released: the offer ends; the request it answered is no longer held."""
        m = a.mem
        sender, _, attempt, _ = m["answers"].pop(0)
        m["offer"] = None
        if m["held"].get(sender, (None, None))[1] == attempt:
            del m["held"][sender]

    def event_comm_dismissed(self, a: "Agent") -> bool:
        return self._answer(a, "release")

    def action_quit_group(self, a: "Agent") -> None:
        """R1331-R1332: a partner released by its requester returns to its own work."""
        a.mem["answers"].pop(0)
        a.mem["job"] = None

    def event_job_over(self, a: "Agent") -> bool:
        """R1325, R2059: the delivery ended the partnership (PARTNER) or the own request (GROUPED, REQUESTING)."""
        m = a.mem
        if a.modules["comm"] in ("GROUPED", "REQUESTING"):
            return m["request"] is None
        return m["job"] is None or m["job"]["kind"] != "partner"

    def guard_is_short(self, a: "Agent") -> bool:
        """R1331-R1332: a request can be abandoned only while it still lacks partners."""
        r = a.mem["request"]
        return len(r["partners"]) < r["need"]

    def event_outranked(self, a: "Agent") -> bool:
        """R1331: under ``priority`` a requester hears a request of higher priority."""
        return self.scheme == "priority" and is_outranked(a.mem["request"]["stamp"],
                                                          (s for s, _ in a.mem["held"].values()))

    def event_timed_out(self, a: "Agent") -> bool:
        """R1332: under ``timeout`` the request has been open ``timeout`` steps."""
        return self.scheme == "timeout" and self.engine.step_no >= a.mem["request"]["sent"] + self.timeout

    def action_abandon_request(self, a: "Agent") -> None:
        """R1331-R1332: release the partners and pending offerers, close the request, back off."""
        m = a.mem
        r = m["request"]
        for p in r["partners"]:
            self.engine.send(a, "release", {"attempt": r["attempt"]}, recipients=(p,))
        self.action_release_stale_offers(a)
        self.engine.send(a, "closed", {"attempt": r["attempt"]})
        key = m["job"]["key"]
        if self.scheme == "timeout":
            k = m["timeouts"][key] = m["timeouts"].get(key, 0) + 1
            m["backoff_until"] = self.engine.step_no + compute_backoff(a.id, k, self.backoff)
        m["request"] = None
        m["job"] = None

    def event_window_closed(self, a: "Agent") -> bool:
        r = a.mem["request"]
        return not r["window_done"] and self.engine.step_no >= r["window_end"]

    def action_select_partners(self, a: "Agent") -> None:
        """R1323: accept the offerers closest to the object, release the others."""
        m = a.mem
        r = m["request"]
        key = m["job"]["key"]
        current = [(s, pos) for s, att, pos in m["offers_in"] if att == r["attempt"]]
        stale = [(s, att) for s, att, _ in m["offers_in"] if att != r["attempt"]]
        chosen, rest = compute_partner_selection(current, (key[0], key[1]), r["need"],
                                                 self.engine.scenario.moves)
        for s in chosen:
            self.engine.send(a, "accept", {"attempt": r["attempt"], "object": key}, recipients=(s,))
        for s in rest:
            self.engine.send(a, "release", {"attempt": r["attempt"]}, recipients=(s,))
        for s, att in stale:
            self.engine.send(a, "release", {"attempt": att}, recipients=(s,))
        r["partners"] = chosen
        r["window_done"] = True
        m["offers_in"] = []

    def event_late_offer(self, a: "Agent") -> bool:
        return a.mem["request"]["window_done"] and bool(a.mem["offers_in"])

    def action_take_late_offers(self, a: "Agent") -> None:
        """R1323: after the window, offers are accepted in arrival order while partners are lacking."""
        m = a.mem
        r = m["request"]
        key = m["job"]["key"]
        for s, att, _ in m["offers_in"]:
            if att == r["attempt"] and len(r["partners"]) < r["need"]:
                r["partners"].append(s)
                self.engine.send(a, "accept", {"attempt": att, "object": key}, recipients=(s,))
            else:
                self.engine.send(a, "release", {"attempt": att}, recipients=(s,))
        m["offers_in"] = []

    def event_group_complete(self, a: "Agent") -> bool:
        r = a.mem["request"]
        return r["window_done"] and len(r["partners"]) == r["need"]

    def action_close_request(self, a: "Agent") -> None:
        """R1323: with enough partners the request is closed: everyone stops holding it."""
        self.engine.send(a, "closed", {"attempt": a.mem["request"]["attempt"]})

    # -- reporting ---------------------------------------------------------------------------
    def agent_view(self, a: "Agent") -> dict:
        world = self.engine.object_by_key
        target = world[a.target].id if a.target is not None else None
        return {"id": a.id, "position": list(a.position), "state": self.engine.state_of(a.modules),
                "modules": dict(sorted(a.modules.items())), "target": target,
                "queue": [world[k].id for _, k in a.mem["queue"]], "waypoint": a.waypoint}

    def agent_summary(self, a: "Agent") -> dict:
        world = self.engine.object_by_key
        return {"objects": [world[k].id for k in a.mem["own_objects"]], "search_end": a.mem["search_end"]}

    def run_summary(self) -> dict:
        ends = [a.mem["search_end"] for a in self.engine.agents]
        return {"search_time": max(ends) if all(e is not None for e in ends) else None,
                "coordination_start": None, "coordination_end": None, "deadlock_scheme": self.scheme}

    # -- liveness (R1335) --------------------------------------------------------------------
    def is_active(self, a: "Agent") -> bool:
        """R1335: an agent that moves, awaits a timer, or can act on what it knows is active."""
        motion, comm, m = a.modules["motion"], a.modules["comm"], a.mem
        if motion in ("SWEEPING", "RETURNING", "HELPING", "MOVING"):
            return True
        if comm == "REQUESTING" and (not m["request"]["window_done"] or self.scheme == "timeout"):
            return True
        if motion == "BACKOFF" and self.scheme == "timeout":
            return True
        if motion == "IDLE" and self.event_task_done(a):
            return True
        if comm == "LISTENING" and m["held"] and motion in FREE_MOTION:
            return True  # it offers in its next comm run (became free after its comm module ran)
        return False

    def detect_deadlock(self) -> dict | None:
        """R1335: nothing in flight and no agent active: report the wait-for cycle."""
        e = self.engine
        if e.pending or e.step_no == 0:
            return None
        live = [a for a in e.agents if a.modules["motion"] != "FINISH"]
        if not live or any(self.is_active(a) for a in live):
            return None
        groups: dict[int, set[int]] = {}
        blocked_by: dict[int, int] = {}
        for a in live:
            if a.modules["comm"] == "REQUESTING":
                groups[a.id] = {a.id, *a.mem["request"]["partners"]}
                blocked_by[a.id] = a.id
            elif a.modules["comm"] == "PARTNER":
                blocked_by[a.id] = a.mem["job"]["requester"]
        graph = compute_wait_for_graph(groups, blocked_by)
        world = e.object_by_key
        return {
            "cycle": compute_deadlock_cycle(graph),
            "wait_for": sorted([u, v] for u, v in graph.edges),
            "waiting": [{"agent": a.id, "state": a.state(e.protocol),
                         "target": world[a.target].id if a.target is not None else None} for a in live],
        }
