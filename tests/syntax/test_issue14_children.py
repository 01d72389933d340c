"""Issue 14: ``Node.children`` reads each class's field names once; the children are still
every node-valued field (and node in a tuple field) but the span, in field order."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest

from spectrl_dsl.syntax import ast
from spectrl_dsl.syntax.parser import parse

ROOT = Path(__file__).parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.spec"))


def _children_by_fields(node):
    out = []
    for f in fields(node):
        if f.name == "span":
            continue
        value = getattr(node, f.name)
        if isinstance(value, ast.Node):
            out.append(value)
        elif isinstance(value, tuple):
            out.extend(item for item in value if isinstance(item, ast.Node))
    return out


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_children_are_the_node_fields_in_order(path):
    module = parse(path.read_text(encoding="utf-8"), str(path))
    kinds = set()
    for node in module.walk():
        kinds.add(type(node))
        got = list(node.children())
        want = _children_by_fields(node)
        assert len(got) == len(want) and all(a is b for a, b in zip(got, want)), node
    assert len(kinds) > 10
