"""The rules every event stream and trace file must satisfy, checked on their own (CONFORMANCE.md R1863-R1872).

The run level's ``valid`` verdict (R1815) accepts a trace that is not the reference's only when it
breaks none of these rules.  Each check returns violations as one-line strings that begin with
the rule they break (``"R503: ..."``), so a test can tell that a trace was refused for the right
reason.  Nothing here runs protocol logic: the checks read the events, the scenario and the spec's
tables, and recompute the move phase's kinematics (TRACE.md R1215).

>>> check_messages([("message_sent", 0, {"step": 0, "id": 0, "kind": "found", "from": 0, "to": [1],
...                  "deliver_at": 2, "payload": {}})], latency=1, n_agents=2, steps=5)[0]
'R503: step 0: message 0 is due at step 2, expected 1 (sent at 0 + latency 1)'
"""

from __future__ import annotations

import copy
import os
from types import SimpleNamespace
from typing import Any, Iterable

from ..spec.events import (
    TOPIC_DECISION,
    TOPIC_DELIVERED,
    TOPIC_FSA,
    TOPIC_KEYFRAME,
    TOPIC_OBJECT,
    TOPIC_SCHEDULE,
    TOPIC_SENT,
    TOPIC_SUMMARY,
)
from ..spec.errors import InputError
from ..spec.jsontext import parse_json_text
from ..spec.machines import get_protocol, is_records_match

__all__ = [
    "check_stream",
    "check_record_shapes",
    "check_messages",
    "check_keyframes",
    "check_step_order",
    "check_summary",
    "check_records",
    "check_priority",
    "check_abandon_order",
    "check_lifts",
    "check_window_close",
    "check_task_done",
    "check_trace_file",
    "RULES_CHECKED",
]

Event = tuple[str, int, dict]
_MODULES = ("search", "motion", "comm")
#: The rules a non-exact trace is checked against besides R1815's (R1864): what ``valid`` means.
RULES_CHECKED = ("R404", "R501", "R503", "R1101", "R504", "R605", "R1102", "R1104", "R1105", "R1106", "R1107", "R1108", "R1202", "R1204",
                 "R1205", "R1207", "R1321", "R1326", "R1331", "R803", "R606", "R617", "R1341")


def _cut(out: list[str], limit: int = 20) -> bool:
    return len(out) >= limit


# -- R1101, R1204: each record's shape --------------------------------------------------------------

def _validators() -> dict:
    import json

    import jsonschema

    from ..traces.format import SCHEMA_DIR

    global _VALIDATORS
    if _VALIDATORS is None:
        from ..spec.events import TOPICS

        _VALIDATORS = {t: jsonschema.Draft202012Validator(json.loads((SCHEMA_DIR / f"{t}.json").read_bytes()))
                       for t in TOPICS}
    return _VALIDATORS


_VALIDATORS: dict | None = None


def check_record_shapes(events: Iterable[Event]) -> list[str]:
    """R1101, R1204: every record matches its channel's schema (``spec/schemas/<topic>.json``) and,
    except the summary, has ``step`` equal to the step it is logged in.  The other checks read the
    records' fields, so they run only on a stream that passes this one."""
    validators = _validators()
    out: list[str] = []
    for i, (topic, step, r) in enumerate(events):
        v = validators.get(topic)
        error = next(iter(sorted(v.iter_errors(r), key=lambda e: list(e.absolute_path))), None) if v else None
        if error is not None:
            where = "".join(f"[{q}]" if isinstance(q, int) else f".{q}" for q in error.absolute_path) or "<root>"
            out.append(f"R1204: step {step}, event {i} ({topic}): {where.lstrip('.')}: {error.message[:160]}")
        elif topic != TOPIC_SUMMARY and r.get("step") != step:
            out.append(f"R1101: event {i} ({topic}) logged at step {step} has step {r.get('step')}")
        if _cut(out, 5):
            break
    return out


# -- R503, R504: the channel ------------------------------------------------------------------------

def check_messages(events: Iterable[Event], *, latency: int, n_agents: int, steps: int | None) -> list[str]:
    """R503, R504: messages are numbered 0, 1, ... in send order and due ``latency`` steps after they
    were sent; each (message, recipient) pair is delivered once, in its due step, in (number,
    recipient) order, with the sent message's kind and sender; every message due before the run's
    end is delivered."""
    out: list[str] = []
    sent: dict[int, dict] = {}
    pending: dict[tuple[int, int], int] = {}  # (id, recipient) -> due step
    last_delivery: tuple[int, int, int] | None = None
    for topic, step, r in events:
        if topic == TOPIC_SENT:
            mid = r.get("id")
            if mid != len(sent):
                out.append(f"R504: step {step}: message numbered {mid}, expected {len(sent)} (messages are numbered "
                           f"in send order from 0)")
            if r.get("deliver_at") != step + latency:
                out.append(f"R503: step {step}: message {mid} is due at step {r.get('deliver_at')}, expected "
                           f"{step + latency} (sent at {step} + latency {latency})")
            to = r.get("to")
            if not isinstance(to, list) or to != sorted(set(to)) or r.get("from") in to or \
                    any(not isinstance(j, int) or not 0 <= j < n_agents for j in to):
                out.append(f"R504: step {step}: message {mid} has recipients {to}: other agents, ascending, once each")
                to = []
            sent[mid] = r
            for j in to:
                pending[(mid, j)] = r.get("deliver_at")
        elif topic == TOPIC_DELIVERED:
            mid, j = r.get("id"), r.get("to")
            msg = sent.get(mid)
            if msg is None:
                out.append(f"R504: step {step}: delivers message {mid}, which was never sent")
            elif (mid, j) not in pending:
                out.append(f"R504: step {step}: delivers message {mid} to agent {j}, which is not a recipient "
                           f"still owed it")
            else:
                due = pending.pop((mid, j))
                if due != step:
                    out.append(f"R503: step {step}: message {mid} delivered to agent {j} at step {step}, due at "
                               f"step {due}")
                if (r.get("kind"), r.get("from")) != (msg.get("kind"), msg.get("from")):
                    out.append(f"R504: step {step}: delivery of message {mid} says kind {r.get('kind')} from "
                               f"{r.get('from')}; it was sent as {msg.get('kind')} from {msg.get('from')}")
            here = (step, mid if isinstance(mid, int) else -1, j if isinstance(j, int) else -1)
            if last_delivery is not None and last_delivery[0] == step and here[1:] <= last_delivery[1:]:
                out.append(f"R504: step {step}: message {mid} delivered to agent {j} after message "
                           f"{last_delivery[1]} to agent {last_delivery[2]} (deliveries go in number order, then "
                           f"recipient order)")
            last_delivery = here
        if _cut(out):
            return out
    if steps is not None:
        for (mid, j), due in sorted(pending.items()):
            if isinstance(due, int) and due < steps:
                out.append(f"R503: message {mid} to agent {j} was due at step {due} but never delivered")
                break
    return out


# -- R1102, R1104, R501: what the records say -------------------------------------------------------

#: R1102 (TRACE.md R1215): the motion actions that change an agent's target; every other row keeps it.
TARGET_ACTIONS = ("take_next_object", "take_own_object", "take_partner_object", "release", "leave")


