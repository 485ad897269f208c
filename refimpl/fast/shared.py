"""What every agent files from broadcasts, held once for the fleet (SPEC.md R1988-R1993).

Over the perfect channel a broadcast sent at step t reaches every agent but its sender at
t + latency, in the same step (R503-R504).  So, in a fault-free run, what agent i has filed from
the broadcasts of a kind is the same for every agent, except for what i itself broadcast (which it
never receives, but has entered in its own table when it sent it).  The fast engine over the perfect
channel therefore files each broadcast once, into a table of the fleet (:class:`SharedTables`), and
each agent's table is a *view*: the fleet's table without what the agent has not received, plus its
own entries.  A broadcast to N agents then costs O(1) memory and O(1) filing, not N - 1 of each.

The views are the step logics' ``roster`` (R701) and ``known`` (R501) tables, so every reading of
them by the step logics (``len``, ``in``, ``[j]``, iteration) answers as the agent's own table
would; the fast logics read the aggregates they need (the latest search end, the sorted object
table) from the fleet's table in O(1).  A select broadcast is filed into the fleet's ballot of its
round (R705), checked once per round against the group's shared round (R1905).
"""

from __future__ import annotations

from collections.abc import MutableMapping, MutableSet
from typing import Any, Iterator

from ...spec.errors import InterpreterBug

__all__ = ["SharedTables", "RosterView", "KnownView", "CountsView", "HeldView"]


class SharedTables:
    """R1988-R1991: the broadcasts delivered so far, filed once for the fleet of ``n`` agents."""

    def __init__(self, n: int):
        self.n = n
        self.roster: dict[int, tuple] = {}  # R701: sender -> (search end, position), search_done delivered
        self.latest_end: int | None = None  # the largest search end among them
        self.known: set = set()  # R501: the objects of the found broadcasts delivered
        self.known_version = 0  # how many objects ``known`` has gained (a token of its contents)
        self._sorted: tuple[int, list] | None = None
        self.ballots: dict[int, dict[int, Any]] = {}  # R705: round -> {sender: object}, select delivered
        self._closed: dict[int, int] = {}  # round -> how many agents have closed it
        self._checked: dict[int, Any] = {}  # round -> the group whose ballot it was found equal to
        self.counts: dict[int, int] = {}  # R1340 (HCP): sender -> its found count, search_done delivered
        self.counts_total = 0  # their sum
        self.events = 0  # R1340 (HCP): delivered broadcasts delivered so far
        self.events_from: list[int] = [0] * n  # ... of which each agent sent this many
        self.help: dict[int, tuple] = {}  # R1322 (HCP): requester -> (stamp, attempt), open requests delivered
        self._dropped_by: dict[int, list] = {}  # requester -> the held views that dropped its open request

    # -- filing (one call per broadcast, at its delivery) -----------------------------------------
    def file_search_end(self, sender: int, entry: tuple) -> None:
        """R701: a search_done broadcast reaches every other agent's roster."""
        if sender in self.roster:
            raise InterpreterBug(f"fast engine: agent {sender}'s search end delivered twice")
        self.roster[sender] = entry
        if self.latest_end is None or entry[0] > self.latest_end:
            self.latest_end = entry[0]

    def file_found(self, key: Any) -> None:
        """R501: a found broadcast reaches every other agent's object table."""
        if key not in self.known:
            self.known.add(key)
            self.known_version += 1

    def file_selection(self, k: int, sender: int, key: Any) -> None:
        """R705: a select broadcast of round ``k`` reaches every other agent's ballot of that round."""
        ballot = self.ballots.setdefault(k, {})
        if sender in ballot:
            raise InterpreterBug(f"fast engine: agent {sender}'s selection of round {k} delivered twice")
        ballot[sender] = key

    def file_count(self, sender: int, found: int) -> None:
        """R1340 (HCP): a search_done broadcast's found count reaches every other agent."""
        if sender in self.counts:
            raise InterpreterBug(f"fast engine: agent {sender}'s found count delivered twice")
        self.counts[sender] = found
        self.counts_total += found

    def file_event(self, sender: int) -> None:
        """R1340 (HCP): a delivered broadcast is counted by every other agent."""
        self.events += 1
        self.events_from[sender] += 1

    def file_help(self, sender: int, stamp: tuple, attempt: int) -> None:
        """R1322 (HCP): a help broadcast is held by every other agent (replacing the sender's older one)."""
        self._forget_drops(sender)
        self.help.pop(sender, None)  # re-held: last in delivery order, as a dict entry set anew
        self.help[sender] = (stamp, attempt)

    def file_closed(self, sender: int, attempt: int) -> None:
        """R1323, R1331 (HCP): a closed broadcast ends the sender's request of that attempt for everyone."""
        if self.help.get(sender, (None, None))[1] == attempt:
            del self.help[sender]
            self._forget_drops(sender)

    def note_drop(self, requester: int, view: "HeldView") -> None:
        self._dropped_by.setdefault(requester, []).append(view)

    def _forget_drops(self, requester: int) -> None:
        """A request that ends or is replaced leaves no trace in the views that dropped it."""
        for view in self._dropped_by.pop(requester, ()):
            view.dropped.pop(requester, None)

    # -- reading ---------------------------------------------------------------------------------
    def get_known_sorted(self) -> list:
        """R703: the delivered objects in key order (sorted once per content, shared by the replicas)."""
        if self._sorted is None or self._sorted[0] != self.known_version:
            self._sorted = (self.known_version, sorted(self.known))
        return self._sorted[1]

    def take_ballot(self, k: int) -> dict[int, Any]:
        """R705: round ``k``'s delivered selections, for one agent closing the round (the round is
        forgotten once all ``n`` agents have closed it)."""
        ballot = self.ballots.get(k, {})
        closed = self._closed[k] = self._closed.get(k, 0) + 1
        if closed >= self.n:
            self.ballots.pop(k, None)
            self._closed.pop(k, None)
            self._checked.pop(k, None)
        return ballot

    def is_ballot_shared(self, k: int, ballot: dict, group: Any, expected: list) -> bool:
        """R1989: whether round ``k``'s delivered selections are the group's ballot ``expected``
        (one entry per agent; compared once per round and group)."""
        if self._checked.get(k) is group:
            return True
        if len(ballot) != len(expected) or any(ballot.get(j) != key for j, key in expected):
            return False
        if k in self.ballots:
            self._checked[k] = group
        return True


