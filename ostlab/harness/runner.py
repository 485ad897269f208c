"""Running a corpus against an implementation and judging each vector (CONFORMANCE.md R1830-R1839).

>>> r = VectorResult("schedule/001", "schedule", "positive", "fail", "schedule[0].start: expected 3, got 4")
>>> r.status
'fail'
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

from ..spec import SPEC_VERSION
from ..spec.errors import InputError
from .checks import check_rejection, compare_schedules, explain_content
from .process import ImplProcess
from .vectors import Corpus, Vector
from .wire import LEVELS, PROTOCOL, WireError, quote

__all__ = ["VectorResult", "SuiteReport", "Session", "CannotStart", "run_suite", "compare_schedules", "STATUSES",
           "explain_content"]

#: R1809 (Choice): init may take at least this long (interpreters and JITs start slowly).
INIT_TIMEOUT = 10.0
#: R1831: the outcome of one vector.
STATUSES = ("pass", "fail", "skip", "not_consumed")


@dataclass(frozen=True)
class VectorResult:
    """R1831: one vector's outcome and, unless it passed, why."""

    id: str
    level: str
    kind: str
    status: str
    reason: str = ""
    detail: dict = field(default_factory=dict, compare=False)

    def to_json(self) -> dict:
        out = {"id": self.id, "level": self.level, "kind": self.kind, "status": self.status, "reason": self.reason}
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass
class SuiteReport:
    """R1831-R1832: every vector's result, the implementation's identity and suite-level problems."""

    command: list[str]
    implementation: dict | None = None
    results: list[VectorResult] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # not tied to one vector (leftover processes)
    unlisted: list[str] = field(default_factory=list)
    not_selected: int = 0  # vectors of levels the user did not ask for
    corpus_spec_version: str | None = None  # R1840, R2408: the version the corpus was built for

    def count(self, status: str) -> int:
        return sum(1 for r in self.results if r.status == status) + (len(self.unlisted) if status == "not_consumed" else 0)

    @property
    def ok(self) -> bool:
        """R1832: the suite passes when nothing failed, nothing was left unconsumed and no problem arose."""
        return self.count("fail") == 0 and self.count("not_consumed") == 0 and not self.problems

    def to_json(self) -> dict:
        return {
            "protocol": PROTOCOL, "spec_version": SPEC_VERSION, "corpus_spec_version": self.corpus_spec_version,
            "command": self.command, "implementation": self.implementation,
            "counts": {s: self.count(s) for s in STATUSES}, "not_selected": self.not_selected, "ok": self.ok,
            "problems": self.problems,
            "unlisted": self.unlisted, "results": [r.to_json() for r in self.results],
        }


class CannotStart(InputError):
    """R1861: the command could not be started at all (not found, not executable, exited before its
    first ``init`` reply): bad harness input, one line and exit 2, not a failed row per vector."""


class Session:
    """R1808, R1833: the implementation process, (re)started and initialized on demand."""

    def __init__(self, argv: list[str], timeout: float, cwd: str | None = None, corpus_root=None):
        self.argv = argv
        self.corpus_root = corpus_root  # where run vectors' reference traces are
        self.timeout = timeout
        self.cwd = cwd
        self.proc: ImplProcess | None = None
        self.info: dict | None = None
        self.broken: str | None = None  # why the implementation cannot be (re)started
        self.problems: list[str] = []
        self.next_session = 0

    def get(self) -> ImplProcess:
        """A live, initialized process (R1804: init is the first request of every process)."""
        if self.broken:
            raise WireError("init", self.broken)
        if self.proc is not None and self.proc.alive:
            return self.proc
        if self.proc is not None:
            self.proc.kill()
        first = self.proc is None
        try:
            self.proc = None
            self.proc = ImplProcess(self.argv, timeout=self.timeout, cwd=self.cwd)
            reply = self.proc.request({"type": "init", "protocol": PROTOCOL, "spec_version": SPEC_VERSION,
                                       "levels": list(LEVELS)},
                                      timeout=max(self.timeout, INIT_TIMEOUT))
        except WireError as err:
            self.broken = f"init failed: {err.explain()}"
            if self.proc is not None:
                self.proc.kill()
            if first and err.kind in ("start", "crash"):  # R1861: the command never ran; no vector was tried
                raise CannotStart(f"the implementation cannot start: {err}", source=self.argv[0]) from None
            raise WireError("init", self.broken) from None
        if reply["type"] == "error":
            self.broken = f"init rejected: {reply['code']}: {reply['message']}"
        elif reply["protocol"] != PROTOCOL:
            self.broken = f"implementation speaks {quote(reply['protocol'])}; this harness speaks {PROTOCOL}"
        if self.broken:
            self.proc.kill()
            raise WireError("init", self.broken)
        self.info = {k: reply[k] for k in ("implementation", "levels", "features")}
        if "spec_version" in reply:  # R2409: the version the implementation targets, reported with its name
            self.info["implementation"] = {**reply["implementation"], "spec_version": reply["spec_version"]}
        return self.proc

    def fault(self) -> None:
        """After a vector broke the protocol the process is not trusted again: kill it (R1833)."""
        if self.proc is not None:
            self.proc.kill()

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.alive:
                self.problems += self.proc.shutdown()
            else:
                self.proc.kill()


