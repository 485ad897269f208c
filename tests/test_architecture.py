"""The dependency direction between the parts (CONTRIBUTING.md; brief: architecture)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {
    "spec": set(),
    "refimpl": {"spec"},
    "traces": {"spec"},
    "properties": {"spec", "traces"},
}


def _imported_parts(path: Path) -> set[str]:
    """The ostlab parts a source file imports, from relative or absolute imports.

    A relative import is resolved against the file's folder below ROOT (``refimpl/fast/engine.py``
    is in ``refimpl.fast``), so ``..ccp`` from there stays inside ``refimpl`` and ``...spec`` leaves it.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = list(path.relative_to(ROOT).parent.parts)  # e.g. ["refimpl", "fast"]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level >= 1:
                base = package[:len(package) - (node.level - 1)] if node.level - 1 <= len(package) else None
                if base is None:
                    continue
                target = base + (node.module.split(".") if node.module else [])
                if target:
                    out.add(target[0])
                else:  # ``from .. import x`` at the top: x is a part
                    out.update(a.name.split(".")[0] for a in node.names)
            elif node.module and node.module.startswith("ostlab"):
                parts = node.module.split(".")
                out.add(parts[1] if len(parts) > 1 else "ostlab")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("ostlab"):
                    parts = a.name.split(".")
                    out.add(parts[1] if len(parts) > 1 else "ostlab")
    return out


def test_parts_import_only_what_they_may():
    bad = []
    for part, allowed in ALLOWED.items():
        for path in sorted((ROOT / part).rglob("*.py")):
            extra = _imported_parts(path) - allowed - {part}
            if extra:
                bad.append(f"{path.relative_to(ROOT)} imports {sorted(extra)}")
    assert not bad, "; ".join(bad)


def test_refimpl_writes_no_files():
    """refimpl emits events; it never opens files for writing."""
    for path in sorted((ROOT / "refimpl").rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        assert "open(" not in text and "write_text" not in text and "write_bytes" not in text, path.name


# -- no import cycles between modules (issue 14; CONTRIBUTING.md "Architecture") -----------------------

#: The package's source folders and the dotted names they install as (pyproject.toml's package-dir).
PACKAGES = {"ostlab": "ostlab", "spec": "ostlab.spec", "refimpl": "ostlab.refimpl", "traces": "ostlab.traces",
            "properties": "ostlab.properties"}


def get_module_names(root: Path, packages: dict[str, str]) -> dict[str, Path]:
    """Every module of the package (``__init__.py`` names its package), by dotted name."""
    out = {}
    for folder, dotted in packages.items():
        for path in sorted((root / folder).rglob("*.py")):
            parts = list(path.relative_to(root / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([dotted] + parts)] = path
    return out


def get_import_graph(root: Path = ROOT, packages: dict[str, str] = PACKAGES):
    """The module import graph: an edge for every import of one of our modules, wherever it is written
    (module level, inside a function, under ``if TYPE_CHECKING``); ``from . import x`` names module x."""
    import networkx as nx

    modules = get_module_names(root, packages)
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1])
                    base = f"{base}.{node.module}" if node.module else base
                else:
                    base = node.module or ""
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                while target not in modules and "." in target:  # ostlab.spec.events.X -> ostlab.spec.events
                    target = target.rsplit(".", 1)[0]
                if target in modules and target != name:
                    graph.add_edge(name, target)
    return graph


def find_import_cycles(graph) -> list[list[str]]:
    """The groups of modules that import one another (strongly connected components of two or more)."""
    import networkx as nx

    return sorted(sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1)


def test_no_import_cycles_between_modules():
    """No module imports, directly or through others, a module that imports it (late imports included)."""
    graph = get_import_graph()
    assert graph.number_of_nodes() > 80 and graph.number_of_edges() > 200  # the graph is the package's
    assert graph.has_edge("ostlab.refimpl.engine", "ostlab.refimpl.channel")
    cycles = find_import_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_import_cycle_check_catches_a_cycle(tmp_path):
    """Negative control: a synthetic package whose modules import each other (one late) is reported."""
    import networkx as nx

    g = nx.DiGraph([("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])
    assert find_import_cycles(g) == [["a", "b", "c"]]
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "one.py").write_text("from .sub import two\n")
    (pkg / "sub" / "two.py").write_text("def f():\n    from ..one import x  # late import\n")
    (pkg / "three.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import one\n")
    (pkg / "four.py").write_text("import pkg.three\n")
    found = get_import_graph(tmp_path, {"pkg": "pkg"})
    assert find_import_cycles(found) == [["pkg.one", "pkg.sub.two"]]
    assert found.has_edge("pkg.three", "pkg.one") and found.has_edge("pkg.four", "pkg.three")
