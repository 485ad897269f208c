"""Run the numpydoc examples of every ostlab module as tests."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import ostlab


def _modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(ostlab.__path__, prefix="ostlab."):
        if info.name.endswith(("__main__", "pytest_plugin")):
            continue
        names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
