"""Issue 14 (speed of the front end), the syntax side.

* ``Node.children`` reads each class's field names once; the children are still every
  node-valued field (and node in a tuple field) but the span, in field order;
* Lark is imported where first used: checking a valid text never imports it (a syntax
  error does, for Lark's diagnostics).
"""

from __future__ import annotations

import subprocess
import sys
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


def test_a_valid_text_is_checked_without_importing_lark():
    probe = ("import sys\nfrom spectrl_dsl.pipeline import check_module_source\n"
             f"check_module_source(open({str(EXAMPLES[0])!r}).read(), 'x.spec')\n"
             "print('lark' in sys.modules)\n"
             "from spectrl_dsl.syntax.parser import parse\n"
             "try:\n    parse('env car2d\\npred = 1\\n')\nexcept Exception as e:\n"
             "    print(type(e).__name__, 'lark' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert done.stdout.split() == ["False", "SpecError", "True"], done.stderr
