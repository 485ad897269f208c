"""State machines as data: CCP's global FSA (paper Fig. 2) and its modules (Fig. 3) (SPEC.md ch. 6).

A :class:`Machine` is a transition table.  Each row is (source, event, guard, action, target);
events, guards and actions are *names*, bound to functions by an implementation (R602).  The
reference simulator executes these tables (R603); tests load them into networkx graphs.

>>> CCP_MOTION.initial, CCP_MOTION.outgoing("WAITING")[0].target
('SWEEPING', 'MOVING')
"""

from __future__ import annotations

from dataclasses import dataclass


__all__ = [
    "Transition",
    "Machine",
    "ProjectionRule",
    "Protocol",
    "CCP_GLOBAL",
    "CCP_SEARCH",
    "CCP_COMM",
    "CCP_MOTION",
    "CCP_PROJECTION",
    "CCP",
    "HCP_GLOBAL",
    "HCP_SEARCH",
    "HCP_MOTION",
    "HCP_COMM",
    "HCP_PROJECTION",
    "HCP",
    "CCP_COORDINATOR_GLOBAL",
    "CCP_COORDINATOR_COMM",
    "CCP_COORDINATOR",
    "CCP_BATCH_GLOBAL",
    "CCP_BATCH_COMM",
    "CCP_BATCH_MOTION",
    "CCP_BATCH_PROJECTION",
    "CCP_BATCH",
    "PROTOCOLS",
    "get_protocol",
    "compute_global_state",
    "machine_to_graph",
    "machine_to_dot",
]


@dataclass(frozen=True, slots=True)
class Transition:
    """R602: one row: in ``source`` on ``event``, if ``guard``, do ``action`` and enter ``target``.

    ``realizes`` names the global (Fig. 2) event this module row realizes, if any.
    """

    source: str
    event: str
    target: str
    guard: str | None = None
    action: str | None = None
    realizes: str | None = None


@dataclass(frozen=True)
class Machine:
    """R601: a finite state automaton given as a table; rows are tried in table order (R603)."""

    name: str
    states: tuple[str, ...]
    initial: str
    final: tuple[str, ...]
    transitions: tuple[Transition, ...]
    activities: tuple[tuple[str, str], ...] = ()  # (state, activity performed in the move phase)

    def outgoing(self, state: str) -> tuple[Transition, ...]:
        """The rows leaving ``state``, in table order."""
        return tuple(t for t in self.transitions if t.source == state)

    def activity(self, state: str) -> str | None:
        """R604: the activity a module performs in ``state`` during the move phase."""
        return dict(self.activities).get(state)

    @property
    def events(self) -> tuple[str, ...]:
        return tuple(sorted({t.event for t in self.transitions}))

    def allows(self, source: str, event: str, target: str) -> bool:
        """Whether some row goes from ``source`` on ``event`` to ``target`` (trace validation)."""
        return any(t.source == source and t.event == event and t.target == target for t in self.transitions)


@dataclass(frozen=True, slots=True)
class ProjectionRule:
    """R605: module states (``None`` = any) that project onto a global state; first match wins."""

    search: str | None
    comm: str | None
    motion: str | None
    state: str


@dataclass(frozen=True)
class Protocol:
    """A protocol's tables: the global FSA, one FSA per module, and the projection between them."""

    name: str
    global_machine: Machine
    modules: tuple[Machine, ...]  # in the order a step runs them (R606): search, motion, comm
    projection: tuple[ProjectionRule, ...]

    def module(self, name: str) -> Machine:
        return next(m for m in self.modules if m.name == name)


T = Transition

