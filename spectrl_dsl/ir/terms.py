"""Symbolic predicates, regions, distributions and specs: ``values.*`` with numbers in ``i``.

Each class mirrors a concrete class of ``spectrl_dsl.values`` with every
number an expression of the instance index (``ir.symbolic.Expr``):

=====================  =====================================================
symbolic               concrete (``values``)
=====================  =====================================================
``SBox`` / ``SBall``   ``Box`` / ``Ball``
``PAtom``              ``Atom`` (same ``kind`` and argument names)
``PTrue``, ``PAnd``,   ``TrueP``, ``AndP``, ``OrP``
``POr``
``PRef``               no counterpart: a named predicate as written
                       (``source[7 - i]``); its ``body`` is the meaning
``DUniform``,          ``Uniform``, ``Normal``, ``EnvDefault``
``DNormal``,
``DEnvDefault``
``SAchieve``, ...      ``SAchieve``, ``SEnsuring``, ``SSeq``, ``SChoice``
                       (``SSeq``/``SChoice`` are n-ary here, binary there)
=====================  =====================================================

Spans are excluded from equality.  :func:`pred_str` prints a predicate short
(``source[7 - i] and avoid(obs)``) or expanded (``inside(box((12, 14 - 2*i),
...)))``); every printer shows closed forms (``ir.symbolic.closed_view``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Union

from ..diagnostics import NO_SPAN, Span
from . import symbolic as sym
from .symbolic import Expr

__all__ = [
    "SVec", "SBox", "SBall", "SRegion", "SValue", "PAtom", "PTrue", "PAnd", "POr", "PRef",
    "SPred", "DUniform", "DNormal", "DEnvDefault", "SDist", "SAchieve", "SEnsuring", "SSeq",
    "SChoice", "SSpec", "TRUE", "conj", "pred_str", "value_str", "dist_str", "spec_str",
    "pred_exprs", "value_exprs", "dist_exprs", "atoms", "refs",
]


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False, kw_only=True)


#: A vector (point) of expressions.
SVec = tuple[Expr, ...]


@dataclass(frozen=True)
class SBox:
    """``box(lo, hi)``; ``label`` is the name it was referred by (``wall[1]``), if any."""

    lo: SVec
    hi: SVec
    label: str | None = None


@dataclass(frozen=True)
class SBall:
    center: SVec
    radius: Expr
    label: str | None = None


SRegion = Union[SBox, SBall]

#: An argument of an atom: a number, a point, a region, or None (an absent optional).
SValue = Union[Expr, SVec, SBox, SBall, None]

# --------------------------------------------------------------------------- predicates


@dataclass(frozen=True)
class PAtom:
    """A built-in predicate; ``args`` in ``catalog.PREDICATES`` order, defaults filled in."""

    kind: str
    args: tuple[tuple[str, SValue], ...]
    span: Span = _span()

    def arg(self, name: str) -> SValue:
        for key, value in self.args:
            if key == name:
                return value
        raise KeyError(name)


@dataclass(frozen=True)
class PTrue:
    span: Span = _span()


@dataclass(frozen=True)
class PAnd:
    left: "SPred"
    right: "SPred"
    span: Span = _span()


@dataclass(frozen=True)
class POr:
    left: "SPred"
    right: "SPred"
    span: Span = _span()


@dataclass(frozen=True)
class PRef:
    """A named predicate (or family member) as the spec refers to it at instance i.

    ``indices`` are the family indices at instance i (after the rewrite
    rules), ``shift`` the accumulated offset and ``scale`` the accumulated
    factor of ``update_pred NAME shift/scale`` rules (None when there are
    none); ``body`` is the predicate it stands for, every update applied.
    """

    name: str
    indices: tuple[Expr, ...]
    shift: SVec | None
    scale: Expr | None
    body: "SPred"
    span: Span = _span()


SPred = Union[PAtom, PTrue, PAnd, POr, PRef]

TRUE = PTrue()


def conj(a: SPred, b: SPred) -> SPred:
    """``a and b`` with ``true`` as the unit."""
    if isinstance(a, PTrue):
        return b
    if isinstance(b, PTrue):
        return a
    return PAnd(a, b)


# --------------------------------------------------------------------------- distributions


@dataclass(frozen=True)
class DUniform:
    box: SBox
    span: Span = _span()


@dataclass(frozen=True)
class DNormal:
    mean: SVec
    std: Expr
    trunc: Expr
    span: Span = _span()


@dataclass(frozen=True)
class DEnvDefault:
    span: Span = _span()


SDist = Union[DUniform, DNormal, DEnvDefault]

# --------------------------------------------------------------------------- specs


@dataclass(frozen=True)
class SAchieve:
    pred: SPred
    span: Span = _span()


@dataclass(frozen=True)
class SEnsuring:
    spec: "SSpec"
    pred: SPred
    span: Span = _span()


@dataclass(frozen=True)
class SSeq:
    """``parts[0]; parts[1]; ...`` (at least two parts)."""

    parts: tuple["SSpec", ...]
    span: Span = _span()


@dataclass(frozen=True)
class SChoice:
    """``parts[0] or parts[1] or ...`` (at least two parts)."""

    parts: tuple["SSpec", ...]
    span: Span = _span()


SSpec = Union[SAchieve, SEnsuring, SSeq, SChoice]

# --------------------------------------------------------------------------- traversal


def value_exprs(v: SValue) -> Iterator[Expr]:
    if v is None:
        return
    if isinstance(v, tuple):
        yield from v
    elif isinstance(v, SBox):
        yield from v.lo
        yield from v.hi
    elif isinstance(v, SBall):
        yield from v.center
        yield v.radius
    else:
        yield v


def atoms(p: SPred) -> Iterator[PAtom]:
    """Every atom of ``p`` (inside references too), left to right."""
    stack = [p]
    while stack:
        q = stack.pop()
        if isinstance(q, PAtom):
            yield q
        elif isinstance(q, (PAnd, POr)):
            stack.append(q.right)
            stack.append(q.left)
        elif isinstance(q, PRef):
            stack.append(q.body)


def refs(p: SPred) -> Iterator[PRef]:
    """Every named reference of ``p``, outermost first, left to right."""
    stack = [p]
    while stack:
        q = stack.pop()
        if isinstance(q, PRef):
            yield q
            stack.append(q.body)
        elif isinstance(q, (PAnd, POr)):
            stack.append(q.right)
            stack.append(q.left)


def pred_exprs(p: SPred) -> Iterator[Expr]:
    for atom in atoms(p):
        for _, v in atom.args:
            yield from value_exprs(v)


def dist_exprs(d: SDist) -> Iterator[Expr]:
    if isinstance(d, DUniform):
        yield from value_exprs(d.box)
    elif isinstance(d, DNormal):
        yield from d.mean
        yield d.std
        yield d.trunc


# --------------------------------------------------------------------------- printing


#: A memo of the printers (``memo={}`` shared by the calls that print one IR): the text of
#: each expression and predicate object printed, by ``id`` (the object is kept beside its
#: text, so its id stays its own while the memo lives), and ``symbolic.closed_view``'s
#: views of Iterate nodes.  Printing is a pure function of these immutable objects, and an
#: IR shares them between its vertices and edges, so a shared memo prints each object once
#: (``closed_view`` costs tens of microseconds).
Memo = dict


def expr_str(e: Expr, memo: Memo | None = None) -> str:
    return sym.identity_memo(memo, id(e), e, lambda: sym.to_str(sym.closed_view(e, memo)))


def value_str(v: SValue, expand: bool = True, memo: Memo | None = None) -> str:
    """Text of an argument; a named region prints by name unless ``expand``."""
    if not expand and isinstance(v, (SBox, SBall)) and v.label is not None:
        return v.label
    if v is None:
        return "none"
    if isinstance(v, tuple):
        return "(" + ", ".join(expr_str(x, memo) for x in v) + ")"
    if isinstance(v, SBox):
        return f"box({value_str(v.lo, memo=memo)}, {value_str(v.hi, memo=memo)})"
    if isinstance(v, SBall):
        return f"ball({value_str(v.center, memo=memo)}, {expr_str(v.radius, memo)})"
    return expr_str(v, memo)


def _atom_str(a: PAtom, expand: bool = True, memo: Memo | None = None) -> str:
    args = [value_str(v, expand, memo) for name, v in a.args if v is not None]
    return f"{a.kind}({', '.join(args)})"


def _shift_str(v: SVec, memo: Memo | None = None) -> str:
    return value_str(v, memo=memo) if len(v) > 1 else expr_str(v[0], memo)


def ref_str(r: PRef, memo: Memo | None = None) -> str:
    """``source[7 - i]``, ``goal + (0.5*i, 0)``, ``goal * 1.1^i``."""
    text = r.name
    if r.indices:
        text += "[" + ", ".join(expr_str(x, memo) for x in r.indices) + "]"
    if r.shift is not None:
        text += f" + {_shift_str(r.shift, memo)}"
    if r.scale is not None:
        text += f" * {expr_str(r.scale, memo)}"
    return text


def pred_str(p: SPred, expand: bool = False, memo: Memo | None = None) -> str:
    """Text of ``p``: references by name (default) or expanded to built-in predicates.

    ``memo``: a :data:`Memo` shared by the calls that print one IR (faster, same text).
    """
    return sym.identity_memo(memo, (id(p), expand), p, lambda: _pred_str(p, expand, memo))


def _pred_str(p: SPred, expand: bool, memo: Memo | None) -> str:
    if isinstance(p, PTrue):
        return "true"
    if isinstance(p, PAtom):
        return _atom_str(p, expand, memo)
    if isinstance(p, PRef):
        if expand:
            return pred_str(p.body, expand, memo)
        return ref_str(p, memo)
    if isinstance(p, PAnd):
        return (f"{_wrap(p.left, expand, PAnd, memo)} and "
                f"{_wrap(p.right, expand, PAnd, memo)}")
    if isinstance(p, POr):
        return f"{_wrap(p.left, expand, POr, memo)} or {_wrap(p.right, expand, POr, memo)}"
    raise TypeError(f"not a predicate: {p!r}")


def _wrap(p: SPred, expand: bool, parent: type, memo: Memo | None) -> str:
    if expand:
        while isinstance(p, PRef):
            p = p.body
    text = pred_str(p, expand, memo)
    if isinstance(p, (PAnd, POr)) and not isinstance(p, parent):
        return f"({text})"
    if isinstance(p, PRef) and (p.shift is not None or p.scale is not None):
        return f"({text})"
    return text


def dist_str(d: SDist, memo: Memo | None = None) -> str:
    if isinstance(d, DEnvDefault):
        return "the environment's default"
    if isinstance(d, DUniform):
        return f"uniform({value_str(d.box, memo=memo)})"
    if isinstance(d, DNormal):
        return (f"normal({value_str(d.mean, memo=memo)}, {expr_str(d.std, memo)}, "
                f"trunc = {expr_str(d.trunc, memo)})")
    raise TypeError(f"not a distribution: {d!r}")


def spec_str(s: SSpec) -> str:
    if isinstance(s, SAchieve):
        return f"achieve {_atomic(pred_str(s.pred), s.pred)}"
    if isinstance(s, SEnsuring):
        inner = spec_str(s.spec)
        if isinstance(s.spec, (SSeq, SChoice)):
            inner = f"({inner})"
        return f"{inner} ensuring {_atomic(pred_str(s.pred), s.pred)}"
    if isinstance(s, SSeq):
        return "; ".join(f"({spec_str(p)})" if isinstance(p, (SChoice, SEnsuring))
                         else spec_str(p) for p in s.parts)
    if isinstance(s, SChoice):  # a sequence inside a choice is parenthesised too (clearer)
        return " or ".join(f"({spec_str(p)})" if isinstance(p, (SEnsuring, SSeq))
                           else spec_str(p) for p in s.parts)
    raise TypeError(f"not a spec: {s!r}")


def _atomic(text: str, p: SPred) -> str:
    if isinstance(p, (PAnd, POr)) or (isinstance(p, PRef) and (p.shift or p.scale)):
        return f"({text})"
    return text
