"""Every numbered rule in the spec documents has a test that names it (brief: one source of rules)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RULE_DEF = re.compile(r"^\*\*(R\d{3,4})\*\*", re.M)
RULE_REF = re.compile(r"(?<![A-Za-z0-9])R\d{3,4}(?!\d)")


def get_rules() -> dict[str, str]:
    """Rule id -> the document that defines it."""
    out = {}
    for doc in sorted((ROOT / "spec").glob("*.md")):
        for rule in RULE_DEF.findall(doc.read_text(encoding="utf-8")):
            assert rule not in out, f"{rule} defined twice ({out[rule]} and {doc.name})"
            out[rule] = doc.name
    return out


def get_test_references() -> set[str]:
    refs: set[str] = set()
    for path in sorted((ROOT / "tests").rglob("*.py")):
        if path.name == "test_rules.py":
            continue
        refs.update(RULE_REF.findall(path.read_text(encoding="utf-8")))
    return refs


def test_rules_are_defined():
    """The spec defines rules at all (so the next test cannot pass vacuously)."""
    assert len(get_rules()) >= 40


def test_every_rule_has_a_test():
    missing = sorted(set(get_rules()) - get_test_references(), key=lambda r: int(r[1:]))
    assert not missing, f"rules without a test naming them: {', '.join(missing)}"


def test_tests_cite_only_existing_rules():
    unknown = sorted(get_test_references() - set(get_rules()), key=lambda r: int(r[1:]))
    assert not unknown, f"tests cite rules the spec does not define: {', '.join(unknown)}"