#: R802-R804: the cooperative carry cycle shared by the CCP family's motion modules ...
CARRY_ROWS = (
    T("HELPING", "reach", "WAITING", action="join", realizes="reach"),
    T("WAITING", "enough_agents", "MOVING", action="lift", realizes="enough_agents"),
    T("MOVING", "arrive", "DECISION", action="release", realizes="arrive"),
)
#: ... and the same cycle in their global FSAs (paper Fig. 2).
CARRY_GLOBAL_ROWS = tuple(Transition(t.source, t.event, t.target, t.guard, t.action) for t in CARRY_ROWS)
#: R604: what each motion state of the CCP family does in the move phase.
CARRY_ACTIVITIES = (("SWEEPING", "sweep"), ("HELPING", "go_to_object"), ("MOVING", "carry"))

#: R610: the CCP agent as one FSA (paper Fig. 2).
CCP_GLOBAL = Machine(
    name="ccp",
    states=("SEARCHING", "SELECTING", "DECISION", "HELPING", "WAITING", "MOVING", "FINISH"),
    initial="SEARCHING",
    final=("FINISH",),
    transitions=(
        T("SEARCHING", "object_found", "SEARCHING", action="broadcast_found"),
        T("SEARCHING", "search_complete", "SEARCHING", action="broadcast_search_done"),
        T("SEARCHING", "all_searched", "SELECTING", action="start_coordination"),
        T("SELECTING", "round_closed", "SELECTING", guard="objects_remain", action="close_round"),
        T("SELECTING", "schedule_complete", "DECISION", action="adopt_schedule"),
        T("DECISION", "next_object", "HELPING", action="take_next_object"),
        T("DECISION", "all_finished", "FINISH", action="finish"),
        *CARRY_GLOBAL_ROWS,
    ),
)

#: R611: the search module (paper Fig. 3): sense each step until the sweep is complete.
CCP_SEARCH = Machine(
    name="search",
    states=("SEARCHING", "DONE"),
    initial="SEARCHING",
    final=("DONE",),
    transitions=(
        T("SEARCHING", "object_found", "SEARCHING", action="record_found"),
        T("SEARCHING", "search_complete", "DONE"),
    ),
)

#: R612: the comm module: announce found objects, await everyone, run the coordination rounds.
CCP_COMM = Machine(
    name="comm",
    states=("ANNOUNCING", "AWAITING", "SELECTING", "SCHEDULED"),
    initial="ANNOUNCING",
    final=("SCHEDULED",),
    transitions=(
        T("ANNOUNCING", "object_found", "ANNOUNCING", action="broadcast_found", realizes="object_found"),
        T("ANNOUNCING", "search_complete", "AWAITING", action="broadcast_search_done", realizes="search_complete"),
        T("AWAITING", "all_searched", "SELECTING", action="start_coordination", realizes="all_searched"),
        T("SELECTING", "schedule_complete", "SCHEDULED", guard="no_objects_remain", action="adopt_schedule"),
        T("SELECTING", "round_closed", "SELECTING", guard="objects_remain", action="close_round",
          realizes="round_closed"),
    ),
)

#: R613: the motion module: sweep, wait for the schedule, then help / wait / move per object.
CCP_MOTION = Machine(
    name="motion",
    states=("SWEEPING", "IDLE", "DECISION", "HELPING", "WAITING", "MOVING", "FINISH"),
    initial="SWEEPING",
    final=("FINISH",),
    transitions=(
        T("SWEEPING", "search_complete", "IDLE"),
        T("IDLE", "schedule_complete", "DECISION", realizes="schedule_complete"),
        T("DECISION", "next_object", "HELPING", guard="has_next_object", action="take_next_object",
          realizes="next_object"),
        T("DECISION", "all_finished", "FINISH", guard="no_next_object", action="finish",
          realizes="all_finished"),
        *CARRY_ROWS,
    ),
    activities=CARRY_ACTIVITIES,
)

#: R605: how module states project onto the Fig. 2 state.
CCP_PROJECTION = (
    ProjectionRule(None, None, "FINISH", "FINISH"),
    ProjectionRule(None, None, "DECISION", "DECISION"),
    ProjectionRule(None, None, "HELPING", "HELPING"),
    ProjectionRule(None, None, "WAITING", "WAITING"),
    ProjectionRule(None, None, "MOVING", "MOVING"),
    ProjectionRule(None, "SELECTING", None, "SELECTING"),
    ProjectionRule(None, "SCHEDULED", "IDLE", "SELECTING"),
    ProjectionRule(None, None, None, "SEARCHING"),
)

