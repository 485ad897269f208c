"""Sweeps: tasks keyed by content, results kept on disk, executors that agree byte for byte.

A *task* is a JSON object naming a function of :data:`TASK_KINDS` and its arguments; its result is
a JSON object that depends on nothing else (R1920).  Each finished result is written at once to
``STORE/<hash[:2]>/<hash>.json`` where ``hash`` is the SHA-256 of the task and the ostlab version
(R1921), so a failed or killed worker loses only the tasks it was running, and running the same
sweep again computes only what is missing (R1922).  The executor -- in this process, a local
process pool (``jobs``) or a Dask cluster (``scheduler``) -- only decides *where* a task runs;
results are read back in task order, so every output is the same byte for byte (R1923).

>>> get_task_key({"kind": "echo", "value": 1}) == get_task_key({"value": 1, "kind": "echo"})
True
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from ..spec.errors import InputError
from ..spec.reading import MAX_CACHE_BYTES, load_json_file
from .registry import TASK_KINDS, register_task

__all__ = ["TASK_KINDS", "register_task", "compute_task", "get_task_key", "ResultStore", "SweepReport",
           "run_sweep", "check_scheduler_address", "compute_chunk", "get_chunks", "MAX_CHUNK"]

@register_task("echo")
def _echo(task: dict) -> dict:
    """A trivial task (tests): returns its value; ``fail`` makes it raise."""
    if task.get("fail"):
        raise RuntimeError(f"task asked to fail: {task['value']}")
    return {"value": task["value"]}


@register_task("die")
def _die(task: dict) -> dict:
    """A task that kills its worker process (tests: a killed worker must not lose results)."""
    os._exit(17)


def _canonical(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def get_task_key(task: dict) -> str:
    """R1921: the content hash of a task (with the ostlab version, so new code means new keys)."""
    from .. import __version__

    return hashlib.sha256(_canonical({"ostlab": __version__, "task": task}).encode()).hexdigest()


def compute_task(task: dict) -> dict:
    """R1920: compute one task in this process (what every executor calls)."""
    _load_kinds()
    try:
        fn = TASK_KINDS[task["kind"]]
    except KeyError:
        raise InputError(f"unknown task kind {task.get('kind')!r}", field="task.kind") from None
    return fn(task)


def _load_kinds() -> None:
    from . import methods  # noqa: F401  (registers the experiment task kinds)


class ResultStore:
    """R1921-R1922: one JSON file per finished task, written atomically."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, task: dict, key: str | None = None) -> dict | None:
        """The stored result of ``task``, or None (missing, unreadable, or not this task's)."""
        p = self.path(key or get_task_key(task))
        try:  # R029: a cache is input too: bounded, strict, and a bad entry is recomputed
            data = load_json_file(p, MAX_CACHE_BYTES, what="a cached result")
        except InputError:
            return None
        if not isinstance(data, dict) or data.get("task") != task or not isinstance(data.get("result"), dict):
            return None
        return data["result"]

    def put(self, task: dict, result: dict, key: str | None = None) -> None:
        """Write ``result`` for ``task``: a temporary file renamed into place (never half-written)."""
        p = self.path(key or get_task_key(task))
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(_canonical({"task": task, "result": result}) + "\n")
            os.replace(tmp, p)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise


@dataclass
class SweepReport:
    """What a sweep did: results in task order (None where a task failed) and what failed."""

    results: list[dict | None]
    computed: int = 0
    reused: int = 0
    failures: list[tuple[dict, str]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.failures


def check_scheduler_address(address: str) -> str:
    """R1924: a Dask scheduler address must be ``tcp://HOST:PORT``."""
    if not isinstance(address, str) or not address.startswith("tcp://"):
        raise InputError(f"must look like tcp://HOST:PORT, got {address!r:.60}", field="--scheduler")
    host, sep, port = address[len("tcp://"):].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"must look like tcp://HOST:PORT, got {address!r:.60}", field="--scheduler")
    return address