class _OwnEntryView(MutableMapping):
    """A table of agent ``owner``: the fleet's delivered entries of the other agents, and its own entry
    (which it files itself when it broadcasts it; its delivered copy, if any, is the same)."""

    __slots__ = ("shared", "owner", "own")
    kind = "entries"

    def __init__(self, shared: SharedTables, owner: int):
        self.shared = shared
        self.owner = owner
        self.own: Any = None

    def get_entries(self) -> dict:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def __getitem__(self, j: int) -> Any:
        if j == self.owner:
            if self.own is None:
                raise KeyError(j)
            return self.own
        return self.get_entries()[j]

    def __setitem__(self, j: int, entry: Any) -> None:
        if j != self.owner:  # the others' entries come by broadcast, filed once (SharedTables)
            raise InterpreterBug(f"fast engine: agent {self.owner}'s {self.kind} view filed agent {j}'s entry")
        self.own = entry

    def __delitem__(self, j: int) -> None:
        raise InterpreterBug(f"fast engine: agent {self.owner}'s {self.kind} view cannot forget agent {j}")

    def __contains__(self, j: object) -> bool:
        return self.own is not None if j == self.owner else j in self.get_entries()

    def __len__(self) -> int:
        entries = self.get_entries()
        return len(entries) - (self.owner in entries) + (self.own is not None)

    def __iter__(self) -> Iterator[int]:
        return (j for j in range(self.shared.n) if j in self)


class RosterView(_OwnEntryView):
    """R1990: agent ``owner``'s roster (R701): the delivered search ends of the others, and its own."""

    __slots__ = ()
    kind = "roster"

    def get_entries(self) -> dict:
        return self.shared.roster

    def get_latest_end(self) -> int | None:
        """R702: the largest search end in the roster, in O(1) (the own entry, if delivered, is the same)."""
        latest, own = self.shared.latest_end, self.own
        if own is not None and (latest is None or own[0] > latest):
            return own[0]
        return latest

    def is_shared(self) -> bool:
        """Whether the roster is the fleet's table itself (complete, the own entry delivered as filed)."""
        roster = self.shared.roster
        return len(roster) == self.shared.n and roster.get(self.owner) == self.own


