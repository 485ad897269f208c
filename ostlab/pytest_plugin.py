"""The ostlab pytest plugin: conformance vectors as test items (spec/CONFORMANCE.md R1851).

Registered by the ``pytest11`` entry point ``ostlab``.  Inert unless ``--ostlab-impl`` is given::

    pytest --ostlab-impl "node my-impl.js" [--ostlab-vectors DIR] [--ostlab-level schedule]

Each selected vector becomes one item, ``ostlab-conform::<vector id>``, that passes, fails with the
harness's reason, or is skipped with the reason the implementation's ``init`` gave.
"""

from __future__ import annotations

import shlex

import pytest

_SESSION = "_ostlab_conform_session"


def pytest_addoption(parser):
    group = parser.getgroup("ostlab", "ostlab conformance (spec/CONFORMANCE.md)")
    group.addoption("--ostlab-impl", default=None, metavar="CMD",
                    help="Run the conformance vectors against CMD (split like a shell would, never run by one).")
    group.addoption("--ostlab-vectors", default=None, metavar="DIR", help="The vector corpus (default: ostlab's).")
    group.addoption("--ostlab-level", action="append", default=None, choices=["schedule", "run", "agent"],
                    help="Only this level (repeatable).")
    group.addoption("--ostlab-timeout", type=float, default=10.0, metavar="SECONDS",
                    help="Seconds per request (default 10).")


class VectorFailure(Exception):
    """A vector the implementation did not pass; its message is the harness's reason."""


class VectorSuite(pytest.Collector):
    """The parent node of the vector items (node id ``ostlab-conform``)."""

    def collect(self):
        return []


class VectorItem(pytest.Item):
    """R1851: one conformance vector as a test item."""

    def __init__(self, *, vector, **kwargs):
        super().__init__(**kwargs)
        self.vector = vector

    def runtest(self):
        from ostlab.harness.runner import CannotStart, _run_one

        try:
            result = _run_one(getattr(self.config, _SESSION), self.vector)
        except CannotStart as err:  # R1861: one line, exit 2, not a failure per vector
            pytest.exit(f"--ostlab-impl: {err.one_line()}", returncode=2)
        if result.status == "skip":
            pytest.skip(result.reason)
        if result.status != "pass":
            raise VectorFailure(result.reason)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, VectorFailure):
            return f"{self.vector.id}: {excinfo.value}"
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.vector.file, None, f"ostlab-conform::{self.vector.id}"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    cmd = config.getoption("ostlab_impl")
    if not cmd:
        return
    from ostlab.harness import get_default_corpus_dir, load_corpus
    from ostlab.harness.runner import Session
    from ostlab.harness.wire import LEVELS

    argv = shlex.split(cmd)
    if not argv:
        raise pytest.UsageError("--ostlab-impl: the command is empty")
    root = config.getoption("ostlab_vectors") or get_default_corpus_dir()
    if root is None:
        raise pytest.UsageError("--ostlab-impl: this ostlab carries no vector corpus; pass --ostlab-vectors DIR")
    from ostlab.spec.errors import InputError

    try:
        corpus = load_corpus(root)
    except InputError as err:
        raise pytest.UsageError(f"--ostlab-vectors: {err.one_line()}") from None
    levels = config.getoption("ostlab_level") or list(LEVELS)
    setattr(config, _SESSION, Session(argv, config.getoption("ostlab_timeout"), corpus_root=corpus.root))
    ordered = sorted(corpus.vectors, key=lambda v: LEVELS.index(v.level))
    suite = VectorSuite.from_parent(session, name="ostlab-conform", nodeid="ostlab-conform")
    items.extend(VectorItem.from_parent(suite, name=v.id, vector=v) for v in ordered if v.level in levels)


def pytest_sessionfinish(session, exitstatus):
    conform = getattr(session.config, _SESSION, None)
    if conform is None:
        return
    conform.close()
    if conform.problems and session.exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    conform = getattr(config, _SESSION, None)
    if conform is not None and conform.problems:
        terminalreporter.write_sep("=", "ostlab conform: implementation problems")
        for p in conform.problems:
            terminalreporter.write_line(p)