def run_sweep(tasks: Iterable[dict], store: ResultStore, jobs: int = 1, scheduler: str | None = None,
              progress: bool | None = None, desc: str = "sweep", cost: Callable[[dict], float] | None = None) -> SweepReport:
    """R1920-R1925: compute every task not in ``store``, keep each result as it finishes.

    Parameters
    ----------
    tasks : iterable of dict
        The tasks, in the order results are returned.
    store : ResultStore
        Where finished results are kept (and found again on a rerun).
    jobs : int
        Worker processes of the local pool; 1 computes in this process.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a Dask scheduler; when given, tasks run on its cluster.
    progress : bool, optional
        Show a progress bar on standard error (None: as R2215 decides, by OSTLAB_PROGRESS or a terminal).
    cost : callable, optional
        An estimate of a task's computing time; a pool starts the costliest chunks first, so no
        long chunk is left for the end (it changes only when results arrive, never what they are).
    """
    tasks = list(tasks)
    if jobs < 1:
        raise InputError("must be at least 1", field="--jobs")
    keys = [get_task_key(t) for t in tasks]
    results: list[dict | None] = [store.get(t, k) for t, k in zip(tasks, keys)]
    todo = sorted({k: i for i, k in reversed(list(enumerate(keys))) if results[i] is None}.values())
    report = SweepReport(results, reused=sum(r is not None for r in results))
    from ..progress import make_bar

    bar = make_bar(len(tasks), desc, "task", progress, initial=report.reused, leave=True)
    copies: dict[str, list[int]] = {}  # duplicates of the same task share the result
    for j, k in enumerate(keys):
        copies.setdefault(k, []).append(j)

    def finish(i: int, result: dict | None, error: str | None, stored: bool = False) -> None:
        same = copies[keys[i]]
        if error is None:
            if not stored:
                store.put(tasks[i], result, keys[i])
            for j in same:
                results[j] = result
            report.computed += 1
        else:
            report.failures.append((tasks[i], error))
        bar.update(len(same))

    try:
        if scheduler is not None:
            _run_dask(tasks, keys, todo, scheduler, finish)
        elif jobs == 1 or len(todo) <= 1:
            for i in todo:
                try:
                    result = compute_task(tasks[i])
                except Exception as err:  # noqa: BLE001 - a failed task must not lose the others
                    finish(i, None, f"{type(err).__name__}: {err}")
                else:
                    finish(i, result, None)
        else:
            _run_pool(tasks, keys, todo, jobs, store, finish, cost)
    finally:
        bar.close()
    return report


#: R1922: the most tasks a pool worker takes at once (each result is still written as it finishes).
MAX_CHUNK = 16


def compute_chunk(tasks: list[dict], root: str) -> list[tuple[dict | None, str | None]]:
    """R1922: compute tasks in order, writing each result to the store at ``root`` as it finishes."""
    store = ResultStore(root)
    out: list[tuple[dict | None, str | None]] = []
    for task in tasks:
        try:
            result = compute_task(task)
        except Exception as err:  # noqa: BLE001 - a failed task must not lose the others
            out.append((None, f"{type(err).__name__}: {err}"))
        else:
            store.put(task, result)
            out.append((result, None))
    return out


def get_chunks(tasks: list[dict], todo: list[int], jobs: int,
               cost: Callable[[dict], float] | None = None) -> list[list[int]]:
    """R1922: the chunks a pool hands out, in hand-out order: consecutive tasks, costliest chunk first.

    >>> get_chunks([{"v": i} for i in range(40)], list(range(40)), 2, cost=lambda t: t["v"])[:2]
    [[38, 39], [36, 37]]
    """
    size = max(1, min(MAX_CHUNK, len(todo) // (jobs * 8)))
    chunks = [todo[k:k + size] for k in range(0, len(todo), size)]
    if cost is not None:  # longest first (ties keep task order): the classic remedy for a long tail
        chunks.sort(key=lambda chunk: -sum(cost(tasks[i]) for i in chunk))
    return chunks


def _run_pool(tasks, keys, todo, jobs, store, finish, cost=None) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    chunks = get_chunks(tasks, todo, jobs, cost)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(compute_chunk, [tasks[i] for i in chunk], str(store.root)): chunk
                   for chunk in chunks}
        for fut in as_completed(futures):
            chunk = futures[fut]
            try:
                outcomes = fut.result()
            except BrokenProcessPool as err:  # the worker died: what it finished is on disk
                for i in chunk:
                    kept = store.get(tasks[i], keys[i])
                    if kept is None:
                        finish(i, None, f"worker process died: {err}")
                    else:
                        finish(i, kept, None, stored=True)
                continue
            except Exception as err:  # noqa: BLE001 - e.g. a result that cannot be sent back
                for i in chunk:
                    finish(i, None, f"{type(err).__name__}: {err}")
                continue
            for i, (result, error) in zip(chunk, outcomes):
                finish(i, result, error, stored=error is None)


def _run_dask(tasks, keys, todo, scheduler, finish) -> None:
    check_scheduler_address(scheduler)
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("needs dask.distributed: pip install 'ostlab[dask]'", field="--scheduler") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as err:
        raise InputError(f"cannot connect to {scheduler}: {err}", field="--scheduler") from None
    try:
        futures = {}
        for i in todo:
            fut = client.submit(compute_task, tasks[i], key=f"ostlab-task-{keys[i]}", pure=False)
            futures[fut] = i
        for fut in as_completed(list(futures)):
            i = futures[fut]
            try:
                result = fut.result()
            except Exception as err:  # noqa: BLE001 - a failed (or lost) task must not lose others
                finish(i, None, f"{type(err).__name__}: {err}")
            else:
                finish(i, result, None)
    finally:
        client.close()