def check_records(events: Iterable[Event], scenario, protocol: str) -> list[str]:
    """R1102, R1104, R501: object events agree with the world (a find at the object's location by one
    agent, once; a pickup there by at least n_i distinct agents, ascending, all targeting it; the
    delivery at the destination by the same agents, after the pickup); a motion row changes its
    agent's ``target`` only through the actions of TARGET_ACTIONS; and the payloads say what the
    events say (``found`` names an object its sender found, ``search_done`` the step it is sent in and
    the sender's number of finds, ``select`` the selection its sender's and recipients' decision of
    that round lists, ``result`` the coordinator's decision of that round)."""
    p = get_protocol(protocol)
    actions = {(t.source, t.event, t.target): t.action for t in p.module("motion").transitions}
    objects = {o.id: o for o in scenario.objects}
    owner_of = {o.id: owner for o, owner in zip(scenario.objects, scenario.object_owners)}  # R402
    out: list[str] = []
    target: dict[int, Any] = {}
    found_by: dict[int, list[int]] = {}
    picked: dict[int, tuple[int, list[int]]] = {}
    delivered: set[int] = set()
    events = list(events)
    decisions: dict[tuple[int, int], list[tuple[int, dict]]] = {}
    for t, s, r in events:
        if t == TOPIC_DECISION:
            decisions.setdefault((r.get("agent"), r.get("round")), []).append((s, r))
    decided: dict[int, list[dict]] = {}  # per agent: its decisions so far, as schedule entries
    told: dict[int, list[dict]] = {}  # per agent: the coordinator's results sent to it so far
    entry = ("object", "agents", "start", "finish")
    adopted: set[tuple[int, int]] = set()
    first_found: dict[int, tuple[int, int]] = {}  # object -> (step, finder) of its first find
    helps_of: dict[int, dict[int, int]] = {}  # HCP requester -> attempt -> object
    announced: dict[tuple[int, int], list[int]] = {}  # (sender, step) -> objects of its found messages
    late_decisions: dict[int, list[tuple[int, dict]]] = {}  # per agent: (event index, decision)
    for i, (t, s, r) in enumerate(events):
        if t == TOPIC_DECISION:
            late_decisions.setdefault(r.get("agent"), []).append((i, r))
    for pos, (topic, step, r) in enumerate(events):
        where = f"step {step}"
        if topic == TOPIC_DECISION:
            decided.setdefault(r.get("agent"), []).append(
                {"object": r.get("opt"), "agents": r.get("assigned"), "start": r.get("start"), "finish": r.get("finish")})
        elif topic == TOPIC_SCHEDULE:
            j = r.get("agent")
            if (j, step) in adopted and protocol != "ccp-batch":  # R1423: ccp-batch reports once more
                out.append(f"R1105: {where}: agent {j} adopts two schedules in one step")
            adopted.add((j, step))
            want = decided.get(j) or told.get(j) or []
            if r.get("schedule") != want:
                out.append(f"R1105: {where}: agent {j}'s schedule {r.get('schedule')} is not the decisions it "
                           f"recorded (or the results it was sent), {want}")
        if topic == TOPIC_FSA and r.get("module") == "motion":
            j = r.get("agent")
            action = actions.get((r.get("from"), r.get("event"), r.get("to")))
            if action not in TARGET_ACTIONS and "target" in r and r["target"] != target.get(j):
                out.append(f"R1102: {where}: agent {j}'s motion row {r.get('from')} --{r.get('event')}--> "
                           f"{r.get('to')} changes its target from {target.get(j)} to {r['target']}; only "
                           f"{', '.join(TARGET_ACTIONS)} do")
            target[j] = r.get("target")
        elif topic == TOPIC_OBJECT:
            oid, ev, agents, pos = r.get("object"), r.get("event"), r.get("agents"), r.get("position")
            o = objects.get(oid)
            if o is None or not isinstance(agents, list):
                out.append(f"R1104: {where}: object event for unknown object {oid!r} or without agents")
                continue
            pos = tuple(pos) if isinstance(pos, list) else pos
            if ev == "found":
                if len(agents) != 1:
                    out.append(f"R1104: {where}: object {oid} found by {agents}, not by one agent")
                    continue
                if pos != o.location:
                    out.append(f"R1104: {where}: object {oid} found at {list(pos)}, its location is {list(o.location)}")
                if owner_of.get(oid) != agents[0]:
                    out.append(f"R404: {where}: agent {agents[0]} finds object {oid}, which lies in agent "
                               f"{owner_of.get(oid)}'s subarea (an agent senses its own subarea only)")
                first_found.setdefault(oid, (step, agents[0]))
                if oid in found_by.setdefault(agents[0], []):
                    out.append(f"R1104: {where}: agent {agents[0]} finds object {oid} a second time")
                found_by[agents[0]].append(oid)
            elif ev == "pickup":
                if oid in picked:
                    out.append(f"R1104: {where}: object {oid} picked up a second time")
                if pos != o.location:
                    out.append(f"R1104: {where}: object {oid} picked up at {list(pos)}, its location is "
                               f"{list(o.location)}")
                if agents != sorted(set(agents)) or len(agents) < o.agents_needed:
                    out.append(f"R1104: {where}: object {oid} picked up by {agents}: at least {o.agents_needed} "
                               f"distinct agents, ascending")
                stray = [j for j in agents if target.get(j) != oid]
                if stray:
                    out.append(f"R1104: {where}: object {oid} picked up by agents {stray}, whose target is not it")
                picked[oid] = (step, agents)
            elif ev == "delivered":
                if oid not in picked or oid in delivered:
                    out.append(f"R1104: {where}: object {oid} delivered without a pickup before, or twice")
                elif agents != picked[oid][1]:
                    out.append(f"R1104: {where}: object {oid} delivered by {agents}, picked up by {picked[oid][1]}")
                if pos != o.destination:
                    out.append(f"R1104: {where}: object {oid} delivered at {list(pos)}, its destination is "
                               f"{list(o.destination)}")
                delivered.add(oid)
            else:
                out.append(f"R1104: {where}: object event {ev!r} is not found, pickup or delivered")
        elif topic == TOPIC_SENT:
            kind, j, pay = r.get("kind"), r.get("from"), r.get("payload")
            if not isinstance(pay, dict):
                out.append(f"R501: {where}: message {r.get('id')} has no payload object")
                continue
            if kind == "found":
                announced.setdefault((j, step), []).append(pay.get("object"))
                if pay.get("object") not in found_by.get(j, []):
                    out.append(f"R501: {where}: agent {j} announces object {pay.get('object')}, which it has not "
                               f"found")
            elif kind == "search_done":
                if pay.get("step") != step:
                    out.append(f"R501: {where}: agent {j}'s search_done says step {pay.get('step')}")
                if pay.get("found") != len(found_by.get(j, [])):
                    out.append(f"R501: {where}: agent {j}'s search_done says it found {pay.get('found')} objects; "
                               f"its found events say {len(found_by.get(j, []))}")
            elif kind == "select":
                rnd = pay.get("round")
                stale = [d.get("round") for s2, d in late_decisions.get(j, []) if s2 > pos and isinstance(rnd, int)
                         and isinstance(d.get("round"), int) and d.get("round") < rnd]
                if stale:  # R705, R1108: close_round reports the decision, then selects for the next round
                    out.append(f"R1108: {where}: agent {j} selects for round {rnd} before it reports its decision "
                               f"of round {stale[0]} (a round's decision comes before the next round's select)")
                for a in sorted(set((r.get("to") or []) + [j])):
                    later = [d for s2, d in decisions.get((a, pay.get("round")), []) if s2 >= step]
                    if not later and any(k[0] == a for k in decisions):
                        out.append(f"R501: {where}: agent {j} selects for round {pay.get('round')}, which agent {a} "
                                   f"never closes")
                        break
                    if later and [j, pay.get("object")] not in later[0].get("selections", []):
                        out.append(f"R501: {where}: agent {j} selects object {pay.get('object')} in round "
                                   f"{pay.get('round')}, but agent {a}'s decision of that round lists "
                                   f"{later[0].get('selections')}")
                        break
            elif kind == "help":  # R1320, R1321: the finder asks, stamped (found step, finder)
                oid = pay.get("object")
                first = first_found.get(oid)
                if first is None or first[1] != j or pay.get("stamp") != [first[0], j]:
                    out.append(f"R1321: {where}: agent {j}'s help for object {oid} has stamp {pay.get('stamp')}; the "
                               f"object was found as {list(first) if first else None} (step, finder)")
                if helps_of.get(j) and pay.get("attempt", -1) <= max(helps_of[j]):
                    out.append(f"R1320: {where}: agent {j}'s help attempt {pay.get('attempt')} does not follow its "
                               f"attempt {max(helps_of[j])}")
                helps_of.setdefault(j, {})[pay.get("attempt")] = oid
            elif kind in ("accept", "closed", "release"):  # R1322, R1323: answers name the requester's attempt
                if pay.get("attempt") not in helps_of.get(j, {}):
                    out.append(f"R1323: {where}: agent {j}'s {kind} names attempt {pay.get('attempt')}, which it "
                               f"never requested")
                elif kind == "accept" and pay.get("object") != helps_of[j][pay.get("attempt")]:
                    out.append(f"R1323: {where}: agent {j} accepts for object {pay.get('object')}; its attempt "
                               f"{pay.get('attempt')} asked for object {helps_of[j][pay.get('attempt')]}")
            elif kind == "offer":  # R1322: an offer goes to one requester, for one of its attempts
                to = r.get("to") or []
                if len(to) != 1 or pay.get("attempt") not in helps_of.get(to[0], {}):
                    out.append(f"R1322: {where}: agent {j}'s offer to {to} names attempt {pay.get('attempt')}, "
                               f"which is no help request of that agent")
            elif kind == "result":
                mine = [d for _, d in decisions.get((j, pay.get("round")), [])]
                want = ({"object": mine[0].get("opt"), "agents": mine[0].get("assigned"), "start": mine[0].get("start"),
                         "finish": mine[0].get("finish")} if mine else None)
                for a in r.get("to") or []:
                    told.setdefault(a, []).append({k: pay.get(k) for k in entry})
                if want is None or any(pay.get(k) != v for k, v in want.items()):
                    out.append(f"R501: {where}: agent {j}'s result of round {pay.get('round')} is "
                               f"{ {k: pay.get(k) for k in ('object', 'agents', 'start', 'finish')} }, its decision "
                               f"says {want}")
        if _cut(out):
            return out
    finds: dict[tuple[int, int], list[int]] = {}
    for topic, step, r in events:
        if topic == TOPIC_OBJECT and r.get("event") == "found" and len(r.get("agents") or []) == 1:
            finds.setdefault((r["agents"][0], step), []).append(r.get("object"))
    if any(k == "found" for k in (r.get("kind") for t, _, r in events if t == TOPIC_SENT)):
        for (j, step), objs in sorted(finds.items()):
            if announced.get((j, step), []) != objs:
                out.append(f"R501: step {step}: agent {j} found objects {objs} and announced "
                           f"{announced.get((j, step), [])}: one found message per find, in that step and order")
                break
    return out


