"""The Python API (SPEC.md chapter 25): run any protocol, read its results as records, open traces.

One call runs a scenario with any protocol and options, on the fast engine unless ``engine="step"``
(the reference) is asked for, and returns a :class:`Run` whose summary, per-agent costs, schedule
and (when asked) events are lists of plain records: ``pandas.DataFrame(run.agents)`` is a table.
``ostlab run`` is built on the same calls (R2509).

>>> import ostlab
>>> s = ostlab.generate_scenario(agents=3, objects=4, seed=1)
>>> r = ostlab.run(s, protocol="hcp", deadlock="timeout", timeout=20)
>>> r.verdict, r.makespan
('finished', 12128)
>>> r.agents[0]
{'agent': 0, 'cost': 12128, 'state': 'FINISH', 'search_end': 12001, 'tasks': 1}
>>> r.schedule[0]
{'object': 0, 'agent': 0, 'agents_needed': 1, 'found': 4963, 'planned_start': None, 'planned_finish': None,
 'pickup': 4964, 'delivered': 5366}
>>> ostlab.run(s, protocol="ccp", batch_size=4)
Traceback (most recent call last):
...
ostlab.spec.errors.InputError: batch_size: applies only to --protocol ccp-batch, not ccp
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterable

from .spec.errors import InputError

if TYPE_CHECKING:  # R1950: the engines and the trace reader load when a run or a trace asks for them
    from .refimpl.configuration import RunOptions, RunResult
    from .runner import RunRequest
    from .spec.faults import FaultSchedule
    from .spec.scenario import Scenario
    from .traces.reader import TraceReader

__all__ = ["run", "execute", "get_scenario", "get_run_options", "get_fault_schedule", "Run", "Trace", "open_trace",
           "ENGINE_NAMES", "compute_object_owners", "get_agent_records", "get_schedule_records", "get_event_record"]

#: R2501: the engines ``run`` takes (``runner.ENGINES``' keys, named here so the CLI starts without them)
ENGINE_NAMES = ("fast", "step")
#: R2505: the topics the schedule records are made of
SCHEDULE_TOPICS = ("object", "schedule")


# -- arguments ------------------------------------------------------------------------------------
def get_scenario(scenario: Any = None) -> "Scenario":
    """R2502: a run's scenario: None (the built-in default, R207), a Scenario, a dict in the scenario
    format (R202), or the path of a scenario file."""
    from .spec.scenario import Scenario, get_default_scenario, load_scenario, parse_scenario

    if scenario is None:
        return get_default_scenario()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, dict):
        return parse_scenario(scenario, source="<scenario>")
    if isinstance(scenario, (str, os.PathLike)):
        return load_scenario(scenario)
    raise InputError(f"must be None, a Scenario, a dict or a file path, not {type(scenario).__name__}",
                     field="scenario")


def _keyword(err: InputError) -> InputError:
    """R2503: an error about a command-line flag (``--batch-size``) told in the keyword's name (``batch_size``)."""
    if err.source is None and err.field and err.field.startswith("--"):
        reason, sep, known = err.reason.partition("; known: ")  # the options it lists are keywords too
        if sep:
            reason += sep + ", ".join(k[2:].replace("-", "_") if k.startswith("--") else k for k in known.split(", "))
        return InputError(reason, field=err.field[2:].replace("-", "_"))
    return err


def compute_object_owners(scenario: "Scenario") -> list[int]:
    """R402: the agent owning each object, by object id."""
    subareas = scenario.subareas
    out = []
    for o in sorted(scenario.objects, key=lambda o: o.id):
        out.append(next(j for j, r in enumerate(subareas) if r.contains(o.location)))
    return out


