"""Golden diagnostics: each tests/data/diagnostics/NAME.spec against NAME.expected.

The expected text is exactly what ``SpecError.render()`` prints for
``check_source(source, "tests/data/diagnostics/NAME.spec")``: messages,
positions, caret runs, notes, help and the final count.  Regenerate with
``SPECTRL_UPDATE_GOLDENS=1 pytest tests/check/test_golden_diagnostics.py`` and
review every diff by eye before committing.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.pipeline import check_source

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "diagnostics"
CASES = sorted(p.stem for p in DATA.glob("*.spec"))
UPDATE = os.environ.get("SPECTRL_UPDATE_GOLDENS") == "1"


def rendered(name: str) -> str:
    path = DATA / f"{name}.spec"
    source = path.read_text(encoding="utf-8")
    filename = path.relative_to(ROOT).as_posix()
    with pytest.raises(SpecError) as info:
        check_source(source, filename)
    return info.value.render() + "\n"


@pytest.mark.parametrize("name", CASES)
def test_golden(name: str) -> None:
    actual = rendered(name)
    expected_path = DATA / f"{name}.expected"
    if UPDATE:
        expected_path.write_text(actual, encoding="utf-8")
    assert expected_path.exists(), f"missing {expected_path}; run with SPECTRL_UPDATE_GOLDENS=1"
    assert actual == expected_path.read_text(encoding="utf-8")


def test_enough_distinct_codes() -> None:
    codes = set()
    for name in CASES:
        text = (DATA / f"{name}.expected").read_text(encoding="utf-8")
        codes |= set(re.findall(r"error\[(E\d{3})\]", text))
    assert len(codes) >= 30, sorted(codes)


def test_every_expected_has_a_spec() -> None:
    orphans = [p.name for p in DATA.glob("*.expected") if p.stem not in CASES]
    assert not orphans


def test_multi_error_files_report_all_sorted() -> None:
    for name in ("multi_errors_sorted", "multi_errors_tower"):
        path = DATA / f"{name}.spec"
        with pytest.raises(SpecError) as info:
            check_source(path.read_text(encoding="utf-8"), name)
        diags = info.value.diagnostics
        assert len(diags) >= 5
        positions = [(d.span.line, d.span.column) for d in diags]
        assert positions == sorted(positions)
