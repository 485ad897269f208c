"""The agent level: one implementation agent among reference agents, in lockstep (R1820-R1830, R1852-R1857).

The harness runs the world and the channel with the reference engine; for the agents the
implementation plays, :class:`ProxyEngine` asks the implementation instead of running the
reference logic, checks every transition it claims against the spec's tables and the world, and
applies its effects.  A conforming implementation leaves the run exactly as the reference
fleet would have made it.
"""

from __future__ import annotations

from typing import Any

from ..refimpl.ccp import CCPLogic
from ..refimpl.ccp_variants import BatchLogic, CoordinatorLogic
from ..refimpl.engine import Agent, Engine, RunOptions
from ..refimpl.hcp import HCPLogic
from ..spec.hcp import compute_backoff, compute_offer_choice, compute_partner_selection
from ..spec.errors import InterpreterBug
from ..spec.events import TOPIC_DECISION, TOPIC_FSA, TOPIC_KEYFRAME, TOPIC_OBJECT, TOPIC_SCHEDULE, ListSink
from ..spec.scenario import parse_scenario
from ..spec.search import is_sensed
from ..spec.world import get_distance
from .checks import check_properties, compare_schedules, explain_content
from .process import ImplProcess
from .wire import quote

__all__ = ["AgentViolation", "ProxyEngine", "run_agent_vector", "check_agent_run", "judge_mixed_run"]

_MODULE_ORDER = ("search", "motion", "comm")
#: R1825: the message kinds an agent may send and their payload fields.
PAYLOADS = {"found": ("object",), "search_done": ("found", "position", "step"), "select": ("object", "round"),
            "result": ("agents", "finish", "object", "round", "start")}
#: R1829: HCP's message kinds (SPEC.md R1114) and their payload fields.
HCP_PAYLOADS = {"help": ("attempt", "object", "stamp"), "offer": ("attempt", "position"),
                "accept": ("attempt", "object"), "release": ("attempt",), "closed": ("attempt",),
                "delivered": ("object",), "search_done": ("found", "step")}
#: R1829: HCP's broadcast kinds (``to: null``); the others go to exactly one agent.
HCP_BROADCASTS = ("help", "closed", "delivered", "search_done")


class AgentViolation(Exception):
    """R1826: the implementation's agent did something the spec or the world does not allow."""

    def __init__(self, step: int, agent: int, message: str):
        self.step = step
        self.agent = agent
        super().__init__(f"step {step}, agent {agent}: {' '.join(message.split())}")


class _ProxyMixin:
    """A reference logic, except that the remote agents' moves come from their replies (R1824)."""

    def __init__(self, engine: "ProxyEngine"):
        super().__init__(engine)
        self.remote: set[int] = set()

    def _remote_move(self, a: Agent, want: tuple[int, int] | None, what: str, rule: str = "R1824") -> None:
        move = a.mem.get("move")
        if want is not None and move != want:
            raise AgentViolation(self.engine.step_no, a.id, f"moves toward {quote(move)} while {what} {list(want)} "
                                 f"({rule})")
        if move is not None:
            self.engine.move_agent(a, move)

    def activity_sweep(self, a: Agent) -> None:
        if a.id not in self.remote:
            return super().activity_sweep(a)
        move = a.mem.get("move")
        area = self.scenario.area
        if move is not None and not (0 <= move[0] < area.width and 0 <= move[1] < area.height):
            raise AgentViolation(self.engine.step_no, a.id, f"sweeps toward {list(move)}, outside the area")
        self._remote_move(a, None, "sweeping")

    def activity_go_to_object(self, a: Agent) -> None:
        if a.id not in self.remote:
            return super().activity_go_to_object(a)
        self._remote_move(a, (a.target[0], a.target[1]), "HELPING with the object at")

    def activity_carry(self, a: Agent) -> None:
        if a.id not in self.remote:
            return super().activity_carry(a)
        self._remote_move(a, (a.target[2], a.target[3]), "MOVING the object to")

    def is_active(self, a: Agent) -> bool:
        """R905 for a remote agent: its roster is private, so a searching or awaiting agent counts as active."""
        if a.id in self.remote and a.modules["comm"] in ("ANNOUNCING", "AWAITING", "SELECTING", "LISTENING"):
            return True
        return super().is_active(a)


class ProxyLogic(_ProxyMixin, CCPLogic):
    """CCP's reference logic, except that the remote agents' moves come from their replies (R1824)."""


class ProxyCoordinatorLogic(_ProxyMixin, CoordinatorLogic):
    """ccp-coordinator's reference logic with the remote agents' moves from their replies (R1872)."""


class ProxyBatchLogic(_ProxyMixin, BatchLogic):
    """ccp-batch's reference logic with the remote agents' moves from their replies (R1880)."""


