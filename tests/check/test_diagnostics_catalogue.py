"""docs/diagnostics.md lists every code the front end emits, with examples that match the goldens."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "diagnostics.md").read_text(encoding="utf-8")
SOURCES = [ROOT / "spectrl_dsl" / "pipeline.py", ROOT / "spectrl_dsl" / "syntax" / "parser.py",
           *sorted((ROOT / "spectrl_dsl" / "check").glob("*.py"))]


def emitted_codes() -> set[str]:
    codes: set[str] = set()
    for path in SOURCES:
        codes |= set(re.findall(r'"(E[0-57-9]\d\d)"', path.read_text(encoding="utf-8")))
    return codes


def test_every_emitted_code_is_documented() -> None:
    documented = set(re.findall(r"^### (E\d{3}):", DOC, flags=re.M))
    missing = emitted_codes() - documented
    assert not missing, f"codes without an entry in docs/diagnostics.md: {sorted(missing)}"
    assert {"E001", "E006", "E101", "E201", "E301", "E401", "E501", "E701"} <= documented


def test_documented_examples_match_the_goldens() -> None:
    blocks = re.findall(r"```text\n(tests/data/diagnostics/(\w+)\.spec:.*?)\n```", DOC, flags=re.S)
    assert len(blocks) >= 60
    for text, name in blocks:
        expected = (ROOT / "tests" / "data" / "diagnostics" / f"{name}.expected").read_text(
            encoding="utf-8")
        assert text + "\n" == expected, name


def test_compiler_section_is_reserved() -> None:
    assert "## E6xx: compiler" in DOC