CCP = Protocol("ccp", CCP_GLOBAL, (CCP_SEARCH, CCP_MOTION, CCP_COMM), CCP_PROJECTION)

# -- HCP, the help-based cooperation protocol (paper 2.3; SPEC.md chapter 13) ----------------

#: R1310: the HCP agent as one FSA (reconstructed from paper 2.3; the states an observer sees).
HCP_GLOBAL = Machine(
    name="hcp",
    states=("SEARCHING", "DECISION", "HELPING", "WAITING", "MOVING", "OFFERING", "BACKOFF", "IDLE", "FINISH"),
    initial="SEARCHING",
    final=("FINISH",),
    transitions=(
        T("SEARCHING", "object_found", "DECISION", action="suspend_sweep"),
        T("SEARCHING", "search_complete", "DECISION"),
        T("SEARCHING", "offer", "OFFERING", action="pause"),
        T("DECISION", "next_object", "HELPING", action="take_own_object"),
        T("DECISION", "back_off", "BACKOFF"),
        T("DECISION", "resume_search", "SEARCHING"),
        T("DECISION", "search_finished", "IDLE"),
        T("HELPING", "reach", "WAITING", action="join"),
        T("HELPING", "dismissed", "DECISION", action="leave"),
        T("WAITING", "enough_agents", "MOVING", action="lift"),
        T("WAITING", "dismissed", "DECISION", action="leave"),
        T("MOVING", "arrive", "DECISION", action="release"),
        T("OFFERING", "accepted", "HELPING", action="take_partner_object"),
        T("OFFERING", "released", "DECISION"),
        T("BACKOFF", "offer", "OFFERING", action="pause"),
        T("BACKOFF", "backoff_over", "DECISION"),
        T("IDLE", "offer", "OFFERING", action="pause"),
        T("IDLE", "task_done", "FINISH", action="finish"),
    ),
)

#: R1311: HCP's search module: sense while sweeping, until the sweep is complete.
HCP_SEARCH = Machine(
    name="search",
    states=("SEARCHING", "DONE"),
    initial="SEARCHING",
    final=("DONE",),
    transitions=(
        T("SEARCHING", "object_found", "SEARCHING", guard="is_sweeping", action="record_found"),
        T("SEARCHING", "search_complete", "DONE"),
    ),
)

#: R1312: HCP's motion module: sweep, handle own objects one at a time, help, return, finish.
HCP_MOTION = Machine(
    name="motion",
    states=("SWEEPING", "RETURNING", "DECISION", "HELPING", "WAITING", "MOVING", "PAUSED", "BACKOFF", "IDLE",
            "FINISH"),
    initial="SWEEPING",
    final=("FINISH",),
    transitions=(
        T("SWEEPING", "object_found", "DECISION", action="suspend_sweep", realizes="object_found"),
        T("SWEEPING", "offer_sent", "PAUSED", action="pause", realizes="offer"),
        T("SWEEPING", "search_complete", "DECISION", realizes="search_complete"),
        T("RETURNING", "offer_sent", "PAUSED", action="pause", realizes="offer"),
        T("RETURNING", "reach_resume_point", "SWEEPING", action="resume_sweep"),
        T("DECISION", "next_object", "HELPING", guard="may_take_own_object", action="take_own_object",
          realizes="next_object"),
        T("DECISION", "back_off", "BACKOFF", guard="is_backing_off", realizes="back_off"),
        T("DECISION", "resume_search", "RETURNING", guard="sweep_unfinished", realizes="resume_search"),
        T("DECISION", "search_finished", "IDLE", guard="sweep_finished", realizes="search_finished"),
        T("HELPING", "dismissed", "DECISION", action="leave", realizes="dismissed"),
        T("HELPING", "reach", "WAITING", action="join", realizes="reach"),
        T("WAITING", "dismissed", "DECISION", action="leave", realizes="dismissed"),
        T("WAITING", "enough_agents", "MOVING", action="lift", realizes="enough_agents"),
        T("MOVING", "arrive", "DECISION", action="release", realizes="arrive"),
        T("PAUSED", "accepted", "HELPING", action="take_partner_object", realizes="accepted"),
        T("PAUSED", "released", "DECISION", realizes="released"),
        T("BACKOFF", "offer_sent", "PAUSED", action="pause", realizes="offer"),
        T("BACKOFF", "backoff_over", "DECISION", realizes="backoff_over"),
        T("IDLE", "offer_sent", "PAUSED", action="pause", realizes="offer"),
        T("IDLE", "task_done", "FINISH", action="finish", realizes="task_done"),
    ),
    activities=(("SWEEPING", "sweep"), ("RETURNING", "return_to_sweep"), ("HELPING", "go_to_object"),
                ("MOVING", "carry")),
)

