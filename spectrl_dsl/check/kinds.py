"""Kinds of expressions: what a checked expression denotes.

The grammar has one expression syntax for numbers, vectors, regions,
predicates and distributions; the checker gives every expression a ``Kind``:

=========  =====================================================================
``number``  a real number (``0.5``, ``2 * h``, ``sqrt(2)``, an index variable)
``vector``  a tuple of numbers, ``dim`` its length; a *point* is a vector whose
            length is the environment's position dimension (2 in car2d and
            arm2link)
``box``     ``box(lo, hi)``, ``dim`` the length of its corners
``ball``    ``ball(center, radius)``
``pred``    a predicate; ``dim`` is the dimension of the positions it reads,
            ``atoms`` the built-in predicates it is made of, ``single`` whether it
            is exactly one of them (so ``center(p)`` is meaningful)
``dist``    a distribution (``uniform``, ``normal``), ``dim`` its space's dimension
``string``  a string literal (gymnasium ids only)
``spec``    a named spec (only where a spec is expected)
``error``   the kind of an expression that already has an error: accepted
            everywhere, so one mistake gives one diagnostic
=========  =====================================================================

``region`` is not a kind of its own but an expectation: a box or a ball.
Arithmetic: number op number; vector + vector and vector - vector of equal
length; number * vector, vector * number and vector / number; unary minus of a
number or a vector.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .. import catalog

__all__ = ["Kind", "NUMBER", "STRING", "SPEC", "ERROR", "vector", "describe", "accepts",
           "describe_expected", "POSITION_PREDICATES", "SCALAR_PREDICATES",
           "EXTENT_PREDICATES"]

#: Built-in predicates whose geometry is a position (a point, box or ball).
POSITION_PREDICATES = frozenset(n for n, s in catalog.PREDICATES.items() if s.needs == "position")
#: Built-in predicates whose geometry is a number (an angle, a height, a threshold).
SCALAR_PREDICATES = frozenset(catalog.PREDICATES) - POSITION_PREDICATES
#: Built-in predicates with an extent (a tolerance, a radius, box half-widths) to scale.
EXTENT_PREDICATES = frozenset(n for n, (_, sized) in catalog.PREDICATE_TRANSFORMS.items()
                              if sized is not None)


@dataclass(frozen=True)
class Kind:
    """The kind of an expression; see the module docstring."""

    tag: str
    dim: int | None = None
    atoms: frozenset[str] = field(default=frozenset())
    single: bool = False

    @property
    def is_error(self) -> bool:
        return self.tag == "error"


NUMBER = Kind("number")
STRING = Kind("string")
SPEC = Kind("spec")
ERROR = Kind("error")


_VECTORS: dict = {}


def vector(dim: int | None) -> Kind:
    """``Kind("vector", dim)``, one shared (frozen) object per length."""
    kind = _VECTORS.get(dim)
    if kind is None:
        kind = _VECTORS[dim] = Kind("vector", dim)
    return kind


def describe(kind: Kind) -> str:
    """A noun phrase for messages: 'a number', 'a vector of length 3', 'a box'."""
    if kind.tag == "vector":
        return f"a vector of length {kind.dim}" if kind.dim is not None else "a vector"
    return {
        "number": "a number",
        "box": "a box",
        "ball": "a ball",
        "pred": "a predicate",
        "dist": "a distribution",
        "string": "a string",
        "spec": "a spec",
        "error": "an invalid expression",
    }.get(kind.tag, kind.tag)


#: Expectations, as the catalog writes parameter kinds, and the kinds they accept.
_EXPECTATIONS: dict[str, tuple[frozenset[str], str]] = {
    "number": (frozenset({"number"}), "a number"),
    "vector": (frozenset({"vector"}), "a vector"),
    "point": (frozenset({"vector"}), "a point"),
    "region": (frozenset({"box", "ball"}), "a region (box or ball)"),
    "box": (frozenset({"box"}), "a box"),
    "ball": (frozenset({"ball"}), "a ball"),
    "pred": (frozenset({"pred"}), "a predicate"),
    "dist": (frozenset({"dist"}), "a distribution"),
    "point|ball": (frozenset({"vector", "ball"}), "a point or a ball"),
    "region|pred": (frozenset({"box", "ball", "pred"}), "a region or a predicate"),
    "number|vector": (frozenset({"number", "vector"}), "a number or a vector"),
    "const": (frozenset({"number", "vector"}), "a number or a vector"),
    "string": (frozenset({"string"}), "a string"),
}


def accepts(expected: str, kind: Kind) -> bool:
    """Whether an expression of ``kind`` may stand where ``expected`` is needed."""
    if kind.is_error:
        return True
    tags, _ = _EXPECTATIONS[expected]
    return kind.tag in tags


def describe_expected(expected: str) -> str:
    return _EXPECTATIONS[expected][1]