class ProxyHCPLogic(_ProxyMixin, HCPLogic):
    """HCP's reference logic with remote agents (R1828-R1830, R1852-R1854).

    A remote agent's ``mem`` is its *account* (R1854): the fields the reference reads of every agent
    (queue, held requests, answers, open request, partnership, found counts, deliveries, search end,
    resume point), kept from the wire only, so that liveness (R1335), the deadlock detail and the
    summary are decided for it exactly as for a reference agent."""

    def is_active(self, a: Agent) -> bool:
        """R1335, R1854: a remote agent is active by the reference's definition, on its account."""
        return HCPLogic.is_active(self, a)

    def activity_sweep(self, a: Agent) -> None:
        """R1852: any cell of the area; the waypoints it then stands on are visited (R405)."""
        super().activity_sweep(a)
        if a.id in self.remote:
            self.engine._advance_waypoints(a)

    def activity_return_to_sweep(self, a: Agent) -> None:
        """R1852: a RETURNING remote agent moves toward its resume point."""
        if a.id not in self.remote:
            return super().activity_return_to_sweep(a)
        resume = a.mem["resume"]
        if resume is None:
            raise AgentViolation(self.engine.step_no, a.id, "is RETURNING but never left its sweep: it has no "
                                 "resume point (R1305, R1852)")
        self._remote_move(a, tuple(resume), "RETURNING to its resume point", "R1852")

    def begin_remote_step(self, a: Agent) -> None:
        """R1854: what a remote agent senses (R1304) and the messages delivered to it (R1313) go into its
        account, exactly as the reference's agents take them in at the start of phase (b)."""
        HCPLogic.begin_step(self, a)

    def _take_answer(self, a: Agent, kind: str, row) -> tuple:
        """R1313, R1853: the row takes the first unprocessed answer, which must be of ``kind``."""
        answers = a.mem["answers"]
        if not answers or answers[0][1] != kind:
            got = f"a {answers[0][1]} from agent {answers[0][0]}" if answers else "no answer"
            raise AgentViolation(self.engine.step_no, a.id, f"comm {row.source} --{row.event}--> {row.target} needs "
                                 f"its first unprocessed answer to be a {kind}, but it has {got} (R1313, R1853)")
        return answers.pop(0)

    def get_expected_sends(self, a: Agent, action: str | None) -> list | None:
        """R1326, R1352, R1853: the messages the spec's ``action`` sends, computed on the account before the
        row, as (kind, recipients or None for a broadcast, payload); None for an action that sends none."""
        m, step = a.mem, self.engine.step_no
        r, job = m["request"], m["job"]
        if action == "broadcast_delivered":
            return [("delivered", None, {"object": k}) for k in m["unreported"]]
        if action == "broadcast_search_done":
            return [("search_done", None, {"step": step, "found": m["found"]})]
        if action == "release_stale_offers":
            return [("release", (x,), {"attempt": att}) for x, att, _ in m["offers_in"]]
        if action == "broadcast_request" and job is not None and m["queue"]:
            return [("help", None, {"object": job["key"], "stamp": (m["queue"][0][0], a.id),
                                    "attempt": m["next_attempt"]})]
        if action == "send_offer" and m["held"]:
            x = compute_offer_choice(m["held"])
            return [("offer", (x,), {"attempt": m["held"][x][1], "position": a.position})]
        if action == "select_partners" and r is not None and job is not None:
            key = job["key"]
            current = [(x, pos) for x, att, pos in m["offers_in"] if att == r["attempt"]]
            chosen, rest = compute_partner_selection(current, (key[0], key[1]), r["need"], self.scenario.moves)
            return ([("accept", (x,), {"attempt": r["attempt"], "object": key}) for x in chosen]
                    + [("release", (x,), {"attempt": r["attempt"]}) for x in rest]
                    + [("release", (x,), {"attempt": att}) for x, att, _ in m["offers_in"] if att != r["attempt"]])
        if action == "take_late_offers" and r is not None and job is not None:
            out, partners = [], len(r["partners"])
            for x, att, _ in m["offers_in"]:
                if att == r["attempt"] and partners < r["need"]:
                    partners += 1
                    out.append(("accept", (x,), {"attempt": att, "object": job["key"]}))
                else:
                    out.append(("release", (x,), {"attempt": att}))
            return out
        if action == "abandon_request" and r is not None:
            return ([("release", (x,), {"attempt": r["attempt"]}) for x in r["partners"]]
                    + [("release", (x,), {"attempt": att}) for x, att, _ in m["offers_in"]]
                    + [("closed", None, {"attempt": r["attempt"]})])
        if action == "close_request" and r is not None:
            return [("closed", None, {"attempt": r["attempt"]})]
        return None

    def process_remote_row(self, a: Agent, module: str, row, t: dict, sent: list) -> None:
        """R1853-R1854: check a remote agent's claimed HCP row against its account and apply it; the
        messages it sends must be the ones the spec's action sends on the account (R1326, R1352)."""
        want = self.get_expected_sends(a, row.action)
        self._process_row(a, module, row, t, sent)
        if want is not None:
            got = [(kind, to, p) for kind, p, to in sent]
            if got != want:
                def wire(msgs):
                    return [[k, list(to) if to else None, {f: list(v) if isinstance(v, tuple) else v
                                                         for f, v in sorted(p.items())}] for k, to, p in msgs]

                raise AgentViolation(self.engine.step_no, a.id, f"row {row.source} --{row.event}--> {row.target} "
                                     f"sends {quote(wire(got), 160)}; on the harness's account of it, {row.action} "
                                     f"sends {quote(wire(want), 160)} (R1326, R1352, R1853)")

    def _process_row(self, a: Agent, module: str, row, t: dict, sent: list) -> None:
        m, e, action, step = a.mem, self.engine, row.action, self.engine.step_no

        def fail(message: str) -> AgentViolation:
            return AgentViolation(step, a.id, message)

        if action == "record_found":
            for value in t["found"]:
                key = tuple(value)
                if a.modules["motion"] != "SWEEPING":
                    raise fail(f"reports finding object {e.object_by_key[key].id} while its motion module is "
                               f"{a.modules['motion']}: an HCP agent senses only while SWEEPING (R1304)")
                if key not in m["unfound"]:
                    why = "it found it before" if key in m["own_objects"] else "it is not in its own subarea"
                    raise fail(f"reports finding object {e.object_by_key[key].id}, but {why} (R1304, R1853)")
            if [tuple(v) for v in t["found"]] != m["sensed"]:
                raise fail(f"reports finding {quote(t['found'])}; it senses {quote([list(k) for k in m['sensed']])}: "
                           f"every one, in key order (R1304, R1830)")
            m["sensed"] = []
            for value in t["found"]:
                key = tuple(value)
                m["unfound"].remove(key)
                m["queue"].append((step, key))
                m["own_objects"].append(key)
                m["found"] += 1
        elif action == "suspend_sweep" or (action == "pause" and a.modules["motion"] == "SWEEPING"):
            m["resume"] = a.position
        elif action == "resume_sweep":
            m["resume"] = None
        elif action == "take_own_object":
            key = tuple(t["object"])
            if key not in [k for _, k in m["queue"]]:
                raise fail(f"takes object {e.object_by_key[key].id} as its own, but it has not found it or it "
                           f"is delivered (R1306, R1853)")
            m["job"] = {"kind": "own", "key": key, "requester": a.id, "attempt": None}
            a.target = key
        elif action == "take_partner_object":
            key, job = tuple(t["object"]), m["job"]
            if job is None or job["kind"] != "partner" or job["key"] != key:
                raise fail(f"heads for object {e.object_by_key[key].id} as a partner, but the accept it took "
                           f"names {quote(list(job['key'])) if job else 'nothing'} (R1324, R1853)")
            a.target = key
        elif action == "leave":
            self.action_leave(a)
        elif action in ("join", "lift"):
            getattr(self, f"action_{action}")(a)
        elif action == "release":
            key = a.target
            self.process_delivery(a)
            job = m["job"]
            if key in [k for _, k in m["queue"]]:
                m["queue"] = [(s, k) for s, k in m["queue"] if k != key]
                m["delivered"] += 1
                m["unreported"].append(key)
            if job is not None and job["kind"] == "own":
                m["request"] = None
            m["job"] = None
            a.target = None
        elif action == "finish":
            a.finish_step = step
        elif action == "broadcast_delivered":
            m["unreported"] = []
        elif action == "broadcast_search_done":
            m["search_end"] = step
            m["found_counts"][a.id] = next(p["found"] for kind, p, _ in sent if kind == "search_done")
        elif action == "release_stale_offers":
            m["offers_in"] = []
        elif action == "broadcast_request":
            attempt, stamp, key = next((p["attempt"], p["stamp"], p["object"]) for kind, p, _ in sent if kind == "help")
            if m["job"] is not None:
                m["job"]["attempt"] = attempt
            m["request"] = {"attempt": attempt, "stamp": stamp, "sent": step, "window_end": step + 2 * self.latency,
                            "window_done": False, "need": key[4] - 1, "partners": []}
            m["next_attempt"] = max(m["next_attempt"], attempt + 1)
        elif action == "send_offer":
            m["offer"] = next((to[0], p["attempt"]) for kind, p, to in sent if kind == "offer")
            want = compute_offer_choice(m["held"])
            if m["offer"] != (want, m["held"].get(want, (None, None))[1]):
                raise fail(f"offers to agent {m['offer'][0]} for attempt {m['offer'][1]}; it holds "
                           f"{quote({str(r): [list(st), att] for r, (st, att) in sorted(m['held'].items())})}, so "
                           f"R1322 offers to the smallest (stamp, requester): agent {want} (R1853)")
            if tuple(next(p["position"] for kind, p, _ in sent if kind == "offer")) != a.position:
                raise fail(f"offers from {quote(next(p['position'] for kind, p, _ in sent if kind == 'offer'))} but "
                           f"stands at {list(a.position)} (R1322)")
        elif action == "become_partner":
            sender, _, attempt, key = self._take_answer(a, "accept", row)
            m["offer"] = None
            m["job"] = {"kind": "partner", "key": tuple(key), "requester": sender, "attempt": attempt}
        elif action == "drop_request":
            sender, _, attempt, _ = self._take_answer(a, "release", row)
            m["offer"] = None
            if m["held"].get(sender, (None, None))[1] == attempt:
                del m["held"][sender]
        elif action == "quit_group":
            self._take_answer(a, "release", row)
            m["job"] = None
        elif action == "abandon_request":
            key = m["job"]["key"] if m["job"] is not None else None
            if self.scheme == "timeout" and key is not None:  # R1332: the back-off, as the spec computes it
                k = m["timeouts"][key] = m["timeouts"].get(key, 0) + 1
                m["backoff_until"] = step + compute_backoff(a.id, k, self.backoff)
            m["request"] = None
            m["job"] = None
            m["offers_in"] = []
        elif action in ("select_partners", "take_late_offers"):
            r = m["request"]
            if action == "select_partners" and r is not None and m["job"] is not None:
                key = m["job"]["key"]
                current = [(x, pos) for x, att, pos in m["offers_in"] if att == r["attempt"]]
                chosen, _ = compute_partner_selection(current, (key[0], key[1]), r["need"], self.scenario.moves)
                got = [to[0] for kind, _, to in sent if kind == "accept"]
                if got != chosen:
                    raise fail(f"accepts agents {got} for attempt {r['attempt']}; of the offers "
                               f"{quote([[x, list(pos)] for x, pos in current])} R1323 accepts the {r['need']} "
                               f"closest to {list(key[:2])} ({'Chebyshev' if self.scenario.moves == 8 else 'Manhattan'} "
                               f"distance, ties to the smaller id): {chosen} (R1853)")
            if m["request"] is not None:
                if action == "select_partners":
                    m["request"]["partners"] = []
                    m["request"]["window_done"] = True
                m["request"]["partners"] += [to[0] for kind, _, to in sent if kind == "accept"]
            m["offers_in"] = []


