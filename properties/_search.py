"""The checker's search over compact states (SPEC.md R1706, R1716-R1721).

Breadth-first from the initial state, so with ``reduction="none"`` it visits the states in the
order of the reference search and reports the same counts, paths and verdicts (R1716); with a
reduction it goes step by step (R1718).  The visited set is kept per step and a step's part is
dropped once no queued state has that step (time never decreases along a transition, so no later
state can equal a dropped one: R1716).
Parents are kept in two flat arrays (16 bytes a state) so any state's path can be rebuilt.
Bounds (R1720): ``max_states``, ``max_seconds`` and ``max_memory`` stop the search cleanly with
the verdict ``incomplete``; ``visited="fingerprint"`` keeps 64-bit fingerprints instead of states
(R1719).
"""

from __future__ import annotations

import hashlib
import os
import resource
import time
from array import array
from collections import deque
from typing import Callable

from ..spec.validate import parse_size
from ._compact import CompactEngine
from ._model import PHASE_DELIVER, VIOLATION_KINDS, CCPModel, ModelViolation

__all__ = ["explore_compact", "get_memory_bytes", "get_peak_memory_bytes", "compute_fingerprint",
           "VISITED_MODES", "compute_collision_bound", "get_memory_limit", "get_default_memory_bound",
           "parse_memory_size", "is_memory_bound_reached"]