#: R1313: HCP's comm module: request help, offer help, accept / release, close, announce.
HCP_COMM = Machine(
    name="comm",
    states=("LISTENING", "OFFERING", "PARTNER", "REQUESTING", "GROUPED", "DONE"),
    initial="LISTENING",
    final=("DONE",),
    transitions=(
        T("LISTENING", "delivery_made", "LISTENING", action="broadcast_delivered"),
        T("LISTENING", "search_complete", "LISTENING", guard="search_unannounced", action="broadcast_search_done"),
        T("LISTENING", "stale_offer", "LISTENING", action="release_stale_offers"),
        T("LISTENING", "task_done", "DONE"),
        T("LISTENING", "request_due", "REQUESTING", action="broadcast_request"),
        T("LISTENING", "offer_due", "OFFERING", guard="is_free", action="send_offer"),
        T("OFFERING", "stale_offer", "OFFERING", action="release_stale_offers"),
        T("OFFERING", "accepted", "PARTNER", action="become_partner"),
        T("OFFERING", "released", "LISTENING", action="drop_request"),
        T("PARTNER", "stale_offer", "PARTNER", action="release_stale_offers"),
        T("PARTNER", "dismissed", "LISTENING", action="quit_group"),
        T("PARTNER", "job_over", "LISTENING"),
        T("REQUESTING", "job_over", "LISTENING"),
        T("REQUESTING", "outranked", "LISTENING", guard="is_short", action="abandon_request"),
        T("REQUESTING", "timed_out", "LISTENING", guard="is_short", action="abandon_request"),
        T("REQUESTING", "window_closed", "REQUESTING", action="select_partners"),
        T("REQUESTING", "late_offer", "REQUESTING", action="take_late_offers"),
        T("REQUESTING", "group_complete", "GROUPED", action="close_request"),
        T("GROUPED", "stale_offer", "GROUPED", action="release_stale_offers"),
        T("GROUPED", "job_over", "LISTENING"),
    ),
)

#: R1314: HCP's global state is its motion module's state, renamed where the two differ.
HCP_PROJECTION = (
    ProjectionRule(None, None, "SWEEPING", "SEARCHING"),
    ProjectionRule(None, None, "RETURNING", "SEARCHING"),
    ProjectionRule(None, None, "PAUSED", "OFFERING"),
    ProjectionRule(None, None, "DECISION", "DECISION"),
    ProjectionRule(None, None, "HELPING", "HELPING"),
    ProjectionRule(None, None, "WAITING", "WAITING"),
    ProjectionRule(None, None, "MOVING", "MOVING"),
    ProjectionRule(None, None, "BACKOFF", "BACKOFF"),
    ProjectionRule(None, None, "IDLE", "IDLE"),
    ProjectionRule(None, None, "FINISH", "FINISH"),
)

HCP = Protocol("hcp", HCP_GLOBAL, (HCP_SEARCH, HCP_MOTION, HCP_COMM), HCP_PROJECTION)

