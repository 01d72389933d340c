"""Golden IR text dumps and DOT files for every example (SPECTRL_UPDATE_GOLDENS=1 rewrites).

A changed golden is a diff to review, never to accept blindly.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spectrl_dsl.ir.serialize import dump_json, dump_text, load_json
from spectrl_dsl.pipeline import compile_file
from spectrl_dsl.render import to_pydot

ROOT = Path(__file__).parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.spec"))
GOLDEN = ROOT / "tests" / "data" / "golden"
UPDATE = os.environ.get("SPECTRL_UPDATE_GOLDENS", "") not in ("", "0")


def _compare(path: Path, text: str) -> None:
    if UPDATE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        return
    assert path.exists(), f"missing golden {path}; run with SPECTRL_UPDATE_GOLDENS=1"
    assert text == path.read_text(encoding="utf-8"), f"{path} differs"


def test_there_are_examples():
    assert EXAMPLES, "examples/*.spec is empty"


@pytest.mark.parametrize("spec", EXAMPLES, ids=lambda p: p.stem)
def test_example_compiles_to_its_golden_dump_and_dot(spec: Path):
    ir = compile_file(spec)
    _compare(GOLDEN / f"{spec.stem}.ir.txt", dump_text(ir))
    _compare(GOLDEN / f"{spec.stem}.dot", to_pydot(ir).to_string())
    assert load_json(dump_json(ir)) == ir
