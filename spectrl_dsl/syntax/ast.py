"""The typed AST of a .spec file: frozen dataclasses, each with its source span.

The span is excluded from equality, so two trees compare structurally
(``parse(format(ast)) == ast``) while every diagnostic can still point at the
source.  Names of the classes follow the grammar's rule aliases
(``grammar/spectrl.lark``) in CamelCase.

Three families of nodes:

* expressions (``Expr``): numbers, strings, names, family references
  ``source[j - 1]``, calls ``box((0, 0), (1, 1))``, tuples, arithmetic and the
  predicate connectives ``and`` / ``or``.  Kinds (number, vector, region,
  predicate, distribution) are given by the checker, not the grammar;
* specifications (``Spec``): SPECTRL's ``achieve``, ``ensuring``, ``;``, ``or``
  (and ``always``, sugar for ``achieve true ensuring b``), the repetition forms
  and references to named specs;
* declarations (``Decl``): ``env``, ``const``, ``region``, ``pred``, ``spec``,
  ``task`` (with its items), ``train``, ``test`` and ``learn``.

Chains of one binary operator (``a; b; c``, ``p or q or r``) nest to the left;
``chain(node, cls)`` lists their operands, and ``Node.walk`` visits a tree, in a
loop, at any depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Iterator, Union

from ..diagnostics import NO_SPAN, Span


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False, kw_only=True)


#: The fields of each node class but ``span``, in field order (filled by ``Node.children``).
_CHILD_FIELDS: dict[type, tuple[str, ...]] = {}


class Node:
    """Base of every AST node (mixin: the dataclasses below define the fields)."""

    span: Span

    def children(self) -> Iterator["Node"]:
        """The direct child nodes, in field order."""
        names = _CHILD_FIELDS.get(type(self))
        if names is None:  # once per class: ``fields()`` costs more than the walk itself
            names = tuple(f.name for f in fields(self)  # type: ignore[arg-type]
                          if f.name != "span")
            _CHILD_FIELDS[type(self)] = names
        for name in names:
            value = getattr(self, name)
            if isinstance(value, Node):
                yield value
            elif isinstance(value, tuple):
                for item in value:
                    if isinstance(item, Node):
                        yield item

    def walk(self) -> Iterator["Node"]:
        """This node and all its descendants, pre-order (in a loop: any depth)."""
        stack: list[Node] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(list(node.children())))

    def with_span(self, span: Span):
        return replace(self, span=span)


def chain(node: Node, cls: type) -> list:
    """The operands of a chain of ``cls`` nodes (``a; b; c``, ``p or q or r``), left to right,
    however it is nested, without recursion."""
    out, stack = [], [node]
    while stack:
        n = stack.pop()
        if isinstance(n, cls):
            stack.append(n.right)
            stack.append(n.left)
        else:
            out.append(n)
    return out


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True)
class Number(Node):
    """A numeric literal; ``value`` is an int when written without a point or exponent."""

    value: int | float
    span: Span = _span()


@dataclass(frozen=True)
class String(Node):
    """A double-quoted string (gymnasium ids)."""

    value: str
    span: Span = _span()


@dataclass(frozen=True)
class Name(Node):
    """A reference to a constant, region, predicate, index variable or built-in."""

    id: str
    span: Span = _span()


@dataclass(frozen=True)
class Index(Node):
    """A member of a family: ``source[h - 1]``."""

    name: str
    indices: tuple["Expr", ...]
    span: Span = _span()


@dataclass(frozen=True)
class Arg(Node):
    """A call argument, positional (``name is None``) or keyword (``eps = 0.5``)."""

    name: str | None
    value: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Call(Node):
    """A call of a built-in: ``reach((5, 0), 1)``, ``box(lo, hi)``, ``uniform(r)``."""

    func: str
    args: tuple[Arg, ...]
    span: Span = _span()


@dataclass(frozen=True)
class Tuple(Node):
    """A vector ``(x, y)``; always at least two items."""

    items: tuple["Expr", ...]
    span: Span = _span()


@dataclass(frozen=True)
class Neg(Node):
    """Unary minus of a non-literal (``-h``); ``-2`` is ``Number(-2)``."""

    operand: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class BinOp(Node):
    """Arithmetic: ``op`` is one of ``+ - * /``."""

    op: str
    left: "Expr"
    right: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class And(Node):
    """Predicate conjunction (quantitatively: min)."""

    left: "Expr"
    right: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Or(Node):
    """Predicate disjunction (quantitatively: max)."""

    left: "Expr"
    right: "Expr"
    span: Span = _span()


Expr = Union[Number, String, Name, Index, Call, Tuple, Neg, BinOp, And, Or]

# --------------------------------------------------------------------------- specifications


@dataclass(frozen=True)
class Achieve(Node):
    """``achieve b``: some state of the trace satisfies ``b``."""

    pred: Expr
    span: Span = _span()


@dataclass(frozen=True)
class Always(Node):
    """``always b``: every state of the trace satisfies ``b``.

    Sugar for SPECTRL's ``achieve true ensuring b`` (the IR builds exactly
    that); kept as a node of its own so the formatter prints it as written.
    """

    pred: Expr
    span: Span = _span()


@dataclass(frozen=True)
class Ensuring(Node):
    """``phi ensuring b``: ``phi`` holds and every state satisfies ``b``."""

    spec: "Spec"
    pred: Expr
    span: Span = _span()


@dataclass(frozen=True)
class Sequence(Node):
    """``phi1; phi2``."""

    left: "Spec"
    right: "Spec"
    span: Span = _span()


@dataclass(frozen=True)
class Choice(Node):
    """``phi1 or phi2``."""

    left: "Spec"
    right: "Spec"
    span: Span = _span()


@dataclass(frozen=True)
class RepeatCount(Node):
    """``repeat l { phi }``: ``phi; phi; ...`` (``l`` times)."""

    count: Expr
    body: "Spec"
    span: Span = _span()


@dataclass(frozen=True)
class RepeatRange(Node):
    """``repeat k in a..b { phi }``: ``phi[k := a]; ...; phi[k := b]`` (inclusive)."""

    var: str
    start: Expr
    stop: Expr
    body: "Spec"
    span: Span = _span()


@dataclass(frozen=True)
class SpecRef(Node):
    """A reference to a named spec, possibly a family member: ``level[2]``."""

    name: str
    indices: tuple[Expr, ...]
    span: Span = _span()


Spec = Union[Achieve, Always, Ensuring, Sequence, Choice, RepeatCount, RepeatRange, SpecRef]

# --------------------------------------------------------------------------- declarations


@dataclass(frozen=True)
class EnvDecl(Node):
    """``env car2d(noise = 0.05)`` or ``env gym("Pendulum-v1", g = 9.81)``."""

    name: str
    args: tuple[Arg, ...]
    span: Span = _span()


@dataclass(frozen=True)
class ConstDef(Node):
    """``const c = 0.5``."""

    name: str
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class RegionDef(Node):
    """``region obs = box((4, 4), (6, 6))``; ``params`` makes it a family."""

    name: str
    params: tuple[str, ...]
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class PredDef(Node):
    """``pred source[j] = inside(box((12, 2*j), (14, 2*j + 2)))``."""

    name: str
    params: tuple[str, ...]
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class SpecDef(Node):
    """``spec leg[k] = achieve g[k]; achieve goal[k]``: a named (family of) spec(s)."""

    name: str
    params: tuple[str, ...]
    body: Spec
    span: Span = _span()


# ---- task items


@dataclass(frozen=True)
class InitItem(Node):
    """``init uniform(box(...))`` / ``init normal((0, 0), 0.3)``."""

    dist: Expr
    span: Span = _span()


@dataclass(frozen=True)
class SpecItem(Node):
    """``spec <spec>``: the base task's specification."""

    spec: Spec
    span: Span = _span()