# -- CCP variants (SPEC.md chapter 14) --------------------------------------------------------

#: R1410: ccp-coordinator as one FSA: CCP's, with each round split into selections-in / result-in.
CCP_COORDINATOR_GLOBAL = Machine(
    name="ccp-coordinator",
    states=CCP_GLOBAL.states,
    initial="SEARCHING",
    final=("FINISH",),
    transitions=tuple(t for t in CCP_GLOBAL.transitions if t.event != "round_closed") + (
        T("SELECTING", "selections_in", "SELECTING", guard="is_coordinator", action="decide_round"),
        T("SELECTING", "result_in", "SELECTING", guard="round_pending", action="apply_result"),
    ),
)

#: R1411: ccp-coordinator's comm module: selections go to the coordinator, results come back.
CCP_COORDINATOR_COMM = Machine(
    name="comm",
    states=("ANNOUNCING", "AWAITING", "SELECTING", "SCHEDULED"),
    initial="ANNOUNCING",
    final=("SCHEDULED",),
    transitions=(
        T("ANNOUNCING", "object_found", "ANNOUNCING", action="broadcast_found", realizes="object_found"),
        T("ANNOUNCING", "search_complete", "AWAITING", action="broadcast_search_done", realizes="search_complete"),
        T("AWAITING", "all_searched", "SELECTING", action="start_coordination", realizes="all_searched"),
        T("SELECTING", "selections_in", "SELECTING", guard="is_coordinator", action="decide_round",
          realizes="selections_in"),
        T("SELECTING", "result_in", "SELECTING", guard="round_pending", action="apply_result",
          realizes="result_in"),
        T("SELECTING", "schedule_complete", "SCHEDULED", guard="no_objects_remain", action="adopt_schedule"),
    ),
)

CCP_COORDINATOR = Protocol("ccp-coordinator", CCP_COORDINATOR_GLOBAL, (CCP_SEARCH, CCP_MOTION, CCP_COORDINATOR_COMM),
                           CCP_PROJECTION)

#: R1420: ccp-batch as one FSA, as an observer sees it: coordination runs in batches in the
#: background (comm module) whatever the agent does, so the global states follow the motion module.
CCP_BATCH_GLOBAL = Machine(
    name="ccp-batch",
    states=("SEARCHING", "SELECTING", "DECISION", "HELPING", "WAITING", "MOVING", "FINISH"),
    initial="SEARCHING",
    final=("FINISH",),
    transitions=(
        T("SEARCHING", "search_complete", "SELECTING"),
        T("SELECTING", "tasks_ready", "DECISION"),
        T("DECISION", "next_object", "HELPING", action="take_next_object"),
        T("DECISION", "await_batch", "SELECTING"),
        T("DECISION", "all_finished", "FINISH", action="finish"),
        *CARRY_GLOBAL_ROWS,
    ),
)

#: R1421-R1424: ccp-batch's comm module: announce, start a batch every K objects, close its rounds.
CCP_BATCH_COMM = Machine(
    name="comm",
    states=("LISTENING", "SELECTING", "SCHEDULED"),
    initial="LISTENING",
    final=("SCHEDULED",),
    transitions=(
        T("LISTENING", "object_found", "LISTENING", action="broadcast_found"),
        T("LISTENING", "search_complete", "LISTENING", guard="search_unannounced", action="broadcast_search_done"),
        T("LISTENING", "batch_due", "SELECTING", action="start_batch"),
        T("LISTENING", "all_scheduled", "SCHEDULED", action="finish_coordination"),
        T("SELECTING", "object_found", "SELECTING", action="broadcast_found"),
        T("SELECTING", "search_complete", "SELECTING", guard="search_unannounced", action="broadcast_search_done"),
        T("SELECTING", "round_closed", "SELECTING", guard="objects_remain", action="close_round"),
        T("SELECTING", "batch_complete", "LISTENING", guard="no_objects_remain", action="adopt_batch"),
    ),
)