#: R1872: the protocols the agent level plays, each with its proxying logic.
PROXY_LOGICS = {"ccp": ProxyLogic, "ccp-coordinator": ProxyCoordinatorLogic, "ccp-batch": ProxyBatchLogic,
                "hcp": ProxyHCPLogic}


class ProxyEngine(Engine):
    """R1822-R1823: the reference step with remote agents' module runs replaced by requests."""

    def __init__(self, scenario, options: RunOptions, sink, proc: ImplProcess, session: int,
                 remote: list[int]):
        super().__init__(scenario, options, sink)
        self.logic = PROXY_LOGICS[options.protocol](self)  # rebind the tables to the proxying logic (R602)
        self.tables = self._bind_tables()
        for a in self.agents:
            self.logic.init_agent(a)
        self.proc = proc
        self.session = session
        self.remote = sorted(remote)
        self.logic.remote = set(self.remote)
        self.requests = 0
        self.by_key = options.protocol == "ccp-batch"  # R1880
        self.hcp = options.protocol == "hcp"  # R1828

    # -- what a remote agent perceives (R1822) ------------------------------------------------
    @staticmethod
    def _wire_payload(payload: dict) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in sorted(payload.items())}

    def _here(self, a: Agent) -> list[dict]:
        return [{"object": list(o.key), "committed": self.committed.get(o.key, 0),
                 "at_location": o.position == o.location}
                for o in sorted(self.objects, key=lambda o: o.key) if not o.delivered and o.position == a.position]

    def _sensed(self, a: Agent) -> list[dict]:
        r = self.scenario.sensor_range
        return [{"object": list(o.key), "position": list(o.position)}
                for o in sorted(self.objects, key=lambda o: o.key)
                if not o.delivered and is_sensed(a.position, o.position, r)]

    def _ask(self, a: Agent, kind: str) -> dict:
        body: dict[str, Any] = {"type": kind, "session": self.session, "agent": a.id, "step": self.step_no,
                                "position": list(a.position)}
        if kind == "agent_step":
            body["sensed"] = self._sensed(a)
            body["inbox"] = [{"id": m.id, "kind": m.kind, "from": m.sender, "sent_at": m.sent_at,
                              "payload": self._wire_payload(m.payload)} for m in a.inbox]
        body["here"] = self._here(a)
        self.requests += 1
        reply = self.proc.request(body)
        if reply["type"] == "error":
            raise AgentViolation(self.step_no, a.id, f"{kind} refused: {reply['code']}: {quote(reply['message'], 160)}")
        a.mem["move"] = tuple(reply["move"]) if reply["move"] is not None else None
        return reply

    # -- applying a remote agent's transitions (R1825) ----------------------------------------
    def _fail(self, a: Agent, message: str) -> AgentViolation:
        return AgentViolation(self.step_no, a.id, message)

    def _key(self, a: Agent, value: Any, what: str):
        if not (isinstance(value, list) and len(value) == 5 and all(type(x) is int for x in value)):
            raise self._fail(a, f"{what} names {quote(value)}, which is not an object key [lx, ly, dx, dy, n] (R1822)")
        key = tuple(value)
        if key not in self.object_by_key:
            raise self._fail(a, f"{what} names {list(key)}, which is no object of the world")
        return key

    def _send_all(self, a: Agent, sends: list[dict], row=None) -> list[tuple[str, dict, tuple | None]]:
        """R1825, R1829: check and send the messages a row's action sends; returns them as sent."""
        out = []
        payloads = HCP_PAYLOADS if self.hcp else PAYLOADS
        kinds = None
        if self.hcp and row is not None:  # R1830: only the kinds of the row's records cell (SPEC.md R1313)
            kinds = sorted({k for rp in row.records if rp.topic == "message_sent" for k in rp.kinds})
        if kinds is not None:  # R1830: and as many as the cell's count says (exactly one, ?, *, +)
            for rp in row.records:
                if rp.topic != "message_sent":
                    continue
                n = sum(1 for x in sends if x["kind"] in rp.kinds)
                bad = {"": n != 1, "?": n > 1, "+": n < 1}.get(rp.count, False)
                if bad:
                    want = {"": "exactly one", "?": "at most one", "+": "at least one"}[rp.count]
                    raise self._fail(a, f"row {row.source} --{row.event}--> {row.target} sends {n} "
                                     f"{'|'.join(rp.kinds)} message(s); its records cell says {want} (R1830)")
        for s in sends:
            kind, payload = s["kind"], s["payload"]
            if kinds is not None and kind not in kinds:
                raise self._fail(a, f"row {row.source} --{row.event}--> {row.target} sends a {kind} message; "
                                 f"it may send {' or '.join(kinds) if kinds else 'none'} (R1830)")
            fields = payloads.get(kind)
            if fields is None:
                raise self._fail(a, f"sends a message of kind {kind!r}, which {self.options.protocol} does not have "
                                 f"(R1825, R1829)")
            if sorted(payload) != sorted(fields):
                raise self._fail(a, f"{kind} payload has fields {sorted(payload)}, expected {sorted(fields)} "
                                 f"({'R1829' if self.hcp else 'R1825'})")
            p = dict(payload)
            for name in ("attempt", "found", "step", "round", "start", "finish"):
                if name in p and (type(p[name]) is not int or p[name] < 0):
                    raise self._fail(a, f"{kind} {name} {quote(p[name])} is not an integer >= 0 (R1825, R1829)")
            if "agents" in p and not (isinstance(p["agents"], list) and all(type(x) is int for x in p["agents"])):
                raise self._fail(a, f"{kind} agents {quote(p['agents'])} is not a list of agent ids (R1825)")
            if "object" in p:
                p["object"] = self._key(a, p["object"], f"a {kind} message")
            for cell in ("position", "stamp"):
                if cell in p:
                    v = p[cell]
                    if not (isinstance(v, list) and len(v) == 2 and all(type(x) is int for x in v)):
                        raise self._fail(a, f"{kind} {cell} {quote(v)} is not a pair of integers")
                    p[cell] = tuple(v)
            if kind == "search_done":
                a.mem["search_end"] = self.step_no
            to = s["to"]
            if self.hcp and (to is None) != (kind in HCP_BROADCASTS):
                raise self._fail(a, f"{kind} message addressed to {quote(to)}: HCP's {kind} goes "
                                 f"{'to every other agent (to: null)' if kind in HCP_BROADCASTS else 'to one agent'} "
                                 f"(R1829)")
            if self.hcp and to is not None and len(to) != 1:
                raise self._fail(a, f"{kind} message addressed to {quote(to)}: it answers one agent (R1829)")
            if to is not None:
                bad = [r for r in to if not 0 <= r < len(self.agents) or r == a.id]
                if bad or len(set(to)) != len(to):
                    raise self._fail(a, f"{kind} message addressed to {to}: recipients are other agents, once each")
                to = tuple(to)
            self.send(a, kind, p, to)
            out.append((kind, p, to))
        return out

    def _first_enabled(self, a: Agent, module: str):
        """R603, R1853: the first row of the module's current state whose event and guard hold, evaluated
        as the reference evaluates them on the harness's account of the agent (R1854)."""
        try:
            for t, event, guard, _ in self.tables[module][a.modules[module]]:
                if event(a) and (guard is None or guard(a)):
                    return t
        except (InterpreterBug, KeyError, TypeError, IndexError, AttributeError, ValueError) as err:
            raise self._fail(a, f"its {module} module in {a.modules[module]} cannot be evaluated on the harness's "
                             f"account of it: its earlier replies do not add up ({type(err).__name__}: {err}; "
                             f"R1854)") from None
        return None

    def _meaning(self, row, module: str) -> str:
        """R1352: what the row's event (and guard) hold, in the words of the spec's names table."""
        parts = []
        for kind, name in (("event", row.event), ("guard", row.guard)):
            m = self.protocol.meaning(kind, name, module) if name else None
            if m is not None:
                parts.append(f"{name}: {m.meaning}")
        return "; ".join(parts) or row.event

    def _check_fixpoint(self, a: Agent, module: str) -> None:
        """R603, R1853: a module runs until no row of its state holds."""
        row = self._first_enabled(a, module)
        if row is not None:
            raise self._fail(a, f"its {module} module stops in {row.source}, but {row.source} --{row.event}--> "
                             f"{row.target} holds ({self._meaning(row, module)}) (R603, R1853)")

    def _apply(self, a: Agent, transitions: list[dict], settle: bool) -> int:
        last = 0
        closed = 1 if settle else 0  # R1853: HCP modules before this index have been checked at their fixpoint
        for t in transitions:
            module = t["module"]
            if settle and module != "motion":
                raise self._fail(a, f"a settle reply may only fire motion transitions, got {module} (R1823)")
            order = _MODULE_ORDER.index(module)
            if order < last:
                raise self._fail(a, f"{module} transition listed after a later module's (modules run search, "
                                 f"motion, comm, R1822)")
            last = order
            machine = self.protocol.module(module)
            src, event, dst = t["from"], t["event"], t["to"]
            if a.modules[module] != src:
                raise self._fail(a, f"{module} transition from {src} but the module is in {a.modules[module]}")
            row = next((r for r in machine.transitions if (r.source, r.event, r.target) == (src, event, dst)), None)
            if row is None:
                raise self._fail(a, f"{module} {src} --{event}--> {dst} is not a row of the spec's table")
            if self.hcp:  # R603, R1853: the modules before this one are done; this row is the first that holds
                for k in range(closed, order):
                    self._check_fixpoint(a, _MODULE_ORDER[k])
                closed = order
                want = self._first_enabled(a, module)
                if want is None or (want.source, want.event, want.target) != (src, event, dst):
                    held = f"{want.source} --{want.event}--> {want.target}" if want else "no row of " + src
                    raise self._fail(a, f"fires {module} {src} --{event}--> {dst} ({self._meaning(row, module)}), "
                                     f"but on the harness's account of it the first row that holds is {held} "
                                     f"(R603, R1853)")
            before = a.state(self.protocol)
            self._effects(a, module, row, t)
            a.modules[module] = dst
            record = {"step": self.step_no, "agent": a.id, "module": module, "from": src, "event": event,
                      "to": dst}
            if module == "motion":  # R1215: the motion target after the row, as the engine records it
                record["target"] = self.object_by_key[a.target].id if a.target is not None else None
            self.emit(TOPIC_FSA, record)
            if row.realizes:
                after = a.state(self.protocol)
                if not self.protocol.global_machine.allows(before, row.realizes, after):
                    raise self._fail(a, f"{module} row does not realize {before} --{row.realizes}--> {after}")
                self.emit(TOPIC_FSA, {"step": self.step_no, "agent": a.id, "module": "agent", "from": before,
                                      "event": row.realizes, "to": after})
        if self.hcp:
            for k in range(closed, 2 if settle else len(_MODULE_ORDER)):
                self._check_fixpoint(a, _MODULE_ORDER[k])
        return len(transitions)

    def _effects(self, a: Agent, module: str, row, t: dict) -> None:
        """R1825: check what the world can check of a claimed transition and apply its effects."""
        logic = self.logic
        event, action = row.event, row.action
        extra = sorted(k for k in ("found", "object", "decision", "schedule") if k in t)
        allowed = {"record_found": ["found"], "take_next_object": ["object"], "close_round": ["decision"],
                   "decide_round": ["decision"], "adopt_schedule": ["schedule"], "adopt_batch": ["schedule"],
                   "finish_coordination": ["schedule"], "take_own_object": ["object"],
                   "take_partner_object": ["object"]}.get(action, [])  # R1825, R1830
        if [k for k in extra if k not in allowed]:
            raise self._fail(a, f"{module} {row.source} --{event}--> {row.target} carries {extra}, "
                             f"which belong to other rows (R1825)")
        for k in allowed:
            if k not in t and k != "decision":
                raise self._fail(a, f"{module} {row.source} --{event}--> {row.target} must carry {k!r} (R1825)")
        if module == "motion" and event == "reach" and not logic.event_reach(a):
            raise self._fail(a, f"claims reach at {list(a.position)} but its object is at "
                             f"{list(a.target[:2])} (R802)")
        if module == "motion" and event == "enough_agents" and not logic.event_enough_agents(a):
            obj = self.object_by_key[a.target]
            raise self._fail(a, f"claims enough_agents for object {obj.id} with {self.committed.get(a.target, 0)} "
                             f"of its {obj.agents_needed} agents waiting (R803)")
        if module == "motion" and event == "arrive" and not logic.event_arrive(a):
            raise self._fail(a, f"claims arrive at {list(a.position)} but the destination is "
                             f"{list(a.target[2:4])} (R804)")
        if self.hcp and module == "motion" and event == "task_done" and not logic.event_task_done(a):
            m = a.mem
            raise self._fail(a, f"finishes before it can know the task is done: it knows the found counts of agents "
                             f"{sorted(m['found_counts'])} and counted {m['delivered']} deliveries (R1340, R1853)")
        if "found" in t:
            r = self.scenario.sensor_range
            for value in t["found"]:
                key = self._key(a, value, "found")
                obj = self.object_by_key[key]
                if not is_sensed(a.position, obj.position, r):
                    raise self._fail(a, f"reports finding object {obj.id} at {list(obj.position)}, "
                                     f"{get_distance(a.position, obj.position)} cells away (sensor range {r})")
                self.emit(TOPIC_OBJECT, {"step": self.step_no, "object": obj.id, "event": "found",
                                         "agents": [a.id], "position": list(obj.position)})
        if "decision" in t:  # R1825: emitted where the reference emits it, before the next selection is sent
            decision = self._decision_ids(a, t["decision"]) if self.by_key else t["decision"]
            self.emit(TOPIC_DECISION, {"step": self.step_no, "agent": a.id, **decision})
        sent = self._send_all(a, t.get("send", []), row)
        if self.hcp:  # R1853-R1854: HCP's effects, on the agent's account
            for k in ("object",):
                if k in t:
                    self._key(a, t[k], row.event)
            return logic.process_remote_row(a, module, row, t, sent)
        if action == "take_next_object":
            key = self._key(a, t["object"], "next_object")
            if self.object_by_key[key].delivered:
                raise self._fail(a, f"takes object {self.object_by_key[key].id}, which is already delivered")
            a.target = key
        elif action in ("join", "lift", "release", "finish"):
            getattr(logic, f"action_{action}")(a)
        elif action == "start_coordination":
            a.mem["coord_start"] = self.step_no
        if action == "finish_coordination" and a.mem.get("coord_start") is None:
            a.mem["coord_start"] = a.mem["coord_end"] = self.step_no  # R1423: no batch ever started
        if action == "adopt_batch":
            a.mem["coord_end"] = self.step_no
        if "schedule" in t:
            sched = t["schedule"]
            if self.by_key:  # R1880: ccp-batch names objects by key; the records name them by id
                sched = {"schedule": [dict(x, object=self.object_by_key[self._key(a, x["object"], "schedule")].id)
                                      for x in sched["schedule"]], "makespan": sched["makespan"]}
            ids = [x["object"] for x in sched["schedule"]]
            if any(not 0 <= i < len(self.objects) for i in ids):
                raise self._fail(a, f"schedule names object ids {ids}; the world has {len(self.objects)} objects")
            a.mem["key_of"] = [o.key for o in self.objects]
            a.mem["tasks"] = [self.objects[x["object"]].key for x in sched["schedule"] if a.id in x["agents"]]
            self.emit(TOPIC_SCHEDULE, {"step": self.step_no, "agent": a.id, "schedule": sched["schedule"],
                                       "makespan": sched["makespan"]})

    def _decision_ids(self, a: Agent, d: dict) -> dict:
        """R1880: a ccp-batch decision names objects by key on the wire; the record names them by id,
        and the agent's batches (for the summary, R1113) follow from it."""
        def oid(value, what):
            return self.object_by_key[self._key(a, value, what)].id

        out = dict(d, opt=oid(d["opt"], "decision opt"), selections=[[s, oid(k, "a selection")]
                                                                     for s, k in d["selections"]])
        if "batch" in d:
            b = d["batch"]
            out["batch"] = dict(b, objects=[oid(k, "a batch") for k in b["objects"]])
            batches = a.mem.setdefault("batches", [])
            if b["index"] == len(batches):
                batches.append((b["start"], len(b["objects"])))
                if a.mem.get("coord_start") is None:
                    a.mem["coord_start"] = b["start"]
        return out

    # -- the step (R606 with R1822-R1824) -----------------------------------------------------
    def step(self) -> "Engine":
        interval = self.options.keyframe_interval
        if interval and self.step_no % interval == 0:
            self.emit(TOPIC_KEYFRAME, self.keyframe())
        self._deliver()
        remote = self.logic.remote
        for a in self.agents:
            if a.id in remote:
                if self.hcp:
                    self.logic.begin_remote_step(a)  # R1854
                self._apply(a, self._ask(a, "agent_step")["transitions"], settle=False)
            else:
                self.logic.begin_step(a)
                for m in self.protocol.modules:
                    self.run_module(a, m.name)
        passes = 0
        while any(self._settle(a) for a in self.agents):
            passes += 1
            if passes > 64 * len(self.agents):
                raise self._fail(self.agents[0], "the settle phase did not reach a fixpoint")
        for a in self.agents:
            if a.id in remote and a.mem.get("move") is not None and \
                    self.protocol.module("motion").activity(a.modules["motion"]) is None:
                raise self._fail(a, f"asks to move toward {list(a.mem['move'])} while {a.modules['motion']}, "
                                 f"a state without a move activity (R1824)")
        self._move_phase()
        self.step_no += 1
        return self

    def _settle(self, a: Agent) -> int:
        if a.id in self.logic.remote:
            return self._apply(a, self._ask(a, "agent_settle")["transitions"], settle=True)
        return self.run_module(a, "motion")