# -- R1106: keyframes --------------------------------------------------------------------------------

#: TRACE.md R1215: the agent fields reconstruction can vouch for.
_AGENT_FIELDS = ("id", "position", "state", "modules", "target", "task_index", "waypoint")


def _view(state: dict) -> dict:
    return {"step": state["step"],
            "agents": [{k: a.get(k) for k in _AGENT_FIELDS} for a in state["agents"]],
            "objects": [{k: o.get(k) for k in ("id", "position", "status")} for o in state["objects"]]}


def _first_difference(a: Any, b: Any, path: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k, "<absent>"), b.get(k, "<absent>"), f"{path}.{k}" if path else k)
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i in range(max(len(a), len(b))):
            d = _first_difference(a[i] if i < len(a) else "<absent>", b[i] if i < len(b) else "<absent>",
                                  f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: expected {a!r}, recorded {b!r}"


def check_keyframes(events: list[Event], scenario, protocol: str, interval: int, steps: int | None,
                    initial: dict | None) -> list[str]:
    """R1106: one keyframe at the start of every step that is a multiple of the interval (step 0 to
    the last step of the run) and at no other step, each equal to the configuration the events
    lead to (TRACE.md R1215: the previous keyframe, the step's events, the move phase's kinematics;
    keyframe 0 is ``initial``, the configuration before the first step)."""
    from ..traces.state import process_move_phase, process_step_events

    out: list[str] = []
    last = steps - 1 if steps is not None else max((s for t, s, _ in events if t != TOPIC_SUMMARY), default=-1)
    by_step: dict[int, list[dict]] = {}
    for topic, step, r in events:
        if topic == TOPIC_KEYFRAME:
            by_step.setdefault(step, []).append(r)
    want = set(range(0, last + 1, interval)) if interval > 0 else set()
    for s in sorted(want - set(by_step)):
        out.append(f"R1106: no keyframe at step {s} (interval {interval})")
        break
    for s in sorted(set(by_step) - want):
        out.append(f"R1106: keyframe at step {s}, which is not a multiple of the interval {interval} within the run")
        break
    for s, ks in sorted(by_step.items()):
        if len(ks) > 1:
            out.append(f"R1106: {len(ks)} keyframes at step {s}")
            break
    if out:
        return out
    p = get_protocol(protocol)
    ctx = SimpleNamespace(protocol=p, motion=p.module("motion"), scenario=scenario, paths=scenario.sweep_paths,
                          objects={o.id: o for o in scenario.objects}, crash_at={})
    state: dict | None = None
    pending: list[tuple[str, dict]] = []
    current = 0
    sense = _Sensing(scenario, protocol, p)

    def advance(to_step: int) -> None:
        nonlocal pending
        while state["step"] < to_step:
            if state["step"] == current:
                out.extend(sense.check(state, pending))
                process_step_events(state, pending, ctx)
                pending = []
            else:
                out.extend(sense.check(state, []))
            if out:
                return
            process_move_phase(state, ctx)
            state["step"] += 1

    try:
        for topic, step, r in events:
            if topic == TOPIC_SUMMARY:
                break
            if state is not None and step != current:
                advance(step)
                if out:
                    return out
                current = step
            if topic == TOPIC_SENT and state is not None and isinstance(r.get("payload"), dict) \
                    and "position" in r["payload"]:
                sender = next((a for a in state["agents"] if a["id"] == r.get("from")), None)
                if sender is not None and list(r["payload"]["position"]) != list(sender["position"]):
                    out.append(f"R501: step {step}: agent {r.get('from')}'s {r.get('kind')} says position "
                               f"{r['payload']['position']}; it stands at {sender['position']}")
                    return out
            if topic == TOPIC_KEYFRAME:
                if state is None:
                    expected = _view(initial) if initial is not None else None
                else:
                    expected = _view(state)
                if expected is not None:
                    diff = _first_difference(expected, _view(r))
                    if diff:
                        out.append(f"R1106: keyframe at step {step} differs from the configuration the events lead "
                                   f"to: {diff}")
                        return out
                kept = {a["id"]: a.get("_resume") for a in state["agents"]} if state else {}
                state = copy.deepcopy(r)
                for a in state["agents"]:
                    a["_resume"] = kept.get(a["id"])
                    a.setdefault("_down", None)
                pending, current = [], step
                continue
            if state is not None:
                pending.append((topic, r))
        if state is not None and state["step"] == current:
            out.extend(sense.check(state, pending))  # the last step's finds
    except (KeyError, TypeError, ValueError, IndexError) as err:
        out.append(f"R1106: the events cannot be replayed onto the keyframes ({type(err).__name__}: {err})")
    return out


class _Sensing:
    """R404, R1304 (CONFORMANCE.md R1882): at the start of each step in which an agent senses (CCP
    family: its search module is not in a final state; HCP: its motion module is SWEEPING), it finds
    exactly the objects of its own subarea within Chebyshev distance r of its position that it has
    not found before, in key order; in any other step it finds nothing."""

    def __init__(self, scenario, protocol: str, p) -> None:
        from ..spec.search import is_sensed

        self.is_sensed = is_sensed
        self.r = scenario.sensor_range
        self.hcp = protocol == "hcp"
        self.final_search = p.module("search").final
        self.objects = {o.id: o for o in scenario.objects}
        self.unfound: dict[int, list] = {j: [] for j in range(scenario.agents)}
        for o, owner in zip(scenario.objects, scenario.object_owners):
            self.unfound[owner].append(o)
        for j in self.unfound:
            self.unfound[j].sort(key=lambda o: o.key)

    def check(self, state: dict, events: list[tuple[str, dict]]) -> list[str]:
        """The violations of one step: ``state`` is the configuration at its start, ``events`` its events."""
        step = state["step"]
        found: dict[int, list] = {}
        for topic, r in events:
            if topic == TOPIC_OBJECT and r.get("event") == "found" and len(r.get("agents") or []) == 1:
                found.setdefault(r["agents"][0], []).append(r.get("object"))
        out: list[str] = []
        for a in state["agents"]:
            j = a["id"]
            if j not in self.unfound:
                continue
            modules = a.get("modules") or {}
            senses = modules.get("motion") == "SWEEPING" if self.hcp else modules.get("search") not in self.final_search
            pos = tuple(a["position"])
            want = [o.id for o in self.unfound[j] if self.is_sensed(pos, o.location, self.r)] if senses else []
            got = found.get(j, [])
            if got != want:
                why = (f"it senses at {list(pos)} (range {self.r}) the unfound objects {want} of its subarea, in key "
                       f"order" if senses else "it does not sense in this step")
                out.append(f"R404: step {step}: agent {j} finds objects {got}; {why}")
                return out
            if want:
                gone = set(want)
                self.unfound[j] = [o for o in self.unfound[j] if o.id not in gone]
        return out


# -- R605, R1108: the order of events within a step --------------------------------------------------

def _row(p, module: str, r: dict):
    for t in p.module(module).transitions:
        if (t.source, t.event, t.target) == (r.get("from"), r.get("event"), r.get("to")):
            return t
    return None


def _realizes(p, module: str, r: dict) -> str | None:
    row = _row(p, module, r)
    return row.realizes if row is not None else None


def check_step_order(events: list[Event], protocol: str) -> list[str]:
    """R1108, R605: within a step the keyframe comes first, then the deliveries, then phase (b) (agents
    in id order, each its search, motion and comm rows in that order), then the settle phase (motion
    rows only), then the move phase's pickups; a row that realizes a global event is followed at
    once by that agent's ``agent`` transition, and an ``agent`` transition follows such a row; the
    records between two module rows are exactly what the second row's ``records`` cell allows
    (SPEC.md R617, CONFORMANCE.md R1836)."""
    p = get_protocol(protocol)
    out: list[str] = []
    steps: dict[int, list[tuple[str, dict]]] = {}
    order: list[int] = []
    for topic, step, r in events:
        if topic == TOPIC_SUMMARY:
            continue
        if step not in steps:
            steps[step] = []
            order.append(step)
        steps[step].append((topic, r))
    if order != sorted(order):
        return ["R1108: events are not in step order"]
    for step in order:
        evs = steps[step]
        phase = "keyframe"  # keyframe -> deliveries -> turns -> settle -> move
        turn: tuple[int, int] | None = None  # (agent, module index) of the last module row in phase (b)
        owed: tuple[int, str] | None = None  # an agent transition the last row realizes
        pending: list[tuple[str, Any]] = []  # R617: the records reported since the last module row
        for i, (topic, r) in enumerate(evs):
            where = f"step {step}, event {i} ({topic})"
            if owed is not None and not (topic == TOPIC_FSA and r.get("module") == "agent"):
                out.append(f"R605: {where}: agent {owed[0]}'s row realizing {owed[1]} is not followed by its agent "
                           f"transition")
                owed = None
            if topic == TOPIC_KEYFRAME:
                if i != 0:
                    out.append(f"R1108: {where}: the keyframe is not the first event of its step")
                continue
            if topic == TOPIC_DELIVERED:
                if phase not in ("keyframe", "deliveries"):
                    out.append(f"R1108: {where}: a delivery after the agents' turns began")
                phase = "deliveries"
                continue
            if topic == TOPIC_OBJECT and r.get("event") == "pickup":
                if phase != "move":
                    out += _check_no_trailing_records(step, pending)
                pending = []
                phase = "move"
                continue
            if phase == "move":
                out.append(f"R1108: {where}: an event after the move phase's pickups")
                continue
            if phase in ("keyframe", "deliveries"):
                phase = "turns"
            if topic != TOPIC_FSA:
                if phase == "settle" and topic in (TOPIC_SENT, TOPIC_DECISION, TOPIC_SCHEDULE):
                    out.append(f"R1108: {where}: only motion rows fire in the settle phase")
                pending.append((topic, r.get("kind") if topic == TOPIC_SENT else r.get("event")))
                continue
            module, agent = r.get("module"), r.get("agent")
            if module == "agent":
                if owed is None or owed != (agent, r.get("event")):
                    out.append(f"R605: {where}: agent {agent}'s global transition {r.get('event')} does not follow "
                               f"a row of its that realizes it")
                owed = None
                continue
            if module not in _MODULES or not isinstance(agent, int):
                continue
            here = (agent, _MODULES.index(module))
            if phase == "turns" and turn is not None and here < turn:
                phase = "settle"
            if phase == "settle" and module != "motion":
                out.append(f"R1108: {where}: agent {agent}'s {module} row fires after agent {turn[0]}'s "
                           f"{_MODULES[turn[1]]} row (phase (b) runs agents in id order, each search, motion, comm; "
                           f"the settle phase fires motion rows only)")
            if phase == "turns":
                turn = here
            row = _row(p, module, r)
            if row is not None and not is_records_match(row.records, pending):
                allowed = ", ".join(f"{x.topic}{' ' + '|'.join(x.kinds) if x.kinds else ''}{x.count}"
                                    for x in row.records) or "nothing"
                out.append(f"R617: {where}: agent {agent}'s {module} row {row.source} --{row.event}--> {row.target} "
                           f"reports {_records_text(pending)}; its records cell allows {allowed}")
            pending = []
            realized = row.realizes if row is not None else None
            owed = (agent, realized) if realized else None
            if _cut(out):
                return out
        if owed is not None:
            out.append(f"R605: step {step}: agent {owed[0]}'s row realizing {owed[1]} is not followed by its agent "
                       f"transition")
        if phase != "move":
            out += _check_no_trailing_records(step, pending)
    return out


def _check_no_trailing_records(step: int, pending: list[tuple[str, Any]]) -> list[str]:
    """R617: records after a step's last module row (and before its pickups) are no row's records."""
    if not pending:
        return []
    return [f"R617: step {step}: records {_records_text(pending)} follow the step's last row, which reports none "
            f"of them"]


def _records_text(records: list[tuple[str, Any]]) -> str:
    return "[" + ", ".join(f"{topic} {kind}" if kind else topic for topic, kind in records) + "]" if records else "nothing"


# -- R1107: the summary -----------------------------------------------------------------------------

def check_summary(events: list[Event], summary: dict | None, scenario, protocol: str, budget: int,
                  options: dict | None = None) -> list[str]:
    """R1107: exactly one summary event, the last, logged at step ``steps``, every other event before
    it; its fields as the events determine them (see CONFORMANCE.md R1866)."""
    out: list[str] = []
    recs = [(s, r) for t, s, r in events if t == TOPIC_SUMMARY]
    if not recs:
        return ["R1107: the trace has no summary event"]
    if len(recs) > 1:
        out.append(f"R1107: {len(recs)} summary events")
    if events[-1][0] != TOPIC_SUMMARY:
        out.append("R1107: the summary is not the last event")
    log_step, rec = recs[-1]
    if summary is not None and summary != rec:
        out.append("R1207: the summary metadata differs from the summary event")
    p = get_protocol(protocol)
    final_motion = p.module("motion").final
    final_search = p.module("search").final
    body = [(t, s, r) for t, s, r in events if t != TOPIC_SUMMARY]
    last = max((s for _, s, _ in body), default=-1)
    n = scenario.agents

    def expect(field: str, want: Any) -> None:
        got = rec.get(field, "<absent>")
        if got != want:
            out.append(f"R1107: summary {field} is {got!r}, the events give {want!r}")

    verdict = rec.get("verdict")
    expect("terminated", verdict == "finished")
    expect("steps", log_step)
    if isinstance(rec.get("steps"), int) and (last > rec["steps"] - 1 or (verdict == "finished" and
                                                                         last != rec["steps"] - 1)):
        out.append(f"R1107: the last step with events is {last}, expected steps - 1 = {rec['steps'] - 1}"
                   + ("" if verdict == "finished" else " or earlier"))
    expect("budget", budget)
    expect("protocol", protocol)
    expect("objects", len(scenario.objects))
    expect("delivered", sum(1 for t, _, r in body if t == TOPIC_OBJECT and r.get("event") == "delivered"))
    expect("messages", {"sent": sum(1 for t, _, _ in body if t == TOPIC_SENT),
                        "delivered": sum(1 for t, _, _ in body if t == TOPIC_DELIVERED)})
    agents = rec.get("agents")
    if not isinstance(agents, list) or [a.get("id") if isinstance(a, dict) else None for a in agents] != list(range(n)):
        out.append(f"R1107: summary agents are not one record per agent in id order 0..{n - 1}")
        return out
    state = {j: p.global_machine.initial for j in range(n)}
    cost: dict[int, int] = {}
    search_end: dict[int, int] = {}
    found: dict[int, list[int]] = {j: [] for j in range(n)}
    replica: dict[int, list] = {}
    for t, s, r in body:
        if t == TOPIC_FSA:
            j = r.get("agent")
            if r.get("module") == "agent":
                state[j] = r.get("to")
            elif r.get("module") == "motion" and r.get("to") in final_motion:
                cost.setdefault(j, s)
            elif r.get("module") == "search" and r.get("to") in final_search:
                search_end.setdefault(j, s)
        elif t == TOPIC_OBJECT and r.get("event") == "found" and len(r.get("agents") or []) == 1:
            found.setdefault(r["agents"][0], []).append(r.get("object"))
        elif t == TOPIC_SCHEDULE:
            replica[r.get("agent")] = r.get("schedule") or []
    hcp = protocol == "hcp"
    for a in agents:
        j = a["id"]
        objects = found[j] if hcp else [x.get("object") for x in replica.get(j, []) if j in (x.get("agents") or [])]
        for field, want in (("state", state[j]), ("cost", cost.get(j)), ("search_end", search_end.get(j)),
                            ("objects", objects)):
            if a.get(field, "<absent>") != want:
                out.append(f"R1107: summary agents[{j}].{field} is {a.get(field, '<absent>')!r}, the events give "
                           f"{want!r}")
    costs = [a.get("cost") for a in agents]
    expect("makespan", max(c for c in costs if c is not None) if verdict == "finished" and
           any(c is not None for c in costs) else None)
    ends = [a.get("search_end") for a in agents]
    expect("search_time", max(ends) if all(isinstance(e, int) for e in ends) else None)
    if hcp:
        expect("coordination_start", None)
        expect("coordination_end", None)
        expect("deadlock_scheme", (options or {}).get("deadlock", "priority"))
    elif protocol in ("ccp", "ccp-coordinator"):  # R1113: S, and S + M x latency (2M for the coordinator)
        starts = {r.get("agent"): s for t, s, r in body if t == TOPIC_FSA and r.get("module") == "comm"
                  and r.get("event") == "all_searched"}
        start = next(iter(set(starts.values()))) if len(starts) == n and len(set(starts.values())) == 1 else None
        m = len(replica.get(0, []))
        expect("coordination_start", start)
        expect("coordination_end", None if start is None else
               start + (2 if protocol == "ccp-coordinator" else 1) * m * scenario.latency)
    elif protocol == "ccp-batch":
        expect("batch_size", (options or {}).get("batch_size", 4))  # R1403, R1420: K, default 4
    if verdict == "finished" and "detail" in rec:
        out.append("R1107: a finished run's summary has a detail")
    if verdict != "finished" and not isinstance(rec.get("detail"), dict):
        out.append(f"R1107: a {verdict} run's summary has no detail")
    return out


def check_priority(events: list[Event], scenario, protocol: str, options: dict | None = None) -> list[str]:
    """R1331, R1351, R1313 (CONFORMANCE.md R1884): under HCP's ``priority`` scheme, a requester whose
    comm module is REQUESTING, short of partners (fewer accepts of its open attempt than n_i - 1) and
    holding a help request with a smaller stamp than its own (R1322, R1313: from the ``help``'s
    delivery until that attempt's ``closed`` or a ``release`` of it arrives) fires ``outranked`` in its
    comm turn: its first comm row of the step is ``REQUESTING --outranked--> LISTENING``."""
    if protocol != "hcp" or (options or {}).get("deadlock", "priority") != "priority":
        return []
    objects = {o.id: o for o in scenario.objects}
    sent: dict[int, dict] = {}
    comm: dict[int, str] = {}
    held: dict[int, dict[int, tuple[list, int]]] = {j: {} for j in range(scenario.agents)}
    own: dict[int, dict] = {}  # requester -> {attempt, stamp, need, accepted}
    out: list[str] = []
    by_step: dict[int, list[Event]] = {}
    for e in events:
        if e[0] != TOPIC_SUMMARY:
            by_step.setdefault(e[1], []).append(e)

    def outranked(j: int) -> bool:
        o = own.get(j)
        if comm.get(j) != "REQUESTING" or o is None or o["accepted"] >= o["need"]:
            return False
        return any(list(st) < list(o["stamp"]) for st, _ in held[j].values())

    for step in sorted(by_step):
        turned: set[int] = set()
        for topic, _, r in by_step[step]:
            if topic == TOPIC_DELIVERED:
                msg = sent.get(r.get("id")) or {}
                pay, frm, to = msg.get("payload") or {}, r.get("from"), r.get("to")
                if to not in held:
                    continue
                if r.get("kind") == "help":
                    held[to][frm] = (pay.get("stamp") or [], pay.get("attempt"))
                elif r.get("kind") in ("closed", "release") and held[to].get(frm, (None, None))[1] == pay.get("attempt"):
                    del held[to][frm]
            elif topic == TOPIC_SENT:
                sent[r.get("id")] = r
                j, pay = r.get("from"), r.get("payload") or {}
                if r.get("kind") == "help":
                    o = objects.get(pay.get("object"))
                    own[j] = {"attempt": pay.get("attempt"), "stamp": pay.get("stamp") or [],
                              "need": (o.agents_needed - 1) if o else 0, "accepted": 0}
                elif r.get("kind") == "accept" and j in own and pay.get("attempt") == own[j]["attempt"]:
                    own[j]["accepted"] += 1
            elif topic == TOPIC_FSA and r.get("module") == "comm":
                j = r.get("agent")
                if j not in turned:
                    turned.add(j)
                    if outranked(j) and r.get("event") != "outranked":
                        out.append(f"R1331: step {step}: agent {j} is short of partners for its request "
                                   f"{own[j]['stamp']} and holds a request with a smaller stamp, but its comm row is "
                                   f"{r.get('from')} --{r.get('event')}--> {r.get('to')}, not outranked")
                        return out
                comm[j] = r.get("to")
        for j in sorted(held):
            if j not in turned and outranked(j):
                out.append(f"R1331: step {step}: agent {j} is short of partners for its request {own[j]['stamp']} and "
                           f"holds a request with a smaller stamp, but it does not abandon")
                return out
    return out


def check_lifts(events: list[Event], scenario) -> list[str]:
    """R603, R803 (CONFORMANCE.md R1886): a motion module runs to its fixpoint, so when an agent's
    motion rows of a turn (phase (b) or the settle phase) end with it WAITING for an object that is
    still at its location and that at least n_i agents have joined (each WAITING for it or MOVING
    with it, the agent itself counted), it has fired ``enough_agents``: such a turn end breaks R803;
    so does a step whose settle phase ends with an agent still waiting for such an object.  R606 (c)
    (R1887): once a module row out of phase (b)'s (agent, module) order has begun the settle phase,
    each new settle turn is taken by an agent no higher than the lowest agent then able to lift."""
    need = {o.id: o.agents_needed for o in scenario.objects}
    motion: dict[int, tuple[Any, Any]] = {}  # agent -> (motion state, target)
    picked: set[Any] = set()
    out: list[str] = []

    def joined(o: Any) -> int:
        return sum(1 for st, t in motion.values() if t == o and st in ("WAITING", "MOVING"))

    def waiting_ready(j: int) -> Any:
        st, o = motion.get(j, (None, None))
        if st == "WAITING" and o in need and o not in picked and joined(o) >= need[o]:
            return o
        return None

    body = [e for e in events if e[0] != TOPIC_SUMMARY]
    phase_step, turn, settle, settle_last = None, None, False, None  # R606 (c): the settle phase's restarts
    for i, (topic, step, r) in enumerate(body):
        if step != phase_step:
            phase_step, turn, settle, settle_last = step, None, False, None
        if topic == TOPIC_FSA and r.get("module") in _MODULES and isinstance(r.get("agent"), int):
            j = r["agent"]
            here = (j, _MODULES.index(r["module"]))
            if not settle and turn is not None and here < turn:
                settle = True
            if settle and j != settle_last:  # a new settle turn: the lowest agent able to lift goes first
                ready = [a for a in sorted(motion) if waiting_ready(a) is not None]
                if ready and j > ready[0]:
                    after = f"after agent {settle_last}'s" if settle_last is not None else "first"
                    out.append(f"R606: step {step}: in the settle phase agent {j}'s motion fires {after}, while agent "
                               f"{ready[0]} can lift (object {waiting_ready(ready[0])}): the settle phase restarts "
                               f"from the lowest id after every firing agent")
                    return out
                settle_last = j
            if not settle:
                turn = here
        if topic == TOPIC_OBJECT and r.get("event") == "pickup":
            picked.add(r.get("object"))
            continue
        if topic == TOPIC_FSA and r.get("module") in ("motion", "agent") and (r.get("module") == "motion"
                                                                          or r.get("agent") in motion):
            j = r.get("agent")
            if r.get("module") == "motion":
                motion[j] = (r.get("to"), r.get("target", motion.get(j, (None, None))[1]))
            # the turn ends at the next fsa row that is not this agent's motion or agent row, or at the step's end
            k = next((k for k in range(i + 1, len(body)) if body[k][0] == TOPIC_FSA or body[k][1] != step), None)
            nxt = body[k] if k is not None else None
            if nxt is not None and nxt[1] == step and nxt[2].get("agent") == j and \
                    nxt[2].get("module") in ("motion", "agent"):
                continue
            o = waiting_ready(j)
            if o is not None:
                out.append(f"R803: step {step}: agent {j}'s motion rows end with it WAITING for object {o}, which "
                           f"{joined(o)} agents have joined (n_i = {need[o]}, itself counted): it lifts in the same "
                           f"turn (enough_agents, R603's fixpoint)")
                return out
        last = i + 1 == len(body) or body[i + 1][1] != step or (body[i + 1][0] == TOPIC_OBJECT and
                                                              body[i + 1][2].get("event") == "pickup")
        if last and not (topic == TOPIC_OBJECT and r.get("event") == "pickup"):
            stuck = [j for j in sorted(motion) if waiting_ready(j) is not None]
            if stuck:
                out.append(f"R803: step {step}: agent {stuck[0]} is still WAITING for object {waiting_ready(stuck[0])} "
                           f"after the settle phase, though {joined(waiting_ready(stuck[0]))} agents have joined it")
                return out
    return out


def check_abandon_order(events: list[Event], protocol: str) -> list[str]:
    """R1326, R1331, R1332 (CONFORMANCE.md R1885): an HCP abandonment (comm ``outranked`` or
    ``timed_out``) sends, as the messages logged just before its row, ``release`` to the partners
    accepted for the open attempt in acceptance order, then ``release`` to each offer delivered to
    the requester and not yet answered, in arrival order, then the ``closed`` broadcast."""
    if protocol != "hcp":
        return []
    events = [e for e in events if e[0] != TOPIC_SUMMARY]
    sent: dict[int, dict] = {}
    attempt: dict[int, Any] = {}
    accepted: dict[int, list[int]] = {}
    offers: dict[int, list[tuple[int, Any]]] = {}  # requester -> unanswered (offerer, attempt), arrival order
    out: list[str] = []
    abandons: dict[int, int] = {}  # index of a block's first message -> index of its abandon row
    for i, (topic, _, r) in enumerate(events):
        if topic == TOPIC_FSA and r.get("module") == "comm" and r.get("event") in ("outranked", "timed_out"):
            k = i
            while k > 0 and events[k - 1][0] == TOPIC_SENT and events[k - 1][2].get("from") == r.get("agent"):
                k -= 1
            abandons[k] = i
    for i, (topic, step, r) in enumerate(events):
        if i in abandons:  # the expectation is the state before the abandonment's own messages
            f = events[abandons[i]][2]
            j = f.get("agent")
            got = [(e[2].get("kind"), e[2].get("to"), (e[2].get("payload") or {}).get("attempt"))
                   for e in events[i:abandons[i]]]
            a = attempt.get(j)
            want = ([("release", [p], a) for p in accepted.get(j, [])]
                    + [("release", [o], oa) for o, oa in offers.get(j, []) if o not in accepted.get(j, [])]
                    + [("closed", None, a)])
            if len(got) != len(want) or any(g[0] != w[0] or g[2] != w[2] or (w[1] is not None and g[1] != w[1])
                                            for g, w in zip(got, want)):
                out.append(f"R1326: step {step}: agent {j} abandons attempt {a} sending {got}; expected releases to "
                           f"its accepted partners in acceptance order, then to its unanswered offers in arrival "
                           f"order, then closed: {want}")
                return out
        if topic == TOPIC_SENT:
            sent[r.get("id")] = r
            j, kind, pay = r.get("from"), r.get("kind"), r.get("payload") or {}
            if kind == "help":
                attempt[j], accepted[j] = pay.get("attempt"), []
            elif kind in ("accept", "release") and len(r.get("to") or []) == 1:
                k = (r["to"][0], pay.get("attempt"))
                if k in offers.get(j, []):
                    offers[j].remove(k)
                if kind == "accept" and pay.get("attempt") == attempt.get(j):
                    accepted[j].append(r["to"][0])
            elif kind == "closed":
                accepted[j] = []
        elif topic == TOPIC_DELIVERED and r.get("kind") == "offer":
            pay = (sent.get(r.get("id")) or {}).get("payload") or {}
            offers.setdefault(r.get("to"), []).append((r.get("from"), pay.get("attempt")))
    return out


def check_stream(events: list[Event], summary: dict | None, scenario, protocol: str, interval: int,
                 budget: int, initial: dict | None, options: dict | None = None) -> list[str]:
    """R1863-R1867, R1878: every rule of the event stream besides R1815's tables and properties."""
    steps = summary.get("steps") if isinstance(summary, dict) and isinstance(summary.get("steps"), int) else None
    out = check_summary(events, summary, scenario, protocol, budget, options)
    out += check_messages(events, latency=scenario.latency, n_agents=scenario.agents, steps=steps)
    out += check_step_order(events, protocol)
    out += check_records(events, scenario, protocol)
    out += check_keyframes(events, scenario, protocol, interval, steps, initial)
    out += check_priority(events, scenario, protocol, options)
    out += check_abandon_order(events, protocol)
    out += check_lifts(events, scenario)
    out += check_window_close(events, scenario, protocol)  # hcpjs: R1895
    out += check_task_done(events, scenario, protocol)  # hcpjs: R1896
    return out


# -- hcpjs: HCP's window close and task-done knowledge (CONFORMANCE.md R1895-R1896) ----------------
# Engineer hcpjs's section: checks that close validator holes the js-coordination mutants found
# (tests/test_mutation.py), each reading only the events and the scenario.

def _offers_answered(j: int, r: dict, offers: dict[int, list[tuple[int, Any]]]) -> None:
    """Drop the offer (recipient, attempt) that requester ``j``'s ``accept``/``release`` answers."""
    if r.get("kind") in ("accept", "release") and len(r.get("to") or []) == 1:
        k = (r["to"][0], (r.get("payload") or {}).get("attempt"))
        if k in offers.get(j, []):
            offers[j].remove(k)


def check_window_close(events: list[Event], scenario, protocol: str) -> list[str]:
    """R1323, R1326 (CONFORMANCE.md R1895): when an HCP requester's window closes (comm
    ``window_closed``), the messages logged just before its row are ``accept`` to the ``n_i - 1``
    unanswered offers of the open attempt closest to the object (distance R103 from the offer's
    position, ties to the smaller id), in ascending id, then ``release`` to the other offers of that
    attempt in ascending id, then ``release`` to offers of older attempts in arrival order."""
    if protocol != "hcp":
        return []
    from ..spec.world import get_distance

    moves = getattr(scenario, "moves", 8)
    objects = {o.id: o for o in scenario.objects}
    events = [e for e in events if e[0] != TOPIC_SUMMARY]
    sent: dict[int, dict] = {}
    request: dict[int, tuple[Any, Any]] = {}  # requester -> (attempt, object id) of its last help
    offers: dict[int, list[tuple[int, Any]]] = {}  # requester -> unanswered (offerer, attempt), arrival order
    position: dict[tuple[int, int, Any], Any] = {}  # (requester, offerer, attempt) -> the offer's position
    closes: dict[int, int] = {}  # index of a block's first message -> index of its window_closed row
    for i, (topic, _, r) in enumerate(events):
        if topic == TOPIC_FSA and r.get("module") == "comm" and r.get("event") == "window_closed":
            k = i
            while k > 0 and events[k - 1][0] == TOPIC_SENT and events[k - 1][2].get("from") == r.get("agent"):
                k -= 1
            closes[k] = i
    out: list[str] = []
    for i, (topic, step, r) in enumerate(events):
        if i in closes:
            j = events[closes[i]][2].get("agent")
            attempt, oid = request.get(j, (None, None))
            o = objects.get(oid)
            current = [x for x, a in offers.get(j, []) if a == attempt]
            older = [(x, a) for x, a in offers.get(j, []) if a != attempt]
            if o is not None:
                def rank(x: int) -> tuple[int, int]:
                    pos = position.get((j, x, attempt))
                    far = get_distance(tuple(pos), tuple(o.location), moves) if isinstance(pos, list) and len(pos) == 2 else 0
                    return far, x
                chosen = sorted(sorted(current, key=rank)[:o.agents_needed - 1])
                want = ([("accept", [x], attempt) for x in chosen]
                        + [("release", [x], attempt) for x in sorted(set(current) - set(chosen))]
                        + [("release", [x], a) for x, a in older])
                got = [(e[2].get("kind"), e[2].get("to"), (e[2].get("payload") or {}).get("attempt"))
                       for e in events[i:closes[i]]]
                if got != want:
                    out.append(f"R1326: step {step}: agent {j} closes the window of attempt {attempt} sending {got}; "
                               f"expected accepts to the {o.agents_needed - 1} closest offers in ascending id, then "
                               f"releases of the other current offers in ascending id, then of older attempts in "
                               f"arrival order: {want}")
                    return out
        if topic == TOPIC_SENT:
            sent[r.get("id")] = r
            j = r.get("from")
            if r.get("kind") == "help":
                pay = r.get("payload") or {}
                request[j] = (pay.get("attempt"), pay.get("object"))
            _offers_answered(j, r, offers)
        elif topic == TOPIC_DELIVERED and r.get("kind") == "offer":
            pay = (sent.get(r.get("id")) or {}).get("payload") or {}
            offers.setdefault(r.get("to"), []).append((r.get("from"), pay.get("attempt")))
            position[(r.get("to"), r.get("from"), pay.get("attempt"))] = pay.get("position")
    return out


def check_task_done(events: list[Event], scenario, protocol: str) -> list[str]:
    """R1340, R1341 (CONFORMANCE.md R1896): an HCP agent fires motion ``task_done`` only knowing the
    found counts of all N agents (its own ``search_done`` and those delivered to it) and having
    counted that many deliveries (the ``delivered`` messages delivered to it and the deliveries of
    objects it found itself), as logged before that row."""
    if protocol != "hcp":
        return []
    n = scenario.agents
    counts: dict[int, dict[int, Any]] = {j: {} for j in range(n)}
    delivered = dict.fromkeys(range(n), 0)
    finder: dict[Any, int] = {}
    sent: dict[int, dict] = {}
    for topic, step, r in events:
        if topic == TOPIC_SENT:
            sent[r.get("id")] = r
            if r.get("kind") == "search_done" and r.get("from") in counts:
                counts[r["from"]][r["from"]] = (r.get("payload") or {}).get("found")
        elif topic == TOPIC_DELIVERED and r.get("to") in counts:
            msg = sent.get(r.get("id")) or {}
            if r.get("kind") == "search_done":
                counts[r["to"]][r.get("from")] = (msg.get("payload") or {}).get("found")
            elif r.get("kind") == "delivered":
                delivered[r["to"]] += 1
        elif topic == TOPIC_OBJECT:
            if r.get("event") == "found" and len(r.get("agents") or []) == 1:
                finder.setdefault(r.get("object"), r["agents"][0])
            elif r.get("event") == "delivered" and finder.get(r.get("object")) in delivered:
                delivered[finder[r["object"]]] += 1
        elif topic == TOPIC_FSA and r.get("module") == "motion" and r.get("event") == "task_done":
            j = r.get("agent")
            known = counts.get(j, {})
            total = sum(c for c in known.values() if isinstance(c, int))
            if len(known) != n or delivered.get(j) != total:
                out = [f"R1341: step {step}: agent {j} finishes knowing the found counts of agents {sorted(known)} "
                       f"of {n}, having counted {delivered.get(j)} deliveries against the {total} objects those "
                       f"counts announce (it needs all {n} counts and as many deliveries as they sum to)"]
                return out
    return []


# -- TRACE.md: the writer's rules --------------------------------------------------------------------

def _ends_with_magic(fh, size: int) -> bool:
    """R1212: whether the open file of ``size`` bytes ends with the MCAP magic (else it is truncated)."""
    from ..traces.reader import MAGIC

    if size < len(MAGIC):
        return False
    fh.seek(size - len(MAGIC))
    return fh.read(len(MAGIC)) == MAGIC


def check_trace_file(path: str, *, scenario, protocol: str, interval: int,
                     protocol_options: dict | None = None) -> list[str]:
    """R1868: the writer's rules of TRACE.md that reading alone does not enforce: the header's
    library string, its profile (R1202; ``ostlab-trace/2``, or ``/1`` of before, R1266); the event channels of
    R1204 registered first, ids 1, 2, ... in that order, before the first message (R1204); the run metadata
    naming the request's protocol, keyframe interval and protocol options (exactly as given, R1205) and the
    scenario attachment equal to the scenario sent (R1205); the summary metadata present (R1207).  Chunks
    are judged by what they decode to (R1838): compression ``zstd`` or none, any size the reader's limits
    allow (R1211)."""
    import json

    import zstandard
    from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata
    from mcap.stream_reader import StreamReader, breakup_chunk

    from ..spec.events import TOPICS
    from ..traces.format import READ_VERSIONS, get_profile

    out: list[str] = []
    channels: list[tuple[int, str]] = []
    seen_message = False
    metadata: dict[str, dict] = {}
    attachment = None
    fh = None
    try:
        fh = open(path, "rb")  # streamed, a record at a time: the reader has checked every length (R1211)
        for record in StreamReader(fh, emit_chunks=True).records:
            if isinstance(record, Header):
                profiles = [get_profile(v) for v in READ_VERSIONS]
                if record.profile not in profiles:
                    out.append(f"R1266: header profile is {record.profile!r}, expected one of {profiles}")
                elif record.library != record.profile:
                    out.append(f"R1202: header library is {record.library!r}, expected {record.profile!r}")
            elif isinstance(record, Chunk):  # R1838: the reader accepted it (R1210-R1211): "" or zstd
                data = record.data if record.compression == "" else zstandard.ZstdDecompressor().decompress(
                    record.data, max_output_size=record.uncompressed_size)
                for inner in breakup_chunk(Chunk(compression="", data=data, message_start_time=0,
                                                 message_end_time=0, uncompressed_crc=0,
                                                 uncompressed_size=len(data))):
                    if isinstance(inner, Channel):
                        channels.append((inner.id, inner.topic))
                    elif isinstance(inner, Message):
                        events_first = [t for _, t in channels][:len(TOPICS)]
                        if not seen_message and events_first != list(TOPICS):
                            out.append(f"R1204: before the first message the first channels are {events_first}, "
                                       f"expected the event channels {list(TOPICS)}")
                        if not seen_message and [i for i, _ in channels] != list(range(1, len(channels) + 1)):
                            out.append(f"R1204: channel ids are {[i for i, _ in channels]}, expected 1, 2, ...")
                        seen_message = True
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment) and record.name == "scenario.json":
                attachment = record.data
    except Exception as err:  # noqa: BLE001 - any defect of the file is a violation, never a crash
        size = os.fstat(fh.fileno()).st_size if fh is not None else 0
        if fh is not None and not _ends_with_magic(fh, size):  # R1212: cut (the reader read its records already)
            out.append(f"R1207: the file ends without its footer, after {size} bytes (a truncated trace, "
                       f"TRACE.md R1212)")
        else:
            out.append(f"R1204: the file cannot be read record by record ({type(err).__name__}: {str(err)[:80]})")
        return out
    finally:
        if fh is not None:
            fh.close()
    run = metadata.get("ostlab.run")
    if run is None:
        out.append("R1205: no ostlab.run metadata")
    else:
        try:  # R020: the implementation's trace is read as strictly as any input
            config = parse_json_text(run.get("run_config", ""))
        except InputError:
            config = {}
        if not isinstance(config, dict):
            config = {}
        if config.get("protocol") != protocol:
            out.append(f"R1205: run_config protocol is {config.get('protocol')!r}, the request's is {protocol!r}")
        if run.get("keyframe_interval") != str(interval):
            out.append(f"R1205: metadata keyframe_interval is {run.get('keyframe_interval')!r}, the request's is "
                       f"{interval}")
        given = config.get("options", {}).get("options") if isinstance(config.get("options"), dict) else None
        if given != dict(protocol_options or {}):  # R1205: exactly the options the request gave, defaults too
            out.append(f"R1205: run_config options.options is {json.dumps(given, sort_keys=True)}, the request "
                       f"gave {json.dumps(dict(protocol_options or {}), sort_keys=True)}")
    if attachment is None:
        out.append("R1205: no scenario.json attachment")
    else:
        from ..spec.scenario import parse_scenario, scenario_to_json

        try:
            got = scenario_to_json(parse_scenario(parse_json_text(attachment)))
        except (InputError, ValueError):
            got = None
        if got != scenario_to_json(scenario):
            out.append("R1205: the scenario.json attachment is not the scenario the request sent")
    if "ostlab.summary" not in metadata:
        out.append("R1207: no ostlab.summary metadata")
    return out
