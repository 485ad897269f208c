"""The HCP model for the checker (SPEC.md R1701, chapter 13 R1301-R1350).

HCP's tables (HCP_SEARCH, HCP_MOTION, HCP_COMM) interpreted with bindings written from chapter
13's rules and the decision functions of ``ostlab.spec.hcp``; the channel, the step phases, the
physics and the exploration are CCPModel's.  All HCP knowledge lives in the agent's ``extra``.
"""

from __future__ import annotations

from ..spec.errors import InputError
from ..spec.hcp import (
    DEADLOCK_SCHEMES,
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
from ..spec.scenario import Scenario
from ..spec.world import compute_step_toward
from ._model import CCPModel, ModelViolation

__all__ = ["HCPModel"]

#: R1322: motion states in which an agent may offer help.
FREE_MOTION = ("SWEEPING", "RETURNING", "IDLE", "BACKOFF")


class HCPModel(CCPModel):
    """R1301-R1350 as a nondeterministic transition system, with a deadlock scheme (R1330)."""

    protocol_name = "hcp"
    filing_commutes = False  # R1718 (b): offers and answers are kept in arrival order
    deadlock_schemes = DEADLOCK_SCHEMES

    def __init__(self, scenario: Scenario, max_delay: int, latency: int | None = None, deadlock: str = "priority",
                 timeout: int | None = None, backoff: int | None = None):
        super().__init__(scenario, max_delay, latency)
        if deadlock not in DEADLOCK_SCHEMES:
            raise InputError(f"unknown scheme {deadlock!r}; known: {', '.join(DEADLOCK_SCHEMES)}", field="--deadlock")
        self.scheme = deadlock
        self.timeout = get_default_timeout(scenario) if timeout is None else timeout
        self.backoff = get_default_backoff(scenario) if backoff is None else backoff
        self.budget = (compute_hcp_step_budget(scenario, self.timeout, self.backoff) if deadlock == "timeout"
                       else compute_hcp_step_budget(scenario))

    def initial_extra(self) -> dict:
        return {"queue": (), "found": 0, "resume": None, "job": None, "request": None, "next_attempt": 0,
                "timeouts": (), "backoff_until": None, "held": (), "offer": None, "answers": (), "offers_in": (),
                "unreported": (), "found_counts": (), "delivered": 0}

    # -- helpers on the frozen knowledge ----------------------------------------------------------
    @staticmethod
    def _held(a) -> dict:
        return {r: (s, att) for r, s, att in a.extra["held"]}

    @staticmethod
    def _set_held(a, held: dict) -> None:
        a.extra["held"] = tuple(sorted((r, s, att) for r, (s, att) in held.items()))

    @staticmethod
    def _request(a) -> dict | None:
        r = a.extra["request"]
        return None if r is None else dict(r)

    @staticmethod
    def _set_request(a, r: dict | None) -> None:
        a.extra["request"] = None if r is None else tuple(sorted(r.items()))

    @staticmethod
    def _job(a) -> dict | None:
        j = a.extra["job"]
        return None if j is None else dict(j)

    @staticmethod
    def _set_job(a, j: dict | None) -> None:
        a.extra["job"] = None if j is None else tuple(sorted(j.items()))

    def _payload_json(self, kind: str, payload: tuple) -> dict:
        if kind == "help":
            return {"object": payload[0], "stamp": list(payload[1]), "attempt": payload[2]}
        if kind in ("closed", "release"):
            return {"attempt": payload[0]}
        if kind == "offer":
            return {"attempt": payload[0], "position": list(payload[1])}
        if kind == "accept":
            return {"attempt": payload[0], "object": payload[1]}
        if kind == "delivered":
            return {"object": payload[0]}
        if kind == "search_done":
            return {"step": payload[0], "found": payload[1]}
        return {}

    def _file(self, c: dict, m: tuple) -> None:
        """R1313: each message kind is filed into the recipient's knowledge."""
        sent, kind, sender, r, payload, group = m
        a = c["agents"][r]
        x = a.extra
        if kind == "help":
            held = self._held(a)
            held[sender] = (payload[1], payload[2])
            self._set_held(a, held)
        elif kind == "closed":
            held = self._held(a)
            if held.get(sender, (None, None))[1] == payload[0]:
                del held[sender]
            self._set_held(a, held)
        elif kind == "offer":
            x["offers_in"] = x["offers_in"] + ((sender, payload[0], payload[1]),)
        elif kind in ("accept", "release"):
            x["answers"] = x["answers"] + ((sender, kind, payload[0], payload[1] if kind == "accept" else None),)
        elif kind == "delivered":
            x["delivered"] += 1
        elif kind == "search_done":
            x["found_counts"] = tuple(sorted({**dict(x["found_counts"]), sender: payload[1]}.items()))
        if self.rec is not None:
            self._emit(c, "message_delivered", {"id": self._ids[(sent, kind, sender, payload, group)], "kind": kind,
                                                "from": sender, "to": r})

    # -- search (R1304-R1305, R1311) ----------------------------------------------------------------
    def _sense(self, c, a) -> None:
        super()._sense(c, a)
        if a.modules[2] != "SWEEPING":
            a.sensed = ()

    def guard_is_sweeping(self, c, a) -> bool:
        return a.modules[2] == "SWEEPING"

    def action_record_found(self, c, a) -> None:
        a.unfound = tuple(i for i in a.unfound if i not in a.sensed)
        for i in a.sensed:
            a.extra["queue"] = a.extra["queue"] + ((c["t"], i),)
            a.extra["found"] += 1
            self._emit(c, "object", {"object": i, "event": "found", "agents": [a.id],
                                     "position": list(self.objects[i].location)})
        a.sensed = ()

    # -- motion (R1305-R1307, R1312, R1324-R1325) ---------------------------------------------------
    def event_motion_object_found(self, c, a) -> bool:
        return bool(a.extra["queue"])

    def action_suspend_sweep(self, c, a) -> None:
        a.extra["resume"] = a.pos

    def event_offer_sent(self, c, a) -> bool:
        return a.modules[1] == "OFFERING"

    def action_pause(self, c, a) -> None:
        if a.modules[2] == "SWEEPING":
            a.extra["resume"] = a.pos

    def event_reach_resume_point(self, c, a) -> bool:
        return a.pos == a.extra["resume"]

    def action_resume_sweep(self, c, a) -> None:
        a.extra["resume"] = None

    def event_back_off(self, c, a) -> bool:
        return True

    def event_resume_search(self, c, a) -> bool:
        return True

    def event_search_finished(self, c, a) -> bool:
        return True

    def _backing_off(self, c, a) -> bool:
        """R1331-R1332: whether the agent must not (re)request help for its own object now."""
        q = a.extra["queue"]
        if not q:
            return False
        if self.scheme == "priority":
            return is_outranked(compute_request_stamp(q[0][0], a.id), (s for s, _ in self._held(a).values()))
        if self.scheme == "timeout":
            until = a.extra["backoff_until"]
            return until is not None and c["t"] < until
        return False

    def guard_may_take_own_object(self, c, a) -> bool:
        return bool(a.extra["queue"]) and not self._backing_off(c, a)

    def guard_is_backing_off(self, c, a) -> bool:
        return bool(a.extra["queue"]) and self._backing_off(c, a)

    def guard_sweep_unfinished(self, c, a) -> bool:
        return not a.extra["queue"] and a.waypoint < len(self.paths[a.id])

    def guard_sweep_finished(self, c, a) -> bool:
        return not a.extra["queue"] and a.waypoint >= len(self.paths[a.id])

    def action_take_own_object(self, c, a) -> None:
        obj = a.extra["queue"][0][1]
        self._set_job(a, {"kind": "own", "key": obj, "requester": a.id, "attempt": None})
        a.target = obj

    def action_take_partner_object(self, c, a) -> None:
        a.target = self._job(a)["key"]

    def event_accepted(self, c, a) -> bool:
        job = self._job(a)
        return job is not None and job["kind"] == "partner"

    def event_released(self, c, a) -> bool:
        return a.modules[1] != "OFFERING" and a.extra["job"] is None

    def event_dismissed(self, c, a) -> bool:
        return a.extra["job"] is None

    def action_leave(self, c, a) -> None:
        if a.modules[2] == "WAITING":
            c["committed"][a.target] -= 1
        a.target = None

    def event_backoff_over(self, c, a) -> bool:
        return not self._backing_off(c, a)

    def action_release(self, c, a) -> None:
        """R1306, R1325, R1340: delivered; the finder counts it; each carrier returns to its work."""
        obj = c["objects"][a.target]
        if not obj[3]:
            obj[3] = True
            self._emit_delivered(c, a, obj)
        c["committed"][a.target] -= 1
        job = self._job(a)
        if job["kind"] == "own":
            a.extra["queue"] = a.extra["queue"][1:]
            a.extra["delivered"] += 1
            a.extra["unreported"] = a.extra["unreported"] + (a.target,)
            self._set_request(a, None)
        self._set_job(a, None)
        a.target = None

    def event_task_done(self, c, a) -> bool:
        return is_task_done(self.n, dict(a.extra["found_counts"]), a.extra["delivered"])

    def _move(self, c: dict) -> None:
        for a in c["agents"]:
            if a.modules[2] == "RETURNING":  # R1305: walk back to the resume point
                a.pos = compute_step_toward(a.pos, a.extra["resume"], self.scenario.moves)
        super()._move(c)

    def _check_time(self, c, i, carriers, which) -> None:
        return None  # HCP makes no schedule, so no predicted times (R1705's timing is CCP's)

    # -- comm (R1313, R1320-R1340) ----------------------------------------------------------------
    def event_delivery_made(self, c, a) -> bool:
        return bool(a.extra["unreported"])

    def action_broadcast_delivered(self, c, a) -> None:
        for obj in a.extra["unreported"]:
            self._send(c, a, "delivered", (obj,))
        a.extra["unreported"] = ()

    def guard_search_unannounced(self, c, a) -> bool:
        return a.search_end is None

    def action_broadcast_search_done(self, c, a) -> None:
        a.search_end = c["t"]
        a.extra["found_counts"] = tuple(sorted({**dict(a.extra["found_counts"]), a.id: a.extra["found"]}.items()))
        self._send(c, a, "search_done", (c["t"], a.extra["found"]))

    def event_stale_offer(self, c, a) -> bool:
        return bool(a.extra["offers_in"])

    def action_release_stale_offers(self, c, a) -> None:
        for sender, attempt, _ in a.extra["offers_in"]:
            self._send(c, a, "release", (attempt,), [sender])
        a.extra["offers_in"] = ()

    def event_comm_task_done(self, c, a) -> bool:
        return a.modules[2] == "FINISH"

    def event_request_due(self, c, a) -> bool:
        job = self._job(a)
        return (job is not None and job["kind"] == "own" and a.extra["request"] is None
                and self.objects[job["key"]].agents_needed > 1)

    def action_broadcast_request(self, c, a) -> None:
        job = self._job(a)
        obj = job["key"]
        attempt = a.extra["next_attempt"]
        a.extra["next_attempt"] += 1
        stamp = compute_request_stamp(a.extra["queue"][0][0], a.id)
        job["attempt"] = attempt
        self._set_job(a, job)
        now = c["t"]
        self._set_request(a, {"attempt": attempt, "stamp": stamp, "sent": now, "window_end": now + 2 * self.latency,
                              "window_done": False, "need": self.objects[obj].agents_needed - 1, "partners": ()})
        self._send(c, a, "help", (obj, stamp, attempt))

    def event_offer_due(self, c, a) -> bool:
        return bool(a.extra["held"])

    def guard_is_free(self, c, a) -> bool:
        return a.modules[2] in FREE_MOTION

    def action_send_offer(self, c, a) -> None:
        held = self._held(a)
        requester = compute_offer_choice(held)
        attempt = held[requester][1]
        a.extra["offer"] = (requester, attempt)
        self._send(c, a, "offer", (attempt, a.pos), [requester])

    def _answer(self, c, a, kind: str) -> bool:
        answers = a.extra["answers"]
        if not answers:
            return False
        sender, got, attempt, _ = answers[0]
        job = self._job(a)
        want = a.extra["offer"] if a.extra["offer"] is not None else (
            (job["requester"], job["attempt"]) if job and job["kind"] == "partner" else None)
        if want != (sender, attempt):
            self._flag("safety", f"agent {a.id} got {got} from {sender} (attempt {attempt}) answering nothing "
                                 f"it offered ({want})", (a.id, sender))
            return False
        return got == kind

    def event_comm_accepted(self, c, a) -> bool:
        return self._answer(c, a, "accept")

    def event_comm_released(self, c, a) -> bool:
        return self._answer(c, a, "release")

    def event_comm_dismissed(self, c, a) -> bool:
        return self._answer(c, a, "release")

    def action_become_partner(self, c, a) -> None:
        sender, _, attempt, obj = a.extra["answers"][0]
        a.extra["answers"] = a.extra["answers"][1:]
        a.extra["offer"] = None
        self._set_job(a, {"kind": "partner", "key": obj, "requester": sender, "attempt": attempt})

    def action_drop_request(self, c, a) -> None:
        sender, _, attempt, _ = a.extra["answers"][0]
        a.extra["answers"] = a.extra["answers"][1:]
        a.extra["offer"] = None
        held = self._held(a)
        if held.get(sender, (None, None))[1] == attempt:
            del held[sender]
        self._set_held(a, held)

    def action_quit_group(self, c, a) -> None:
        a.extra["answers"] = a.extra["answers"][1:]
        self._set_job(a, None)

    def event_job_over(self, c, a) -> bool:
        if a.modules[1] in ("GROUPED", "REQUESTING"):  # R1325, R2059
            return a.extra["request"] is None
        job = self._job(a)
        return job is None or job["kind"] != "partner"

    def guard_is_short(self, c, a) -> bool:
        r = self._request(a)
        return len(r["partners"]) < r["need"]

    def event_outranked(self, c, a) -> bool:
        return self.scheme == "priority" and is_outranked(self._request(a)["stamp"],
                                                          (s for s, _ in self._held(a).values()))

    def event_timed_out(self, c, a) -> bool:
        return self.scheme == "timeout" and c["t"] >= self._request(a)["sent"] + self.timeout

    def action_abandon_request(self, c, a) -> None:
        r = self._request(a)
        for p in r["partners"]:
            self._send(c, a, "release", (r["attempt"],), [p])
        self.action_release_stale_offers(c, a)
        self._send(c, a, "closed", (r["attempt"],))
        obj = self._job(a)["key"]
        if self.scheme == "timeout":
            timeouts = dict(a.extra["timeouts"])
            k = timeouts[obj] = timeouts.get(obj, 0) + 1
            a.extra["timeouts"] = tuple(sorted(timeouts.items()))
            a.extra["backoff_until"] = c["t"] + compute_backoff(a.id, k, self.backoff)
        self._set_request(a, None)
        self._set_job(a, None)

    def event_window_closed(self, c, a) -> bool:
        r = self._request(a)
        return not r["window_done"] and c["t"] >= r["window_end"]

    def action_select_partners(self, c, a) -> None:
        r = self._request(a)
        obj = self._job(a)["key"]
        current = [(s, pos) for s, att, pos in a.extra["offers_in"] if att == r["attempt"]]
        stale = [(s, att) for s, att, _ in a.extra["offers_in"] if att != r["attempt"]]
        chosen, rest = compute_partner_selection(current, self.objects[obj].location, r["need"], self.scenario.moves)
        for s in chosen:
            self._send(c, a, "accept", (r["attempt"], obj), [s])
        for s in rest:
            self._send(c, a, "release", (r["attempt"],), [s])
        for s, att in stale:
            self._send(c, a, "release", (att,), [s])
        r["partners"], r["window_done"] = tuple(chosen), True
        self._set_request(a, r)
        a.extra["offers_in"] = ()

    def event_late_offer(self, c, a) -> bool:
        return self._request(a)["window_done"] and bool(a.extra["offers_in"])

    def action_take_late_offers(self, c, a) -> None:
        r = self._request(a)
        obj = self._job(a)["key"]
        partners = list(r["partners"])
        for s, att, _ in a.extra["offers_in"]:
            if att == r["attempt"] and len(partners) < r["need"]:
                partners.append(s)
                self._send(c, a, "accept", (att, obj), [s])
            else:
                self._send(c, a, "release", (att,), [s])
        r["partners"] = tuple(partners)
        self._set_request(a, r)
        a.extra["offers_in"] = ()

    def event_group_complete(self, c, a) -> bool:
        r = self._request(a)
        return r["window_done"] and len(r["partners"]) == r["need"]

    def action_close_request(self, c, a) -> None:
        self._send(c, a, "closed", (self._request(a)["attempt"],))

    # -- liveness and deadlock (R1335) ------------------------------------------------------------
    def _is_live(self, c, a) -> bool:
        motion, comm = a.modules[2], a.modules[1]
        if motion in ("SWEEPING", "RETURNING", "HELPING", "MOVING", "DECISION"):
            return True
        r = self._request(a)
        if comm == "REQUESTING" and r is not None and (not r["window_done"] or self.scheme == "timeout"):
            return True
        if motion == "BACKOFF" and self.scheme == "timeout":
            return True
        # (beyond R1335) knowledge an agent has not acted on yet: answers and offers to process, or a
        # held request it will offer to now that it is free (found by this checker, see chapter 17)
        if a.extra["answers"] or a.extra["offers_in"]:
            return True
        if comm == "LISTENING" and a.extra["held"] and motion in FREE_MOTION:
            return True
        return motion == "IDLE" and self.event_task_done(c, a)

    def is_terminal(self, state: tuple):
        end = super().is_terminal(state)
        if isinstance(end, ModelViolation) and end.kind == "deadlock":
            c = self.thaw(state)
            groups, blocked = {}, {}
            for a in c["agents"]:
                if a.modules[2] == "FINISH":
                    continue
                if a.modules[1] == "REQUESTING":
                    groups[a.id] = {a.id, *self._request(a)["partners"]}
                    blocked[a.id] = a.id
                elif a.modules[1] == "PARTNER":
                    blocked[a.id] = self._job(a)["requester"]
            cycle = compute_deadlock_cycle(compute_wait_for_graph(groups, blocked))
            return ModelViolation("deadlock", f"wait-for cycle {cycle}: {end.message}", end.agents)
        return end
