"""tests/slow.txt names existing tests only, and its marks reach them (the fast subset of CONTRIBUTING.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def get_test_names(path: Path) -> set[str]:
    """``function`` and ``Class::method`` names a test file defines."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.add(node.name)
            names.update(f"{node.name}::{b.name}" for b in node.body if isinstance(b, ast.FunctionDef))
        elif isinstance(node, ast.Assign):  # a test class made by assignment (Hypothesis' state machines)
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def get_stale(entries) -> list[str]:
    stale = []
    for entry in sorted(entries):
        file, _, name = entry.partition("::")
        path = ROOT / file
        if not path.is_file() or name.split("::")[0] not in {n.split("::")[0] for n in get_test_names(path)}:
            stale.append(entry)
    return stale


def test_every_slow_entry_names_a_test(slow_tests):
    assert len(slow_tests) > 50
    assert not get_stale(slow_tests), "tests/slow.txt names tests that no longer exist"


def test_negative_control_a_renamed_test_is_caught():
    assert get_stale({"tests/test_api.py::test_R2502_scenario_forms", "tests/test_api.py::test_gone",
                      "tests/test_nothing.py::test_x"}) == ["tests/test_api.py::test_gone", "tests/test_nothing.py::test_x"]


def _get_conftest(config):
    for plugin in config.pluginmanager.get_plugins():
        if str(getattr(plugin, "__file__", "")) == str(ROOT / "tests" / "conftest.py"):
            return plugin
    pytest.fail("tests/conftest.py is not loaded")


def test_the_mark_reaches_the_items(pytestconfig, slow_tests):
    pytest_collection_modifyitems = _get_conftest(pytestconfig).pytest_collection_modifyitems

    class Item:
        def __init__(self, nodeid):
            self.nodeid, self.marks = nodeid, []

        def add_marker(self, mark):
            self.marks.append(mark.name)

    slow = sorted(slow_tests)[0]
    items = [Item(slow + "[p0]"), Item("tests/test_api.py::test_R2502_scenario_forms")]
    pytest_collection_modifyitems(pytestconfig, items)
    assert items[0].marks == ["slow"] and items[1].marks == []