@dataclass(frozen=True)
class PredRewrite(Node):
    """``update_pred source[j] -> source[j - 1]``: rewrite a family member."""

    name: str
    params: tuple[str, ...]
    result: Expr
    span: Span = _span()


@dataclass(frozen=True)
class PredTransform(Node):
    """``update_pred goal shift (0.5, 0)`` / ``update_pred goal scale 1.1``.

    ``shift`` moves the predicate's geometry (points, box corners, target
    angles) by a vector or number; ``scale`` resizes its extent (radius,
    tolerance, box half-widths) by a factor, about its centre.
    """

    name: str
    op: str  # "shift" | "scale"
    amount: Expr
    span: Span = _span()


@dataclass(frozen=True)
class InitTransform(Node):
    """``update_init shift (0.5, 0)`` / ``update_init scale 1.1``: move or spread eta."""

    op: str  # "shift" | "scale"
    amount: Expr
    span: Span = _span()


@dataclass(frozen=True)
class EnvUpdate(Node):
    """``update_env length += 0.4``; ``op`` is one of ``+= -= *= =``.

    With ``=`` the right-hand side may refer to the parameter itself
    (``update_env m = 2 * m - 0.1``).
    """

    param: str
    op: str
    value: Expr
    span: Span = _span()


TaskItem = Union[InitItem, SpecItem, PredRewrite, PredTransform, InitTransform, EnvUpdate]
UpdateRule = Union[PredRewrite, PredTransform, InitTransform, EnvUpdate]