def check_agent_run(events: list[tuple[str, int, dict]], summary: dict, expect: dict, n: int) -> str | None:
    """R1827: a mixed run conforms when it finished, every replica equals the spec's schedule and
    execution followed it (each object picked up at its start and delivered at its finish by exactly
    its assigned agents)."""
    if summary["verdict"] != expect["verdict"]:
        return f"run ended {summary['verdict']}, expected {expect['verdict']}: {quote(summary.get('detail', {}), 240)}"

    if expect.get("schedule") is None:  # R1873: HCP computes no schedule; its verdict and makespan decide
        if summary["makespan"] != expect["makespan"]:
            return f"makespan {summary['makespan']}, expected {expect['makespan']}"
        return None
    want = {"schedule": expect["schedule"], "makespan": expect["schedule_makespan"]}
    replicas = {r["agent"]: r for t, _, r in events if t == TOPIC_SCHEDULE}
    for j in range(n):
        if j not in replicas:
            return f"agent {j} never reported a schedule (R706)"
        diff = compare_schedules(want, replicas[j])
        if diff:
            return f"agent {j}'s schedule replica differs from the spec's: {diff}"
    pickups = {r["object"]: (r["step"], r["agents"]) for t, _, r in events if t == TOPIC_OBJECT and r["event"] == "pickup"}
    drops = {r["object"]: (r["step"], r["agents"]) for t, _, r in events if t == TOPIC_OBJECT and r["event"] == "delivered"}
    for x in expect["schedule"]:
        o = x["object"]
        for what, seen, step in (("picked up", pickups, x["start"]), ("delivered", drops, x["finish"])):
            got = seen.get(o)
            if got is None:
                return f"object {o} never {what}"
            if got != (step, x["agents"]):
                return (f"object {o} {what} at step {got[0]} by agents {got[1]}; the schedule says step {step} "
                        f"by agents {x['agents']} (R1002)")
    if summary["makespan"] != expect["makespan"]:
        dash = lambda v: "-" if v is None else v  # noqa: E731 - R2214
        return f"makespan {dash(summary['makespan'])}, expected {dash(expect['makespan'])}"
    return None