def get_fault_schedule(faults: Any, scenario: "Scenario", protocol: str,
                       source: str | None = None) -> "FaultSchedule | None":
    """R2002, R2012: a fault schedule given as a path, a dict (ostlab-faults/1) or a FaultSchedule, checked
    against the scenario and the protocol (errors name ``source``); None for none (or an empty one)."""
    from .spec.faults import FaultSchedule, check_fault_schedule, parse_fault_schedule
    from .spec.scenario import load_json

    if faults is None:
        return None
    if isinstance(faults, FaultSchedule):
        schedule, source = faults, source or "faults"
    elif isinstance(faults, dict):
        source = source or "faults"
        schedule = parse_fault_schedule(faults, source=source)
    elif isinstance(faults, (str, os.PathLike)):
        source = source or os.fspath(faults)
        schedule = parse_fault_schedule(load_json(source), source=source)
    else:
        raise InputError(f"must be None, a dict, a FaultSchedule or a file path, not {type(faults).__name__}",
                         field="faults")
    check_fault_schedule(schedule, scenario.agents, compute_object_owners(scenario), protocol, source=source)
    return None if schedule.is_empty else schedule


def get_run_options(scenario: "Scenario", protocol: str = "ccp", *, faults: Any = None, reliable: bool = False,
                    recover: bool = False, heartbeat: int | None = None, keyframe_interval: int = 100,
                    budget: int | None = None, **options: Any) -> "RunOptions":
    """R2503: the run options of ``protocol`` with its ``options`` (R1302, R1403), fault schedule and
    fault-tolerance layers (R2018, R2020, R2030), every one checked before any work.

    >>> get_run_options(get_scenario(), "hcp", deadlock="none").extra
    (('deadlock', 'none'),)
    >>> get_run_options(get_scenario(), "ccp-batch", batch_size=0)
    Traceback (most recent call last):
    ...
    ostlab.spec.errors.InputError: batch_size: must be an integer >= 1, got 0
    """
    from .refimpl.configuration import RunOptions
    from .spec.machines import PROTOCOLS
    from .spec.options import parse_protocol_options

    if protocol not in PROTOCOLS:
        raise InputError(f"unknown protocol {protocol!r}; known: {', '.join(sorted(PROTOCOLS))}", field="protocol")
    for name, value, low in (("keyframe_interval", keyframe_interval, 1), ("budget", budget, 1),
                             ("heartbeat", heartbeat, 1)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
            raise InputError(f"must be an integer >= {low}, got {value!r}", field=name)
    try:
        extra = list(parse_protocol_options(protocol, options))
    except InputError as err:
        raise _keyword(err) from None
    schedule = get_fault_schedule(faults, scenario, protocol)
    if heartbeat is not None:
        if not recover:
            raise InputError("applies only with recover=True", field="heartbeat")
        extra.append(("heartbeat", heartbeat))
    if recover:
        extra.append(("recover", True))
    if reliable:
        extra.append(("reliable", True))
    if (reliable or recover) and protocol != "ccp":
        raise InputError(f"reliable and recover are defined for ccp only, not {protocol}", field="protocol")
    return RunOptions(protocol=protocol, keyframe_interval=keyframe_interval, budget=budget,
                      extra=tuple(sorted(extra)), faults=schedule)


# -- records --------------------------------------------------------------------------------------
def get_agent_records(summary: dict) -> list[dict]:
    """R2504: one flat record per agent, in id order: its cost, final state, search end and task count."""
    return [{"agent": a["id"], "cost": a["cost"], "state": a["state"], "search_end": a.get("search_end"),
             "tasks": len(a.get("objects") or ())} for a in summary["agents"]]


def get_event_record(topic: str, step: int, record: dict) -> dict:
    """R2506: an event as one record: its topic, its step and the record's own fields."""
    return {"topic": topic, "step": step, **record}


def get_schedule_records(scenario: "Scenario", events: Iterable[tuple[str, int, dict]]) -> list[dict]:
    """R2505: the schedule as carried out: one flat record per (object, agent), by object then agent.

    ``found`` is the step the object was first sensed; ``planned_start``/``planned_finish`` the
    entry of the last ``schedule`` record listing it (none for protocols that adopt no schedule);
    ``pickup`` the step it first moved and ``delivered`` the step it was released at its
    destination. Its agents are those of its ``delivered`` record, else of its last ``pickup``, else
    of its planned entry; an object nobody was to carry has one record with agent None.
    """
    found: dict[int, int] = {}
    pickup: dict[int, int] = {}
    delivered: dict[int, int] = {}
    carriers: dict[int, list[int]] = {}
    planned: dict[int, dict] = {}
    for topic, step, rec in events:
        if topic == "object":
            o, kind = rec["object"], rec["event"]
            if kind == "found":
                found.setdefault(o, step)
            elif kind == "pickup":
                pickup.setdefault(o, step)
                if o not in delivered:
                    carriers[o] = list(rec["agents"])
            elif kind == "delivered":
                delivered.setdefault(o, step)
                carriers[o] = list(rec["agents"])
        elif topic == "schedule":
            for entry in rec["schedule"]:
                planned[entry["object"]] = entry
    out = []
    for obj in sorted(scenario.objects, key=lambda o: o.id):
        o = obj.id
        plan = planned.get(o)
        agents = carriers.get(o) or (list(plan["agents"]) if plan else [None])
        for agent in sorted(agents, key=lambda a: -1 if a is None else a):
            out.append({"object": o, "agent": agent, "agents_needed": obj.agents_needed, "found": found.get(o),
                        "planned_start": plan["start"] if plan else None,
                        "planned_finish": plan["finish"] if plan else None,
                        "pickup": pickup.get(o), "delivered": delivered.get(o)})
    return out


class _Collector:
    """An event sink keeping every event (``events=True``) or only the schedule's topics (R2505)."""

    def __init__(self, keep_all: bool, inner: Any = None):
        self.keep_all = keep_all
        self.inner = inner
        self.events: list[tuple[str, int, dict]] = []

    def emit(self, topic: str, step: int, record: dict) -> None:
        if self.inner is not None:
            self.inner.emit(topic, step, record)
        if self.keep_all or topic in SCHEDULE_TOPICS:
            self.events.append((topic, step, record))


# -- runs -----------------------------------------------------------------------------------------
@dataclass
class Run:
    """R2501: a finished run: its summary (R1107) and its results as lists of flat records.

    ``agents`` (R2504) and ``schedule`` (R2505) are lists of dicts of scalars; ``events`` (R2506)
    is there when the run was asked for them (``events=True``). ``request`` is what was run
    (scenario, options, engine), ``result`` the engine's own result (its final configuration in
    ``result.engine``), ``trace`` the trace's path when one was recorded.
    """

    request: "RunRequest"
    result: "RunResult"
    trace: str | None = None
    _events: list | None = field(default=None, repr=False)
    _schedule_events: list | None = field(default=None, repr=False)

    @property
    def summary(self) -> dict:
        """R1107: the summary record, exactly what ``ostlab run --json`` prints."""
        return self.result.summary

    @property
    def verdict(self) -> str:
        return self.result.summary["verdict"]

    @property
    def makespan(self) -> int | None:
        return self.result.summary.get("makespan")

    @property
    def scenario(self) -> "Scenario":
        return self.request.scenario

    @property
    def agents(self) -> list[dict]:
        """R2504: one record per agent: ``agent``, ``cost``, ``state``, ``search_end``, ``tasks``."""
        return get_agent_records(self.summary)

    @property
    def schedule(self) -> list[dict]:
        """R2505: one record per (object, agent). A run kept without events is run once more, with a
        sink for the schedule's records only, the first time this is read (the same run: R004, R1952)."""
        if self._schedule_events is None:
            collector = _Collector(keep_all=False)
            from .runner import execute_run

            execute_run(self.request, collector, max_memory="none")  # (the run itself was checked, R210)
            self._schedule_events = collector.events
        return get_schedule_records(self.request.scenario, self._schedule_events)

    @property
    def events(self) -> list[dict]:
        """R2506: every event in stream order as ``{"topic", "step", **record}`` (``events=True`` only)."""
        if self._events is None:
            raise InputError("this run kept no events; run it with events=True", field="events")
        return [get_event_record(t, s, r) for t, s, r in self._events]

    def __repr__(self) -> str:
        s = self.request.scenario
        return (f"<ostlab.Run {self.request.options.protocol} on N={s.agents}, M={len(s.objects)} "
                f"({self.request.engine} engine): {self.verdict}, makespan {self.makespan}>")


def execute(request: "RunRequest", *, events: bool = False, trace: str | os.PathLike | None = None,
            force: bool = False, progress: bool | None = False, foxglove: bool = False,
            max_memory: str | None = None) -> Run:
    """R2501, R2509: run ``request`` (what ``ostlab run`` does): record its trace at ``trace`` when given
    (R1216, refusing a file ostlab did not write unless ``force``, R2201; ``foxglove``: with the picture
    channels, R1270), keep its events when ``events``, show progress on stderr as R2215 says (``None``:
    when stderr is a terminal); refuse it before it starts when its memory need exceeds ``max_memory``
    (R210, R211's size text; ``None``: $OSTLAB_MAX_MEMORY, else 2 GiB)."""
    from .progress import get_run_progress, is_progress_shown
    from .runner import execute_run, is_long_run

    if request.engine not in ENGINE_NAMES:
        raise InputError(f"unknown engine {request.engine!r}; known: {', '.join(ENGINE_NAMES)}", field="engine")
    if foxglove and trace is None:
        raise InputError("applies only with a trace (the pictures go into the trace)", field="foxglove")
    # R1955: the fast engine's bar (objects delivered) when asked, or for a long run by R2215's default
    fast_bar = request.engine == "fast" and is_progress_shown(progress) and (progress is not None
                                                                             or is_long_run(request.scenario))
    with get_run_progress(request, progress) as watch:
        if trace is None:
            collector = _Collector(keep_all=True) if events else None
            result = execute_run(request, watch(collector), progress=fast_bar, max_memory=max_memory)
        else:
            from .recording import record_run

            collector = _Collector(keep_all=events)
            trace = os.fspath(trace)

            def wrap(writer: Any) -> Any:  # every event to the trace writer, and the kept ones to the collector
                collector.inner = writer
                return watch(collector)

            result = record_run(request, trace, force=force, fast_progress=fast_bar, progress=wrap, foxglove=foxglove,
                                max_memory=max_memory)
    kept = collector.events if collector is not None else None
    return Run(request, result, trace, kept if events else None, kept)


def run(scenario: Any = None, protocol: str = "ccp", *, engine: str = "fast", events: bool = False,
        trace: str | os.PathLike | None = None, force: bool = False, foxglove: bool = False, faults: Any = None,
        reliable: bool = False, recover: bool = False, heartbeat: int | None = None, keyframe_interval: int = 100,
        budget: int | None = None, progress: bool | None = False, max_memory: str | None = None,
        **options: Any) -> Run:
    """R2501: run ``scenario`` (R2502) with ``protocol`` and its ``options`` (``deadlock``, ``timeout``,
    ``backoff``, ``batch_size``) on the fast engine (``engine="step"``: the reference; the same
    events, R1952); impossible arguments raise :class:`~ostlab.InputError` before any work (R2503).

    ``faults`` is a fault schedule (a path, a dict in ``ostlab-faults/1`` or a FaultSchedule, chapter
    20), ``reliable``/``recover``/``heartbeat`` CCP's fault-tolerance layers; ``trace`` records the
    run's trace there (``foxglove``: with the picture channels); ``events=True`` keeps every event in
    :attr:`Run.events`; ``max_memory`` is ``ostlab run --max-memory``'s limit (R210).

    >>> r = run(engine="step")
    >>> r.summary == run().summary
    True
    >>> run(protocol="hcp", deadlock="sometimes")
    Traceback (most recent call last):
    ...
    ostlab.spec.errors.InputError: deadlock: must be one of none, priority, timeout, got "sometimes"
    """
    from .runner import RunRequest

    if engine not in ENGINE_NAMES:
        raise InputError(f"unknown engine {engine!r}; known: {', '.join(ENGINE_NAMES)}", field="engine")
    s = get_scenario(scenario)
    opts = get_run_options(s, protocol, faults=faults, reliable=reliable, recover=recover, heartbeat=heartbeat,
                           keyframe_interval=keyframe_interval, budget=budget, **options)
    return execute(RunRequest(s, opts, engine), events=events, trace=trace, force=force, progress=progress,
                   foxglove=foxglove, max_memory=max_memory)


# -- traces ---------------------------------------------------------------------------------------
class Trace:
    """R2508: an open trace: its scenario (parsed once), summary, states, events and records.

    ``reader`` is the :class:`ostlab.traces.TraceReader` underneath (TRACE.md R1210).
    """

    def __init__(self, reader: "TraceReader"):
        from .spec.scenario import parse_scenario

        self.reader = reader
        self.path = reader.path
        self.scenario = parse_scenario(reader.scenario_json, source=f"{reader.path}: scenario.json")

    def __enter__(self) -> "Trace":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.reader.close()

    @property
    def summary(self) -> dict | None:
        """R1207: the run's summary record (None for a cut trace without one)."""
        return self.reader.summary

    @property
    def run_config(self) -> dict:
        return self.reader.run_config

    @property
    def last_step(self) -> int:
        """R2313: the run's last state: the summary's step count, else the step after the truncation point."""
        from .traces.state import get_last_step

        return get_last_step(self.reader)

    def state(self, step: int) -> dict:
        """R1215: the world at the start of ``step`` (``ostlab replay TRACE --at STEP --json``)."""
        from .traces.state import get_state_at

        return get_state_at(self.reader, step)

    def states(self, steps: Iterable[int]) -> Iterable[dict]:
        """R1215: the states at ``steps`` (ascending), in one pass; each carries ``down`` (R2301)."""
        from .traces.state import iter_states

        return iter_states(self.reader, list(steps), with_down=True)

    def draw(self, step: int, ax: Any = None, title: str | None = None) -> Any:
        """R2508, R2310: draw the world at ``step`` on the matplotlib axes ``ax`` (a new figure's when
        None), as ``ostlab replay --render`` does; returns the axes."""
        from .traces.render import _title, draw_state

        if step < 0:
            raise InputError(f"must be >= 0, got {step}", field="step")
        state = next(iter(self.states([step])))
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots(figsize=(10, 10 * self.scenario.area.height / self.scenario.area.width + 0.6))
        draw_state(ax, self.scenario, state, _title(self.reader, state) if title is None else title)
        return ax

    def get_events(self, topics: Iterable[str] | None = None) -> list[dict]:
        """R2506: the trace's events (of ``topics``, default all) as the records :attr:`Run.events` gives."""
        chosen = None if topics is None else tuple(topics)
        return [get_event_record(t, s, r) for t, s, r in self.reader.events(chosen)]

    @property
    def agents(self) -> list[dict]:
        """R2504: the per-agent records of the trace's summary (as the run's)."""
        if self.summary is None:
            raise InputError("the trace has no summary (it was cut short)", source=self.path)
        return get_agent_records(self.summary)

    @property
    def schedule(self) -> list[dict]:
        """R2505: the schedule records of the recorded run (as the run's)."""
        return get_schedule_records(self.scenario, self.reader.events(SCHEDULE_TOPICS))

    def __repr__(self) -> str:
        from .traces.state import find_last_step

        last = find_last_step(self.reader)  # (a repr never raises: a trace without an end says so)
        return (f"<ostlab.Trace {self.path}: {self.run_config.get('protocol')}, "
                f"{'no complete step' if last is None else f'last step {last}'}>")


def open_trace(path: str | os.PathLike) -> Trace:
    """R2508: open the trace at ``path`` (TRACE.md R1210: its format, footer and run metadata checked).

    >>> with open_trace("/nonexistent.mcap") as t:
    ...     pass
    Traceback (most recent call last):
    ...
    ostlab.spec.errors.InputError: /nonexistent.mcap: cannot read: No such file or directory
    """
    from .traces.reader import open_trace as open_reader

    return Trace(open_reader(os.fspath(path)))