class KnownView(MutableSet):
    """R1991: agent ``owner``'s known objects (R501): the delivered found broadcasts, and its own finds."""

    __slots__ = ("shared", "own")

    def __init__(self, shared: SharedTables):
        self.shared = shared
        self.own: set = set()

    def __contains__(self, key: object) -> bool:
        return key in self.shared.known or key in self.own

    def __iter__(self) -> Iterator:
        known = self.shared.known
        yield from known
        yield from (k for k in self.own if k not in known)

    def __len__(self) -> int:
        known = self.shared.known
        return len(known) + sum(1 for k in self.own if k not in known)

    def add(self, key: Any) -> None:
        self.own.add(key)

    def discard(self, key: Any) -> None:
        if key in self.shared.known:
            raise InterpreterBug("fast engine: a known object view cannot forget a delivered object")
        self.own.discard(key)

    def is_shared(self) -> bool:
        """Whether the agent knows exactly the delivered objects (its own finds delivered too)."""
        known = self.shared.known
        return all(k in known for k in self.own)


class CountsView(_OwnEntryView):
    """R1993: HCP agent ``owner``'s found counts (R1340): the delivered ones of the others, and its own."""

    __slots__ = ()
    kind = "found counts"

    def get_entries(self) -> dict:
        return self.shared.counts

    def get_total(self) -> int:
        """R1340: the sum of the counts in the view, in O(1)."""
        counts = self.shared.counts
        total = self.shared.counts_total - counts.get(self.owner, 0)
        return total + (self.own or 0)


class HeldView(MutableMapping):
    """R1993: HCP agent ``owner``'s held requests (R1322): the open requests delivered to it, but those it
    dropped on a release (R1323); requester -> (stamp, attempt)."""

    __slots__ = ("shared", "owner", "dropped")

    def __init__(self, shared: SharedTables, owner: int):
        self.shared = shared
        self.owner = owner
        self.dropped: dict[int, int] = {}  # requester -> the attempt this agent dropped

    def __getitem__(self, r: int) -> tuple:
        entry = self.shared.help.get(r) if r != self.owner else None
        if entry is None or self.dropped.get(r) == entry[1]:
            raise KeyError(r)
        return entry

    def get(self, r: int, default: Any = None) -> Any:
        entry = self.shared.help.get(r) if r != self.owner else None
        if entry is None or self.dropped.get(r) == entry[1]:
            return default
        return entry

    def __setitem__(self, r: int, entry: tuple) -> None:  # requests come by broadcast, filed once
        raise InterpreterBug(f"fast engine: agent {self.owner}'s held view filed agent {r}'s request")

    def __delitem__(self, r: int) -> None:
        """R1323: the agent stops holding ``r``'s open request (a release answered its offer)."""
        _, attempt = self[r]
        self.dropped[r] = attempt
        self.shared.note_drop(r, self)

    def __contains__(self, r: object) -> bool:
        return self.get(r) is not None  # type: ignore[arg-type]

    def items(self):  # type: ignore[override]
        """The held requests (requester, (stamp, attempt)), in the fleet's delivery order (one pass)."""
        owner, dropped = self.owner, self.dropped
        return [(r, entry) for r, entry in self.shared.help.items()
                if r != owner and dropped.get(r) != entry[1]]

    def values(self):  # type: ignore[override]
        return [entry for _, entry in self.items()]

    def keys(self):  # type: ignore[override]
        return [r for r, _ in self.items()]

    def __iter__(self) -> Iterator[int]:
        return iter(self.keys())

    def __bool__(self) -> bool:
        owner, dropped = self.owner, self.dropped
        for r, entry in self.shared.help.items():
            if r != owner and dropped.get(r) != entry[1]:
                return True
        return False

    def __len__(self) -> int:
        return len(self.items())
