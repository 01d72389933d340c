"""Concrete values: what a predicate, region, distribution or spec *is* for one instance.

The compiler turns the symbolic IR into these for an instance i
(``instantiate(ir, i)``); the environments layer evaluates them on batches of
states (``spectrl_dsl.envs.predicates``, ``spectrl_dsl.envs.monitor``).  Pure
frozen dataclasses of floats and tuples: hashable, comparable, JSON-friendly,
no numpy.

Atomic predicates are ``Atom(kind, args)`` with ``kind`` a key of
``catalog.PREDICATES`` and ``args`` the (name, value) pairs in the catalog's
parameter order, every default filled in.  A value is a float, a tuple of
floats (a point) or a region.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

Vec = tuple[float, ...]

# --------------------------------------------------------------------------- regions


@dataclass(frozen=True)
class Box:
    lo: Vec
    hi: Vec

    @property
    def center(self) -> Vec:
        return tuple((a + b) / 2 for a, b in zip(self.lo, self.hi))


@dataclass(frozen=True)
class Ball:
    center: Vec
    radius: float


Region = Union[Box, Ball]

# --------------------------------------------------------------------------- predicates


@dataclass(frozen=True)
class Atom:
    """A built-in predicate with concrete arguments, e.g. ``reach((5.0, 0.0), 1.0)``."""

    kind: str
    args: tuple[tuple[str, object], ...]

    def arg(self, name: str):
        for key, value in self.args:
            if key == name:
                return value
        raise KeyError(name)


@dataclass(frozen=True)
class TrueP:
    """The predicate that always holds (robustness +inf is avoided: it is 1.0)."""


@dataclass(frozen=True)
class AndP:
    left: "Pred"
    right: "Pred"


@dataclass(frozen=True)
class OrP:
    left: "Pred"
    right: "Pred"


Pred = Union[Atom, TrueP, AndP, OrP]

# --------------------------------------------------------------------------- distributions


@dataclass(frozen=True)
class Uniform:
    """Uniform over a box."""

    box: Box


@dataclass(frozen=True)
class Normal:
    """Normal around ``mean`` with per-axis ``std``, truncated at +-``trunc`` stds."""

    mean: Vec
    std: float
    trunc: float = 1.0


@dataclass(frozen=True)
class EnvDefault:
    """The environment's own initial distribution (e.g. gymnasium's reset)."""


Dist = Union[Uniform, Normal, EnvDefault]

# --------------------------------------------------------------------------- specifications


@dataclass(frozen=True)
class SAchieve:
    pred: Pred


@dataclass(frozen=True)
class SEnsuring:
    spec: "SpecV"
    pred: Pred


@dataclass(frozen=True)
class SSeq:
    left: "SpecV"
    right: "SpecV"


@dataclass(frozen=True)
class SChoice:
    left: "SpecV"
    right: "SpecV"


SpecV = Union[SAchieve, SEnsuring, SSeq, SChoice]
