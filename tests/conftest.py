"""Shared test configuration: Hypothesis profiles and helpers.

Profiles: ``ci`` (derandomized, fast; the default) and ``deep`` (many examples, for campaigns):
``HYPOTHESIS_PROFILE=deep pytest``.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=25, derandomize=True, deadline=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "deep", max_examples=2000, deadline=None, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def run_cli(*args: str, input: str | None = None, env: dict | None = None, cwd=None) -> subprocess.CompletedProcess:
    """Run ``python -m ostlab ARGS`` in a fresh process and capture its output."""
    full_env = dict(os.environ)
    full_env.pop("OSTLAB_DEBUG", None)
    if env:
        full_env.update(env)
    return subprocess.run([sys.executable, "-m", "ostlab", *args], input=input, capture_output=True,
                          text=True, env=full_env, cwd=cwd, timeout=600)


@pytest.fixture
def cli():
    """The ``run_cli`` helper as a fixture."""
    return run_cli


# R2205: the ledger of files ostlab wrote is kept per test session, never in the user's home.
os.environ["OSTLAB_STATE_DIR"] = __import__("tempfile").mkdtemp(prefix="ostlab-state-")
# R615: the parsed SPEC.md tables are cached per test session too.
os.environ["OSTLAB_CACHE_DIR"] = __import__("tempfile").mkdtemp(prefix="ostlab-cache-")


def get_slow_tests() -> frozenset[str]:
    """The node ids (``file::function``, parameters left out) that tests/slow.txt marks slow."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent / "slow.txt").read_text(encoding="utf-8")
    return frozenset(line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#"))


def pytest_collection_modifyitems(config, items):
    """Mark the tests tests/slow.txt names ``slow`` (``pytest -m "not slow"`` is the fast subset)."""
    slow = get_slow_tests()
    for item in items:
        if item.nodeid.split("[")[0] in slow:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def slow_tests() -> frozenset[str]:
    """tests/slow.txt's node ids (for tests/test_slow_list.py)."""
    return get_slow_tests()