def _run_schedule(session: Session, vector: Vector) -> tuple[str, str]:
    proc = session.get()
    reply = proc.request(vector.data["request"])
    if vector.kind == "negative":
        return check_rejection(vector, reply, proc.last_request)
    if reply["type"] == "error":
        return "fail", explain_content("rejected a valid problem", proc.last_request, "a schedule_ok reply", reply)
    diff = compare_schedules(vector.data["expect"], reply)
    if diff:
        expect = {k: v for k, v in vector.data["expect"].items() if k != "reply"}
        return "fail", explain_content(diff, proc.last_request, quote(expect), reply)
    return "pass", ""


def _run_agent(session: Session, vector: Vector) -> tuple[str, str]:
    if vector.kind == "negative":
        proc = session.get()
        body = dict(vector.data["request"], session=session.next_session)
        session.next_session += 1
        reply = proc.request(body)
        return check_rejection(vector, reply, proc.last_request)
    from .agent_level import run_agent_vector

    return run_agent_vector(session, vector)


def _run_run(session: Session, vector: Vector) -> tuple[str, str]:
    from .run_level import run_run_vector

    return run_run_vector(session, vector)


CHECKERS: dict[str, Callable[[Session, Vector], tuple[str, str]]] = {
    "schedule": _run_schedule, "run": _run_run, "agent": _run_agent,
}


def _skip_reason(session: Session, vector: Vector) -> str | None:
    info = session.info or {}
    if vector.level not in info.get("levels", []):
        return f"implementation does not support level {vector.level}"
    missing = [f for f in vector.requires if f not in info.get("features", [])]
    if missing:
        return f"implementation lacks feature(s) {', '.join(missing)}"
    return None


def run_suite(argv: list[str], corpus: Corpus, *, levels: Iterable[str] = LEVELS, timeout: float = 10.0,
              progress: Callable[[VectorResult], None] | None = None, cwd: str | None = None) -> SuiteReport:
    """R1830-R1833: run every vector of the selected levels; every vector gets exactly one result."""
    levels = tuple(levels)
    report = SuiteReport(command=list(argv), unlisted=list(corpus.unlisted),
                         corpus_spec_version=corpus.manifest.get("spec_version"))
    session = Session(list(argv), timeout, cwd, corpus.root)
    ordered = sorted(corpus.vectors, key=lambda v: LEVELS.index(v.level))
    try:
        for vector in ordered:
            if vector.level not in levels:
                report.not_selected += 1
                continue
            result = _run_one(session, vector)
            report.results.append(result)
            if progress is not None:
                progress(result)
    finally:
        session.close()
        done = {r.id for r in report.results}
        for vector in ordered:  # R1832: a suite cut short (interrupted) says what it never ran
            if vector.level in levels and vector.id not in done:
                report.results.append(VectorResult(vector.id, vector.level, vector.kind, "not_consumed",
                                                   "the suite stopped before this vector"))
    report.implementation = (session.info or {}).get("implementation")
    report.problems = list(session.problems)
    return report


def _run_one(session: Session, vector: Vector) -> VectorResult:
    try:
        session.get()
    except WireError as err:
        return VectorResult(vector.id, vector.level, vector.kind, "fail", err.explain())
    skip = _skip_reason(session, vector)
    if skip:
        return VectorResult(vector.id, vector.level, vector.kind, "skip", skip)
    try:
        status, reason = CHECKERS[vector.level](session, vector)
    except WireError as err:
        session.fault()
        return VectorResult(vector.id, vector.level, vector.kind, "fail", f"{err.kind}: {err.explain()}")
    return VectorResult(vector.id, vector.level, vector.kind, status, reason)