def run_agent_vector(session, vector: Any) -> tuple[str, str]:
    """R1820-R1827: run one agent vector and judge it."""
    data = vector.data
    proc = session.get()
    sid = session.next_session
    session.next_session += 1
    scenario = parse_scenario(data["scenario"], source=vector.file)
    for j in data["agents"]:
        start = {"type": "agent_start", "session": sid, "agent": j, "protocol": data["protocol"], "world": data["world"]}
        if data.get("protocol_options"):
            start["protocol_options"] = data["protocol_options"]  # R1880
        reply = proc.request(start)
        if reply["type"] == "error":
            return "fail", explain_content(f"agent_start for agent {j} refused", proc.last_request,
                                           "an agent_start_ok reply", reply)
    sink = ListSink()
    from ..spec.options import parse_protocol_options

    extra = parse_protocol_options(data["protocol"], dict(data.get("protocol_options") or {}))
    engine = ProxyEngine(scenario, RunOptions(protocol=data["protocol"], extra=extra), sink, proc, sid,
                         data["agents"])
    try:
        result = engine.run()
    except AgentViolation as v:  # R1807: the exchange that broke the rule
        return "fail", explain_content(str(v), proc.last_request, "a reply that R1822-R1825 allow", proc.last_reply)
    except InterpreterBug as bug:
        return "fail", f"step {engine.step_no}: the run broke a world invariant: {bug}"
    for j in data["agents"]:
        proc.request({"type": "agent_end", "session": sid, "agent": j})
    problem = check_agent_run(sink.events, result.summary, data["expect"], scenario.agents)
    if problem is None:
        violations = check_properties(sink.events, scenario, finished=data["expect"]["verdict"] == "finished")  # R1855
        problem = "; ".join(violations[:3]) if violations else None
    if problem:
        return "fail", problem
    return judge_mixed_run(sink.events, scenario, engine.options, data["expect"].get("digest"))


