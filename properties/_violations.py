"""Violations: what a trace predicate reports when its property fails (R1601)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Violation"]


@dataclass(frozen=True)
class Violation:
    """R1601: one failure of a property: where (step), who (agents), what (message, evidence).

    >>> v = Violation("safety", "R1631", 7, (0, 2), "object 3 moved with 1 agent; it needs 2")
    >>> str(v)
    'safety (R1631) at step 7, agents [0, 2]: object 3 moved with 1 agent; it needs 2'
    """

    property: str
    rule: str
    step: int | None
    agents: tuple[int, ...]
    message: str
    evidence: dict[str, Any] = field(default_factory=dict, compare=False)

    def __str__(self) -> str:
        where = f" at step {self.step}" if self.step is not None else ""
        who = f", agents {list(self.agents)}" if self.agents else ""
        return f"{self.property} ({self.rule}){where}{who}: {self.message}"

    def to_json(self) -> dict:
        """The violation as JSON-ready data (``ostlab check-trace --json``)."""
        return {"property": self.property, "rule": self.rule, "step": self.step, "agents": list(self.agents),
                "message": self.message, "evidence": self.evidence}
