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
    """The ostlab parts a source file imports, from relative or absolute imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level >= 2 and node.module:
                out.add(node.module.split(".")[0])
            elif node.level >= 2:
                out.update(a.name.split(".")[0] for a in node.names)
            elif node.level == 0 and node.module and node.module.startswith("ostlab"):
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