def judge_mixed_run(events: list, scenario, options: RunOptions, digest: str | None = None) -> tuple[str, str]:
    """R1881, R1855: a mixed run that passed R1827 passes only ``exact``: its events are the all-reference
    run's (``digest``, the vector's ``expect.digest``, when given).  Otherwise it fails with the first
    divergence and the stream rules it breaks (R1865, R1867, R1878, R1886; for HCP also R1884, R1885,
    R1895 and R1896), which explain the failure but never excuse it (R1864)."""
    from ..refimpl.engine import run_scenario
    from .checks import judge_events
    from .stream import (check_abandon_order, check_lifts, check_messages, check_priority, check_records,
                         check_step_order, check_task_done, check_window_close)

    def reference() -> list:
        sink = ListSink()
        run_scenario(scenario, options, sink)
        return sink.events

    if digest is None:
        from .checks import compute_events_digest

        digest = compute_events_digest(reference())
    first = judge_events(events, digest, options.protocol, reference)
    if first is None:
        return "pass", "exact"
    steps = next((r.get("steps") for t, _, r in reversed(events) if t == "summary"), None)
    violations = (check_messages(events, latency=scenario.latency, n_agents=scenario.agents, steps=steps)
                  + check_step_order(events, options.protocol) + check_records(events, scenario, options.protocol)
                  + check_lifts(events, scenario) + check_priority(events, scenario, options.protocol, dict(options.extra))
                  + check_abandon_order(events, options.protocol)  # R1855
                  + check_window_close(events, scenario, options.protocol)  # R1895
                  + check_task_done(events, scenario, options.protocol))  # R1896
    broken = "; ".join(violations[:3]) if violations else \
        "it breaks no stream rule the agent level checks (R1881), but every event is determined (R1864)"
    return "fail", f"differs from the all-reference run at {first}; {broken}"
