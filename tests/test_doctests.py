"""Run the numpydoc examples of every ostlab module as tests."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import ostlab


PARTS = ("ostlab", "ostlab.spec", "ostlab.refimpl", "ostlab.traces", "ostlab.properties")


def _modules() -> list[str]:
    """Every module of every part (the parts live in separate folders, so walk each one)."""
    names = set()
    for part in PARTS:
        pkg = importlib.import_module(part)
        names.add(part)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=part + "."):
            if not info.name.endswith(("__main__", "pytest_plugin")):
                names.add(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