@dataclass(frozen=True)
class TaskDecl(Node):
    """``task name { items }``: base task plus update rules, in source order."""

    name: str
    items: tuple[TaskItem, ...]
    span: Span = _span()

    @property
    def init(self) -> InitItem | None:
        return next((it for it in self.items if isinstance(it, InitItem)), None)

    @property
    def spec(self) -> Spec | None:
        item = next((it for it in self.items if isinstance(it, SpecItem)), None)
        return item.spec if item else None

    @property
    def updates(self) -> tuple[UpdateRule, ...]:
        return tuple(it for it in self.items
                     if isinstance(it, (PredRewrite, PredTransform, InitTransform, EnvUpdate)))


# ---- learning setup


@dataclass(frozen=True)
class InstanceRange(Node):
    """``a..b`` (inclusive), ``a..`` (open: ``stop is None``) or a single index (``a``)."""

    start: Expr
    stop: Expr | None
    open: bool = False
    span: Span = _span()


@dataclass(frozen=True)
class TrainDecl(Node):
    """``train 0..3`` / ``train 0, 2, 4..6``: the training instances."""

    ranges: tuple[InstanceRange, ...]
    span: Span = _span()


@dataclass(frozen=True)
class TestDecl(Node):
    """``test 4..7`` or ``test 6..`` (open: until five consecutive failures)."""

    ranges: tuple[InstanceRange, ...]
    span: Span = _span()

    __test__ = False  # not a pytest class


@dataclass(frozen=True)
class Setting(Node):
    """``directions = 30`` inside ``learn { ... }``."""

    key: str
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class LearnDecl(Node):
    """``learn { degree = 1  directions = 30 ... }``: hyperparameters, all optional."""

    settings: tuple[Setting, ...]
    span: Span = _span()


Decl = Union[EnvDecl, ConstDef, RegionDef, PredDef, SpecDef, TaskDecl, TrainDecl, TestDecl,
             LearnDecl]


@dataclass(frozen=True)
class Module(Node):
    """A whole .spec file: its declarations in source order."""

    decls: tuple[Decl, ...]
    span: Span = _span()

    def find(self, kind: type) -> list:
        return [d for d in self.decls if isinstance(d, kind)]
