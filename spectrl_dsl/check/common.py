"""What the checker's parts share: the values of constant expressions, definitions,
names bound in a scope, the environment, an expression's result, and how messages print
numbers.

``DEFAULT_TRAIN``, ``INSTANCE_NAME`` and ``ARG_CONSTRAINTS`` are the catalog's tables
(``spectrl_dsl.catalog``), which the compiler reads too; ``POSITION_DIM`` is the
checker's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import catalog
from ..syntax import ast
from .gym_info import GymInfo
from .kinds import ERROR, Kind

__all__ = ["INSTANCE_NAME", "DEFAULT_TRAIN", "POSITION_DIM", "ARG_CONSTRAINTS", "Value",
           "Scope", "fmt", "plural", "is_int", "finite", "DefInfo", "Local", "EnvInfo",
           "_Result", "_ERR", "_neg", "_arith"]

#: The instance index: a name in predicate, region, init and env expressions, unless a
#: definition, a family parameter or a repeat variable of that name shadows it.
INSTANCE_NAME = catalog.INSTANCE_NAME

#: The training instances when no ``train`` is declared (docs/design.md).
DEFAULT_TRAIN = catalog.DEFAULT_TRAIN
#: Positions (car, end effector) are 2-D in every built-in environment that has them.
POSITION_DIM = 2

#: Range constraints (catalog.check_constraint) of built-in function arguments.
ARG_CONSTRAINTS = catalog.ARG_CONSTRAINTS

Value = object  # float | tuple[float, ...] | ("box", lo, hi) | ("ball", c, r) | None


def fmt(value: object) -> str:
    """A number or vector as a message shows it: 3, 0.5, (1, 2)."""
    if isinstance(value, tuple):
        return "(" + ", ".join(fmt(v) for v in value) + ")"
    if isinstance(value, (int, float)):
        if math.isfinite(value) and value == int(value) and abs(value) < 1e16:
            return str(int(value))
        return f"{value:.6g}"
    return str(value)


def plural(n: int, word: str) -> str:
    if n == 1:
        return f"{n} {word}"
    return f"{n} {'indices' if word == 'index' else word + 's'}"


def is_int(value: object) -> bool:
    return isinstance(value, float) and math.isfinite(value) and value == int(value)


def finite(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, tuple):
        return all(finite(v) for v in value if not isinstance(v, str))
    return True


@dataclass
class DefInfo:
    """A top-level definition and what checking it found."""

    decl: ast.ConstDef | ast.RegionDef | ast.PredDef | ast.SpecDef
    sort: str
    kind: Kind | None = None
    value: Value = None

    @property
    def name(self) -> str:
        return self.decl.name

    @property
    def params(self) -> tuple[str, ...]:
        return getattr(self.decl, "params", ())

    def describe(self) -> str:
        if self.params:
            return {"region": "a family of regions", "predicate": "a family of predicates",
                    "spec": "a family of specs"}[self.sort]
        return "a " + self.sort


@dataclass(frozen=True)
class Local:
    """A name bound inside a definition: a family parameter, a repeat variable."""

    what: str  # "index variable" | "environment parameter"


@dataclass
class EnvInfo:
    name: str
    signature: catalog.EnvSignature | None  # None for gym
    quantities: tuple[str, ...]
    init_dim: int | None
    position_dim: int | None
    obs_dim: int | None
    gym: GymInfo | None = None  # a gym environment's spaces and parameters, when known
    gym_id: str | None = None


Scope = dict  # str -> Local


@dataclass(slots=True)
class _Result:
    kind: Kind
    value: Value = None


_ERR = _Result(ERROR)


def _neg(value: Value) -> Value:
    if isinstance(value, float):
        return -value
    if isinstance(value, tuple):
        return tuple(-v for v in value)
    return None


def _arith(op: str, a: Value, b: Value) -> Value:
    apply = {"+": lambda x, y: x + y, "-": lambda x, y: x - y,
             "*": lambda x, y: x * y, "/": lambda x, y: x / y}[op]
    if isinstance(a, tuple) and isinstance(b, tuple):
        return tuple(apply(x, y) for x, y in zip(a, b))
    if isinstance(a, tuple):
        return tuple(apply(x, b) for x in a)
    if isinstance(b, tuple):
        return tuple(apply(a, y) for y in b)
    return apply(a, b)