#: R1719: how the visited set keeps states.
VISITED_MODES = ("exact", "fingerprint")

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def get_memory_bytes() -> int:
    """R1720: the resident memory of this process now (the peak where the system does not say)."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        return get_peak_memory_bytes()


def is_memory_bound_reached(max_memory: int | None) -> bool:
    """R1720: the resident memory passed ``max_memory``, or the address space nears its limit (90%)."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            fields = fh.read().split()
        size, resident = int(fields[0]) * _PAGE, int(fields[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        size, resident = 0, get_peak_memory_bytes()
    if max_memory is not None and resident > max_memory:
        return True
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    return soft != resource.RLIM_INFINITY and soft > 0 and size > 0.9 * soft


def get_peak_memory_bytes() -> int:
    """R1721: the peak resident memory of this process."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def get_memory_limit() -> int | None:
    """R1720: the memory this process may hold: the least of the machine's memory, the cgroup's limit and the
    address-space limit (None where none is known)."""
    limits = []
    try:
        limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path, "r", encoding="ascii") as fh:
                text = fh.read().strip()
            if text.isdigit() and int(text) < 2 ** 60:
                limits.append(int(text))
        except OSError:
            pass
    for which in (resource.RLIMIT_AS, resource.RLIMIT_DATA):
        soft = resource.getrlimit(which)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            limits.append(soft)
    return min(limits) if limits else None


def get_default_memory_bound() -> int | None:
    """R1720: the default ``--max-memory``: 80% of what this process may hold."""
    limit = get_memory_limit()
    return None if limit is None else int(limit * 0.8)


def parse_memory_size(text: str) -> int:
    """R1720: a memory size such as ``4G``, ``512M``, ``3.5GiB`` or a number of bytes (R211's syntax)."""
    return parse_size(text, "--max-memory")


def compute_fingerprint(state: tuple) -> int:
    """R1719: a state's 64-bit fingerprint: the first 8 bytes of BLAKE2b over its ints, little-endian."""
    return int.from_bytes(hashlib.blake2b(array("q", state).tobytes(), digest_size=8).digest(), "little")


def compute_collision_bound(states: int) -> float:
    """R1719: the probability that two of ``states`` distinct states share a fingerprint, at most n(n-1)/2^65."""
    return states * (states - 1) / 2.0 ** 65


def explore_compact(model: CCPModel, report, *, reduction: str = "none", max_states: int = 2_000_000,
                    max_seconds: float | None = None, max_memory: int | None = None, visited: str = "exact",
                    progress: Callable[[int], None] | None = None, collect: bool = False,
                    engine_cls: type = CompactEngine):
    """R1706, R1716: breadth-first search over compact states, filling ``report``; returns the engine.

    ``collect`` keeps every visited state (for the completeness tests): ``report.states`` and
    ``report.terminals`` then hold them as R1703's frozen configurations.
    """
    if visited not in VISITED_MODES:
        raise ValueError(f"unknown visited mode {visited!r}")
    eng = engine_cls(model, reduction)
    t0 = time.perf_counter()
    base_memory = get_memory_bytes()
    start = eng.initial()
    key = compute_fingerprint if visited == "fingerprint" else None
    parent = array("q", [-1])
    via = array("q", [0])
    buckets: dict[int, set] = {start[0]: {key(start) if key else start}}
    # R1716: breadth-first layers; R1718: with a reduction, step by step (a sweep over time)
    sweep = reduction != "none"
    queues: dict[int, deque] = {start[0]: deque([(start, 0, 0)])}
    layer = [(start, 0, 0)]
    low = start[0]
    distinct, generated, terminal = 1, 0, 0
    depth = max_step = 0
    hit = None
    first_terminal = None
    all_states = [start] if collect else None
    terminals = []
    stopped = None
    peak_window = window = 1
    is_terminal = model.is_terminal
    decode = eng.decode
    successor = eng.successor
    get_actions = eng.get_actions
    reduce = eng.get_reduced_actions if reduction != "none" else None
    expanded = 0
    passed = enabled = pruned = 0
    chains: list[tuple[int, ...]] = []
    while (queues if sweep else layer) and hit is None and stopped is None:
        if sweep:
            now = min(queues)
            batch = _drain(queues[now])
        else:
            batch = layer
            nxt_layer = []
            append = nxt_layer.append
        for state, sid, d in batch:
            if d > depth:
                depth = d
            if state[1] == PHASE_DELIVER and state[2] == 0:  # R1704: judged at the start of a step only
                end = is_terminal(decode(state))
                if end is True:
                    terminal += 1
                    if first_terminal is None:
                        first_terminal = sid
                    if collect:
                        terminals.append(state)
                    continue
                if end is not False:
                    hit = (sid, None, end)
                    break
            actions = get_actions(state)
            if reduce is not None:
                full = len(actions)
                actions = reduce(state, actions)
                enabled += full
                pruned += full - len(actions)
            for action in actions:
                nxt, bad = successor(state, action)
                generated += 1
                if reduce is not None and bad is None:
                    # R1718: a state with one reduced successor is passed through: it joins the visited
                    # set (so a second path into it stops there) but gets no parent record of its own
                    chain = None
                    while not (nxt[1] == PHASE_DELIVER and nxt[2] == 0):
                        every = get_actions(nxt)
                        more = reduce(nxt, every)
                        if len(more) != 1:
                            break
                        enabled += len(every)
                        pruned += len(every) - 1
                        bucket = buckets.get(nxt[0])
                        if bucket is None:
                            bucket = buckets[nxt[0]] = set()
                        k = key(nxt) if key else nxt
                        if k in bucket:
                            break
                        bucket.add(k)
                        passed += 1
                        if collect:
                            all_states.append(nxt)
                        if chain is None:
                            chain = [action]
                        nxt, bad = successor(nxt, more[0])
                        generated += 1
                        chain.append(more[0])
                        if bad is not None:
                            break
                    if chain is not None:
                        action = -1 - len(chains)
                        chains.append(tuple(chain))
                nt = nxt[0]
                bucket = buckets.get(nt)
                if bucket is None:
                    bucket = buckets[nt] = set()
                k = key(nxt) if key else nxt
                if k in bucket:
                    if bad is None:
                        continue
                else:
                    bucket.add(k)
                    parent.append(sid)
                    via.append(action)
                    if sweep:
                        q = queues.get(nt)
                        if q is None:
                            q = queues[nt] = deque()
                        q.append((nxt, distinct, d + 1))
                    else:
                        append((nxt, distinct, d + 1))
                    distinct += 1
                    if nt > max_step:
                        max_step = nt
                    if collect:
                        all_states.append(nxt)
                    if progress is not None and not distinct & 4095:
                        progress(distinct)
                if bad is not None:
                    hit = (sid, action, bad)
                    break
                if distinct > max_states:
                    stopped = "states"
                    break
            if hit is not None or stopped is not None:
                break
            expanded += 1
            if not expanded & 1023:
                if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                    stopped = "seconds"
                    break
                if not expanded & 4095 and is_memory_bound_reached(max_memory):
                    stopped = "memory"
                    break
        if sweep:
            if not queues[now]:
                del queues[now]
        else:
            layer = nxt_layer
        # R1716: a step below every queued state's step can never be reached again: drop its states
        window = sum(len(b) for b in buckets.values())
        peak_window = max(peak_window, window)
        if queues if sweep else layer:
            new_low = min(queues) if sweep else min(st[0] for st, _, _ in layer)
            if new_low > low:
                if not collect:
                    for old in [t for t in buckets if t < new_low]:
                        del buckets[old]
                eng.forget_before(new_low)
                low = new_low
    report.distinct = distinct + passed
    report.stored = distinct
    report.generated = generated
    report.terminal = terminal
    report.depth = depth
    report.max_step = max_step
    report.seconds = time.perf_counter() - t0
    report.peak_memory = get_peak_memory_bytes()
    report.memory_per_state = max(0, get_memory_bytes() - base_memory) / (distinct + passed)
    report.peak_window = peak_window
    report.engine = "compact"
    report.reduction = reduction
    report.visited = visited
    report.local_hits, report.local_misses = eng.local_hits, eng.local_misses
    if visited == "fingerprint":
        report.collision_bound = compute_collision_bound(distinct)
    if stopped is not None and hit is None:
        report.verdict = "incomplete"
        report.stopped = stopped
    report.passed = passed
    report.enabled, report.pruned = enabled, pruned
    if first_terminal is not None:
        report.witness = [eng.get_action_tuple(a) for a in _path_to(parent, via, chains, first_terminal)]
    if hit is not None:
        sid, action, bad = hit
        report.verdict = bad.kind if bad.kind in VIOLATION_KINDS else "safety"
        report.violation = bad
        path = _path_to(parent, via, chains, sid) + ([] if action is None else _unchain(action, chains))
        report.path = [eng.get_action_tuple(a) for a in path]
    if collect:
        report.states = {decode(s) for s in all_states}
        report.terminals = {decode(s) for s in terminals}
    return eng


def _drain(queue: deque):
    """R1718: the states of one step, including those its own states add while it is drained."""
    while queue:
        yield queue.popleft()


def _unchain(action: int, chains: list[tuple[int, ...]]) -> list[int]:
    return [action] if action >= 0 else list(chains[-1 - action])


def _path_to(parent: array, via: array, chains: list[tuple[int, ...]], sid: int) -> list[int]:
    path = []
    while parent[sid] >= 0:
        path.extend(reversed(_unchain(via[sid], chains)))
        sid = parent[sid]
    return path[::-1]