#: R1425: ccp-batch's motion module: sweep, then carry out each batch's tasks as they come.
CCP_BATCH_MOTION = Machine(
    name="motion",
    states=("SWEEPING", "IDLE", "DECISION", "HELPING", "WAITING", "MOVING", "FINISH"),
    initial="SWEEPING",
    final=("FINISH",),
    transitions=(
        T("SWEEPING", "search_complete", "IDLE", realizes="search_complete"),
        T("IDLE", "tasks_ready", "DECISION", realizes="tasks_ready"),
        T("DECISION", "next_object", "HELPING", guard="has_next_object", action="take_next_object",
          realizes="next_object"),
        T("DECISION", "all_finished", "FINISH", guard="all_scheduled_and_done", action="finish",
          realizes="all_finished"),
        T("DECISION", "await_batch", "IDLE", guard="awaiting_batch", realizes="await_batch"),
        *CARRY_ROWS,
    ),
    activities=CARRY_ACTIVITIES,
)

#: R1425: ccp-batch's projection: the motion module decides; IDLE is "awaiting coordination".
CCP_BATCH_PROJECTION = (
    ProjectionRule(None, None, "FINISH", "FINISH"),
    ProjectionRule(None, None, "DECISION", "DECISION"),
    ProjectionRule(None, None, "HELPING", "HELPING"),
    ProjectionRule(None, None, "WAITING", "WAITING"),
    ProjectionRule(None, None, "MOVING", "MOVING"),
    ProjectionRule(None, None, "IDLE", "SELECTING"),
    ProjectionRule(None, None, "SWEEPING", "SEARCHING"),
)

CCP_BATCH = Protocol("ccp-batch", CCP_BATCH_GLOBAL, (CCP_SEARCH, CCP_BATCH_MOTION, CCP_BATCH_COMM),
                     CCP_BATCH_PROJECTION)

#: Every protocol's tables by name.
PROTOCOLS: dict[str, Protocol] = {"ccp": CCP, "hcp": HCP, "ccp-coordinator": CCP_COORDINATOR,
                              "ccp-batch": CCP_BATCH}


def get_protocol(name: str) -> Protocol:
    """The tables of protocol ``name``."""
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise KeyError(f"unknown protocol {name!r}; known: {', '.join(sorted(PROTOCOLS))}") from None


def compute_global_state(protocol: Protocol, search: str, comm: str, motion: str) -> str:
    """R605: the global state of an agent whose modules are in these states."""
    for rule in protocol.projection:
        if all(want is None or want == got for want, got in ((rule.search, search), (rule.comm, comm),
                                                             (rule.motion, motion))):
            return rule.state
    raise ValueError(f"no projection for ({search}, {comm}, {motion})")


def machine_to_graph(machine: Machine) -> "nx.MultiDiGraph":
    """The table as a networkx multigraph; each edge carries its row's fields."""
    import networkx as nx  # imported here: the simulator itself never needs networkx

    g = nx.MultiDiGraph(name=machine.name)
    for s in machine.states:
        g.add_node(s, initial=(s == machine.initial), final=(s in machine.final))
    for k, t in enumerate(machine.transitions):
        g.add_edge(t.source, t.target, key=k, event=t.event, guard=t.guard, action=t.action)
    return g


def machine_to_dot(machine: Machine) -> str:
    """R601: the table as a Graphviz DOT digraph (deterministic text)."""
    lines = [f'digraph "{machine.name}" {{', "  rankdir=LR;", '  node [shape=circle, fontname="Helvetica"];']
    for s in machine.states:
        shape = "doublecircle" if s in machine.final else "circle"
        extra = ", style=bold" if s == machine.initial else ""
        lines.append(f'  "{s}" [shape={shape}{extra}];')
    for t in machine.transitions:
        label = t.event + (f" [{t.guard}]" if t.guard else "") + (f" / {t.action}" if t.action else "")
        lines.append(f'  "{t.source}" -> "{t.target}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"
