"""Issue 31, item 5: every default and argument range the checker and the compiler share is
one table of ``spectrl_dsl.catalog``, which both read.

Three kinds of test: the modules hold the catalog's objects themselves (identity, not
equal copies); no module of ``check/``, ``ir/``, ``syntax/`` or ``pipeline.py`` writes such
a table out again (its source is scanned, so a copy under any name is found); and the
checker and the compiler draw a constraint's bound at the same place (a value on the
bound is refused by both or by neither).  The scanner is run on the copies the modules
used to hold, so that it is known to find them.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from spectrl_dsl import catalog
from spectrl_dsl.check import DEFAULT_TRAIN as CHECK_DEFAULT_TRAIN
from spectrl_dsl.check import calls as check_calls
from spectrl_dsl.check import common as check_common
from spectrl_dsl.check import gym_info
from spectrl_dsl.check import kinds as check_kinds
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.ir import build as ir_build
from spectrl_dsl.ir import checks as ir_checks
from spectrl_dsl.ir import refs as ir_refs
from spectrl_dsl.ir import symbolic
from spectrl_dsl.pipeline import check_source, compile_source
from spectrl_dsl.syntax import descent, parser

#: The module, not the function ``spectrl_dsl.ir.instantiate`` that the package exports.
ir_instantiate = importlib.import_module("spectrl_dsl.ir.instantiate")

PACKAGE = Path(__file__).resolve().parents[1] / "spectrl_dsl"
SCANNED = sorted([*(PACKAGE / "check").glob("*.py"), *(PACKAGE / "ir").glob("*.py"),
                  *(PACKAGE / "syntax").glob("*.py"), PACKAGE / "pipeline.py"])
CONSTRAINT_WORDS = frozenset({"positive", "nonnegative", "int>=0", "int>=1", "unit", "prob"})


# --------------------------------------------------------------------------- the objects


def test_the_default_training_instances_are_one_object():
    assert CHECK_DEFAULT_TRAIN is catalog.DEFAULT_TRAIN
    assert check_common.DEFAULT_TRAIN is catalog.DEFAULT_TRAIN
    assert ir_build.DEFAULT_TRAIN is catalog.DEFAULT_TRAIN
    assert catalog.DEFAULT_TRAIN == ((0, 5),)
    ir = compile_source("env car2d\ntask t {\n    spec achieve reach((1, 1), 1)\n}\n")
    assert ir.train.ranges == catalog.DEFAULT_TRAIN


def test_argument_ranges_are_one_table():
    assert check_common.ARG_CONSTRAINTS is catalog.ARG_CONSTRAINTS
    assert check_calls.ARG_CONSTRAINTS is catalog.ARG_CONSTRAINTS
    # the builder's per-function view is the catalog's table, regrouped and in its order
    regrouped = [(f, a, c) for f, pairs in ir_checks._ARG_CONSTRAINTS.items() for a, c in pairs]
    assert sorted(regrouped) == sorted((f, a, c) for (f, a), c in catalog.ARG_CONSTRAINTS.items())
    for func, pairs in ir_checks._ARG_CONSTRAINTS.items():
        assert [a for a, _ in pairs] == [a for (f, a) in catalog.ARG_CONSTRAINTS if f == func]
    assert ir_instantiate._INT_ARGS == {k for k, c in catalog.ARG_CONSTRAINTS.items()
                                        if c.startswith("int")}


def test_predicate_transforms_and_the_instance_name_are_one_table():
    assert ir_refs._TRANSFORMABLE is catalog.PREDICATE_TRANSFORMS
    assert set(catalog.PREDICATE_TRANSFORMS) == set(catalog.PREDICATES)
    assert check_kinds.EXTENT_PREDICATES == {n for n, (_, sized) in
                                             catalog.PREDICATE_TRANSFORMS.items() if sized}
    assert check_kinds.POSITION_PREDICATES | check_kinds.SCALAR_PREDICATES == set(catalog.PREDICATES)
    assert symbolic.INSTANCE is catalog.INSTANCE_NAME
    assert check_common.INSTANCE_NAME is catalog.INSTANCE_NAME
    assert parser.RESERVED_WORDS is descent.KEYWORDS
    assert gym_info.numeric_attributes is catalog.numeric_attributes


# --------------------------------------------------------------------------- no copies


def _literal(node: ast.AST):
    """The value of a literal (``frozenset({...})`` and ``set(...)`` included), else a
    sentinel."""
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id in ("frozenset", "set", "tuple") and len(node.args) == 1 \
            and not node.keywords:
        inner = _literal(node.args[0])
        return _NO if inner is _NO else frozenset(inner) if node.func.id != "tuple" \
            else tuple(inner)
    try:
        return ast.literal_eval(node)
    except (ValueError, TypeError, SyntaxError, MemoryError, RecursionError):
        return _NO


_NO = object()


def _strings(value) -> set[str]:
    if isinstance(value, str):
        return {value}
    if isinstance(value, dict):
        return set().union(*(_strings(k) | _strings(v) for k, v in value.items())) if value \
            else set()
    if isinstance(value, (tuple, list, set, frozenset)):
        return set().union(*(_strings(v) for v in value)) if value else set()
    return set()


_ARGS_OF: dict[str, set[str]] = {}
for (_f, _a) in [*catalog.ARG_CONSTRAINTS,
                 *((f, a) for f, pair in catalog.PREDICATE_TRANSFORMS.items()
                   for a in pair if a is not None)]:
    _ARGS_OF.setdefault(_f, set()).add(_a)


def _restates_an_argument_table(value) -> bool:
    """Whether a literal pairs built-in functions with their arguments (a range or a
    transform table under any name or shape: ``("reach", "eps")``, ``{"reach": (("eps",
    "nonnegative"),)}``, ``{"reach": ("target", "eps")}``)."""
    if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, str) for v in value):
        if value[1] in _ARGS_OF.get(value[0], ()):
            return True
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(k, str) and _ARGS_OF.get(k, set()) & _strings(v):
                return True
            if _restates_an_argument_table(k) or _restates_an_argument_table(v):
                return True
    if isinstance(value, (tuple, list, set, frozenset)):
        return any(_restates_an_argument_table(v) for v in value)
    return False


def _shared_values() -> dict[str, object]:
    return {
        "catalog.DEFAULT_TRAIN": catalog.DEFAULT_TRAIN,
        "catalog.DEFAULT_TRAIN[0]": catalog.DEFAULT_TRAIN[0],
        "descent.KEYWORDS": descent.KEYWORDS,
        "kinds.POSITION_PREDICATES": check_kinds.POSITION_PREDICATES,
        "kinds.SCALAR_PREDICATES": check_kinds.SCALAR_PREDICATES,
        "kinds.EXTENT_PREDICATES": check_kinds.EXTENT_PREDICATES,
        "instantiate._INT_ARGS": ir_instantiate._INT_ARGS,
    }


def copies_in(text: str, own: str = "") -> list[str]:
    """Where ``text`` (one module's source) restates a shared table: ``line: what``.
    ``own`` names the table the module defines itself (``descent.KEYWORDS``)."""
    found = []
    tree = ast.parse(text)
    shared = _shared_values()
    keys = {id(n.slice) for n in ast.walk(tree) if isinstance(n, ast.Subscript)}
    for node in ast.walk(tree):
        if id(node) in keys:  # a look-up, table["reach", "eps"], is not a table
            continue
        if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            value = _literal(node.value)
            if value is _NO:
                continue
            if value == catalog.INSTANCE_NAME and isinstance(node.value, ast.Constant):
                found.append(f"{node.lineno}: the instance name {value!r} "
                             "(catalog.INSTANCE_NAME)")
            for name, table in shared.items():
                if name != own and value == table and not isinstance(value, str):
                    found.append(f"{node.lineno}: a copy of {name}")
        if isinstance(node, (ast.Dict, ast.Tuple, ast.Set, ast.Call)):
            value = _literal(node)
            if value is not _NO and _restates_an_argument_table(value):
                found.append(f"{node.lineno}: a table of built-in arguments "
                             "(catalog.ARG_CONSTRAINTS / PREDICATE_TRANSFORMS)")
    return sorted(set(found))


@pytest.mark.parametrize("path", SCANNED, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_writes_a_shared_table_again(path: Path):
    own = "descent.KEYWORDS" if path.name == "descent.py" else ""
    found = copies_in(path.read_text(encoding="utf-8"), own)
    assert not found, f"{path.relative_to(PACKAGE)} restates catalog tables:\n" + "\n".join(found)


#: What check/checker.py, ir/build.py, ir/symbolic.py, ir/instantiate.py, check/kinds.py and
#: syntax/parser.py held before issue 31 (their copies, shortened).
OLD_COPIES = {
    "DEFAULT_TRAIN = (0, 5)\n": "a copy of catalog.DEFAULT_TRAIN[0]",
    "DEFAULT_TRAIN = ((0, 5),)\n": "a copy of catalog.DEFAULT_TRAIN",
    'INSTANCE = "i"\n': "the instance name",
    'ARG_CONSTRAINTS = {("reach", "eps"): "positive", ("ball", "radius"): "positive"}\n':
        "a table of built-in arguments",
    '_ARG_CONSTRAINTS = {"reach": (("eps", "nonnegative"),),\n'
    '                    "hold_angle": (("eps", "nonnegative"), ("steps", "int>=1"))}\n':
        "a table of built-in arguments",
    '_TRANSFORMABLE = {"reach": ("target", "eps"), "tip_above": ("height", None)}\n':
        "a table of built-in arguments",
    '_INT_ARGS = {("hold_angle", "steps"), ("above", "dim"), ("below", "dim")}\n':
        "a table of built-in arguments",
    'EXTENT = frozenset({"reach", "inside", "avoid", "hold_angle", "reach_angle"})\n':
        "a copy of kinds.EXTENT_PREDICATES",
    "RESERVED = frozenset({" + ", ".join(repr(w) for w in sorted(descent.KEYWORDS)) + "})\n":
        "a copy of descent.KEYWORDS",
}


@pytest.mark.parametrize("text", sorted(OLD_COPIES))
def test_the_scanner_finds_the_old_copies(text: str):
    # A test that cannot fail is a defect: each copy the modules held is found again.
    found = copies_in(text)
    assert any(OLD_COPIES[text] in f for f in found), (text, found)


def test_the_scanner_lets_plain_code_be():
    text = ('if sig.name in ("inside", "avoid"):\n    pass\n'
            'WORDS = {"position": "a position"}\nDIM = 2\nk = ("reach", "target", "eps")\n'
            'c = catalog.ARG_CONSTRAINTS["reach", "eps"]\n')
    assert copies_in(text) == []


# --------------------------------------------------------------------------- one bound


def _checker_refuses(call: str) -> bool:
    try:
        check_source(f"env {_env(call)}\ntask t {{\n    spec achieve {call}\n}}\n", probe=False)
    except SpecError as err:
        return any(d.code == "E304" for d in err.diagnostics)
    return False


def _env(call: str) -> str:
    return {"hold_angle": "cartpole", "reach_angle": "pendulum"}.get(call.split("(")[0],
                                                                     "car2d")


@pytest.mark.parametrize("bound", [0.0, -0.5, 0.25])
def test_checker_and_compiler_draw_eps_at_the_same_bound(bound: float):
    # reach's eps on the bound: the checker refuses the constant, the compiler the
    # instance the update rule takes there (docs/language.md: eps > 0)
    refused_by_checker = _checker_refuses(f"reach((1, 1), {bound})")
    text = ("env car2d\npred g[j] = reach((1, 1), 1 - j * " + str(1 - bound) + ")\n"
            "task t {\n    spec achieve g[0]\n    update_pred g[j] -> g[j + 1]\n}\n"
            "train 0..1\n")
    try:
        compile_source(text)
        refused_by_compiler = False
    except SpecError as err:
        assert [d.code for d in err.diagnostics] == ["E603"]
        refused_by_compiler = True
    want = catalog.check_constraint(bound, catalog.ARG_CONSTRAINTS["reach", "eps"]) is not None
    assert refused_by_checker == refused_by_compiler == want


@pytest.mark.parametrize("key", sorted(catalog.ARG_CONSTRAINTS))
def test_every_constraint_is_applied_by_the_checker(key):
    func, arg = key
    constraint = catalog.ARG_CONSTRAINTS[key]
    bad = {"positive": 0, "nonnegative": -1, "int>=0": -1, "int>=1": 0}[constraint]
    call = {
        ("reach", "eps"): f"reach((1, 1), {bad})",
        ("ball", "radius"): f"inside(ball((1, 1), {bad}))",
        ("normal", "std"): None, ("normal", "trunc"): None,
        ("hold_angle", "eps"): f"hold_angle(0, {bad})",
        ("hold_angle", "steps"): f"hold_angle(0, 0.1, {bad})",
        ("reach_angle", "eps"): f"reach_angle(0, {bad})",
        ("above", "dim"): f"above({bad}, 0)", ("below", "dim"): f"below({bad}, 0)",
    }[key]
    if call is None:  # a distribution: in the init
        value = {"std": f"normal((0, 0), {bad})", "trunc": f"normal((0, 0), 0.3, {bad})"}[arg]
        text = f"env car2d\ntask t {{\n    init {value}\n    spec achieve reach((1, 1), 1)\n}}\n"
        with pytest.raises(SpecError) as info:
            check_source(text, probe=False)
        assert [d.code for d in info.value.diagnostics] == ["E304"]
        return
    assert _checker_refuses(call), call
