"""Expressions in the instance index ``i``: exact where possible, printable, JSON-able.

Every instance-dependent number of the IR (a predicate argument, an
environment parameter, the initial distribution) is an :data:`Expr`:

* :class:`Const` (an ``int``, an exact ``fractions.Fraction`` or a ``float``),
  :class:`Var` (``i``, or a family/rule variable inside a step function),
* :class:`Sum` (``const + sum coeff * basis``, the canonical linear form),
  :class:`Mul`, :class:`Div`, :class:`Pow` (``1.1^i``), :class:`Func`
  (``sqrt sin cos abs``),
* :class:`Iterate`: the ``count``-fold iteration of an update rule's step
  function from an initial value, with the rule's closed form when the step is
  affine (``x -> a*x + b`` gives ``a^n x0 + b (a^n - 1) / (a - 1)``, or
  ``x0 + b n`` for ``a = 1``) and ``closed = None`` otherwise.

Build expressions with the smart constructors (:func:`add`, :func:`mul`,
:func:`div`, :func:`power`, ...): they fold constants and keep sums in the
canonical form, so ``5 + 0.5*i`` prints as written.  Decimal literals are
read exactly (``0.4`` is ``2/5``), so closed forms and i-fold iteration agree
exactly unless a math function, ``pi`` or a huge power forces a float.

Evaluation (:func:`evaluate`) takes ``mode="closed"`` (closed forms; the
cost does not depend on ``i``), ``mode="real"`` (closed forms at a real-valued count:
an instance between integer ones; an Iterate without a closed form has no value
there) or ``mode="iterate"`` (every :class:`Iterate`
runs its step ``i`` times: the law the closed forms are tested against; cost
linear in ``i``).  A non-affine rule has no closed form and is always
iterated: evaluating it at instance ``i`` costs ``i`` evaluations of its step
(about a microsecond each for the benchmarks' rules).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Callable, Iterator, Mapping, Union

from .. import catalog
from ..diagnostics import NO_SPAN, Span

__all__ = [
    "Number", "Expr", "Const", "Var", "Sum", "Mul", "Div", "Pow", "Func", "Iterate", "RuleRef",
    "SymbolicError", "INSTANCE", "COUNT", "const", "num", "add", "sub", "mul", "div", "neg",
    "power", "func", "scale", "exact", "ZERO", "ONE", "substitute", "evaluate", "closed_view", "is_constant", "constant_value",
    "free_vars", "depends_on_instance", "as_affine", "affine_closed_form", "make_iterate",
    "format_number", "to_str", "expr_to_json", "expr_from_json", "iterates", "MATH",
]

Number = Union[int, Fraction, float]

#: The instance index (the name ``i`` of the language).
INSTANCE = catalog.INSTANCE_NAME
#: The iteration count inside a closed form (not a valid identifier: cannot clash).
COUNT = "@n"

#: Exact rationals are kept up to this many bits of numerator and denominator;
#: beyond it a value becomes a float (so iterated products cannot grow without bound).
_MAX_EXACT_BITS = 4096


class SymbolicError(ArithmeticError):
    """An expression that cannot be evaluated (division by zero, overflow, sqrt(-1))."""


def num(value: Number) -> Number:
    """The canonical form of a number: an integral Fraction becomes an int."""
    kind = type(value)
    # The exact types first, by identity: ``isinstance(x, Fraction)`` asks Fraction's ABC
    # (numbers.Rational), several times the cost, and num runs for every number built.
    if kind is int:
        if value.bit_length() <= _MAX_EXACT_BITS:
            return value
    elif kind is float:
        if math.isfinite(value):
            return value
    elif (kind is Fraction and value.denominator != 1
          and value.numerator.bit_length() <= _MAX_EXACT_BITS
          and value.denominator.bit_length() <= _MAX_EXACT_BITS):
        return value
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, Fraction):
        if value.denominator == 1:
            value = value.numerator
        elif (value.numerator.bit_length() > _MAX_EXACT_BITS
              or value.denominator.bit_length() > _MAX_EXACT_BITS):
            try:
                value = float(value)
            except OverflowError:
                raise SymbolicError("value overflows") from None
            return num(value)
        else:
            return value
    if isinstance(value, int):
        if value.bit_length() > _MAX_EXACT_BITS:
            try:
                return num(float(value))
            except OverflowError:
                raise SymbolicError("value overflows") from None
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SymbolicError(f"value is not finite ({value})")
        return value
    raise TypeError(f"not a number: {value!r}")


def exact(value: float | int) -> Number:
    """A literal read exactly: ``0.4`` -> ``Fraction(2, 5)`` (via its shortest repr)."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SymbolicError(f"value is not finite ({value})")
        return num(Fraction(repr(value)))
    return num(value)


# --------------------------------------------------------------------------- nodes


class ExprNode:
    """Base of the expression nodes (immutable, hashable, compared structurally)."""

    def __str__(self) -> str:
        return to_str(self)


@dataclass(frozen=True, eq=True)
class Const(ExprNode):
    value: Number

    def __post_init__(self):
        object.__setattr__(self, "value", num(self.value))


@dataclass(frozen=True)
class Var(ExprNode):
    name: str


@dataclass(frozen=True)
class Sum(ExprNode):
    """``const + sum(coeff * basis)``; ``terms`` sorted, no zero coefficient, no constant basis."""

    const: Number
    terms: tuple[tuple["Expr", Number], ...]


@dataclass(frozen=True)
class Mul(ExprNode):
    """A product of two non-constant expressions."""

    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Div(ExprNode):
    """A quotient by a non-constant expression."""

    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Pow(ExprNode):
    base: "Expr"
    exponent: "Expr"


@dataclass(frozen=True)
class Func(ExprNode):
    """A math function of ``catalog.MATH_FUNCTIONS``."""

    name: str
    arg: "Expr"


@dataclass(frozen=True)
class RuleRef:
    """An update rule as written (``update_env length += 0.4``) and where."""

    text: str
    span: Span = field(default=NO_SPAN, compare=False)


@dataclass(frozen=True)
class Iterate(ExprNode):
    """Component ``component`` of ``step^count(init)``, ``step`` a map of ``vars``.

    ``closed`` gives, per component, the value as an expression of the
    ``vars`` (standing for the initial values) and :data:`COUNT`; ``None``
    when the step is not affine (then evaluation iterates).  ``rules`` are the
    update rules the step composes, in source order (for diagnostics).
    """

    vars: tuple[str, ...]
    step: tuple["Expr", ...]
    init: tuple["Expr", ...]
    count: "Expr"
    component: int
    closed: tuple["Expr", ...] | None
    rules: tuple[RuleRef, ...] = ()


Expr = Union[Const, Var, Sum, Mul, Div, Pow, Func, Iterate]

MATH: dict[str, Callable[[float], float]] = {
    "sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "abs": abs,
}

ZERO = Const(0)
ONE = Const(1)

# --------------------------------------------------------------------------- number arithmetic


def _div_num(a: Number, b: Number) -> Number:
    if b == 0:
        raise SymbolicError("division by zero")
    if isinstance(a, float) or isinstance(b, float):
        return num(a / b)
    return num(Fraction(a) / Fraction(b))


def _pow_num(a: Number, b: Number) -> Number:
    if isinstance(b, Fraction) and b.denominator == 1:
        b = b.numerator
    try:
        if isinstance(b, int) and not isinstance(a, float):
            if a == 0 and b < 0:
                raise SymbolicError("division by zero (0 to a negative power)")
            bits = max(abs(Fraction(a).numerator).bit_length(),
                       Fraction(a).denominator.bit_length(), 1)
            if bits * abs(b) <= _MAX_EXACT_BITS:
                return num(Fraction(a) ** b)
            return num(float(a) ** b)
        result = float(a) ** float(b)
    except OverflowError:
        raise SymbolicError(f"{format_number(a)}^{format_number(b)} overflows") from None
    except ZeroDivisionError:
        raise SymbolicError("division by zero (0 to a negative power)") from None
    if isinstance(result, complex):
        raise SymbolicError(f"{format_number(a)}^{format_number(b)} is not a real number")
    return num(result)


def _func_num(name: str, a: Number) -> Number:
    if name == "abs":
        return num(abs(a))
    try:
        return num(MATH[name](float(a)))
    except (ValueError, OverflowError):
        raise SymbolicError(f"{name}({format_number(a)}) is not defined") from None


# --------------------------------------------------------------------------- smart constructors


def const(value: Number) -> Const:
    return Const(value)


def _sort_key(e: Expr) -> tuple:
    if isinstance(e, Var):
        return (0 if e.name == INSTANCE else 1, e.name)
    return (2, to_str(e))


def _linear(e: Expr) -> tuple[Number, dict]:
    if isinstance(e, Const):
        return e.value, {}
    if isinstance(e, Sum):
        return e.const, dict(e.terms)
    return 0, {e: 1}


def _make_sum(c: Number, terms: dict) -> Expr:
    items = sorted(((b, num(k)) for b, k in terms.items() if k != 0),
                   key=lambda bk: _sort_key(bk[0]))
    c = num(c)
    if not items:
        return Const(c)
    if c == 0 and len(items) == 1 and items[0][1] == 1:
        return items[0][0]
    return Sum(c, tuple(items))


def add(a: Expr, b: Expr) -> Expr:
    ca, ta = _linear(a)
    cb, tb = _linear(b)
    for basis, k in tb.items():
        ta[basis] = num(ta.get(basis, 0) + k)
    return _make_sum(num(ca + cb), ta)


def scale(e: Expr, k: Number) -> Expr:
    """``k * e`` for a number ``k``."""
    k = num(k)
    if k == 0:
        return ZERO
    if k == 1:
        return e
    c, terms = _linear(e)
    return _make_sum(num(c * k), {b: num(v * k) for b, v in terms.items()})


def neg(a: Expr) -> Expr:
    return scale(a, -1)


def sub(a: Expr, b: Expr) -> Expr:
    return add(a, neg(b))


def mul(a: Expr, b: Expr) -> Expr:
    if isinstance(a, Const):
        return scale(b, a.value)
    if isinstance(b, Const):
        return scale(a, b.value)
    if (isinstance(a, Pow) and isinstance(b, Pow) and a.exponent == b.exponent
            and isinstance(a.base, Const) and isinstance(b.base, Const)):
        return power(Const(num(a.base.value * b.base.value)), a.exponent)
    # pull numeric coefficients of single-term sums out: (2*x)*(y) -> 2*(x*y)
    ka, ba = _single_term(a)
    kb, bb = _single_term(b)
    if ka != 1 or kb != 1:
        return scale(mul(ba, bb), num(ka * kb))
    return Mul(a, b)


def _single_term(e: Expr) -> tuple[Number, Expr]:
    if isinstance(e, Sum) and e.const == 0 and len(e.terms) == 1:
        basis, k = e.terms[0]
        return k, basis
    return 1, e


def div(a: Expr, b: Expr) -> Expr:
    if isinstance(b, Const):
        return scale(a, _div_num(1, b.value))
    if a == b:
        return ONE
    return Div(a, b)


def power(a: Expr, b: Expr) -> Expr:
    if isinstance(a, Const) and isinstance(b, Const):
        return Const(_pow_num(a.value, b.value))
    if isinstance(b, Const):
        if b.value == 0:
            return ONE
        if b.value == 1:
            return a
    if isinstance(a, Const) and a.value == 1:
        return ONE
    return Pow(a, b)


def func(name: str, a: Expr) -> Expr:
    if name not in MATH:
        raise KeyError(name)
    if isinstance(a, Const):
        return Const(_func_num(name, a.value))
    return Func(name, a)


# --------------------------------------------------------------------------- queries


def children(e: Expr) -> Iterator[Expr]:
    if isinstance(e, Sum):
        for basis, _ in e.terms:
            yield basis
    elif isinstance(e, (Mul, Div)):
        yield e.left
        yield e.right
    elif isinstance(e, Pow):
        yield e.base
        yield e.exponent
    elif isinstance(e, Func):
        yield e.arg
    elif isinstance(e, Iterate):
        yield from e.init
        yield e.count


def free_vars(e: Expr) -> frozenset[str]:
    """Variables the value depends on (an Iterate's step and closed form are closed terms)."""
    if isinstance(e, Var):
        return frozenset((e.name,))
    out: frozenset[str] = frozenset()
    for c in children(e):
        out |= free_vars(c)
    return out


def is_constant(e: Expr) -> bool:
    return isinstance(e, Const)


def constant_value(e: Expr) -> Number | None:
    return e.value if isinstance(e, Const) else None


def depends_on_instance(e: Expr) -> bool:
    return INSTANCE in free_vars(e)


def iterates(e: Expr) -> Iterator[Iterate]:
    """Every Iterate node of ``e`` (outermost first, including those inside inits)."""
    if isinstance(e, Iterate):
        yield e
    for c in children(e):
        yield from iterates(c)


def substitute(e: Expr, env: Mapping[str, Expr]) -> Expr:
    """``e`` with the variables of ``env`` replaced (rebuilt with the smart constructors)."""
    if isinstance(e, Const):
        return e
    if isinstance(e, Var):
        return env.get(e.name, e)
    if isinstance(e, Sum):
        out: Expr = Const(e.const)
        for basis, k in e.terms:
            out = add(out, scale(substitute(basis, env), k))
        return out
    if isinstance(e, Mul):
        return mul(substitute(e.left, env), substitute(e.right, env))
    if isinstance(e, Div):
        return div(substitute(e.left, env), substitute(e.right, env))
    if isinstance(e, Pow):
        return power(substitute(e.base, env), substitute(e.exponent, env))
    if isinstance(e, Func):
        return func(e.name, substitute(e.arg, env))
    if isinstance(e, Iterate):
        return make_iterate(e.vars, e.step, tuple(substitute(x, env) for x in e.init),
                            substitute(e.count, env), e.component, e.closed, e.rules)
    raise TypeError(f"not an expression: {e!r}")


def closed_view(e: Expr, memo: dict | None = None) -> Expr:
    """``e`` with every Iterate that has a closed form replaced by it (for display).

    ``memo`` (a dict shared by calls over one IR): the view of each Iterate object is
    derived once, keyed ``(id, "closed")`` (the object kept beside it, so its id stays its
    own); an IR shares its Iterate nodes between the places a rule applies.
    """
    if isinstance(e, Iterate):
        return identity_memo(memo, (id(e), "closed"), e, lambda: _closed_iterate(e, memo))
    if isinstance(e, (Const, Var)):
        return e
    if isinstance(e, Sum):
        out: Expr = Const(e.const)
        for basis, k in e.terms:
            out = add(out, scale(closed_view(basis, memo), k))
        return out
    if isinstance(e, Mul):
        return mul(closed_view(e.left, memo), closed_view(e.right, memo))
    if isinstance(e, Div):
        return div(closed_view(e.left, memo), closed_view(e.right, memo))
    if isinstance(e, Pow):
        return power(closed_view(e.base, memo), closed_view(e.exponent, memo))
    if isinstance(e, Func):
        return func(e.name, closed_view(e.arg, memo))
    raise TypeError(f"not an expression: {e!r}")


def _closed_iterate(e: Iterate, memo: dict | None) -> Expr:
    init = tuple(closed_view(x, memo) for x in e.init)
    count = closed_view(e.count, memo)
    if e.closed is None:
        return make_iterate(e.vars, e.step, init, count, e.component, None, e.rules)
    env = dict(zip(e.vars, init))
    env[COUNT] = count
    return substitute(e.closed[e.component], env)


def as_affine(e: Expr, var: str) -> tuple[Number, Number] | None:
    """``(a, b)`` with ``e == a*var + b`` for numbers a, b; None when e is not of that form."""
    if isinstance(e, Const):
        return 0, e.value
    if e == Var(var):
        return 1, 0
    if isinstance(e, Sum):
        a: Number = 0
        for basis, k in e.terms:
            if basis != Var(var):
                return None
            a = k
        return a, e.const
    return None


def affine_closed_form(a: Number, b: Number, x0: Expr, n: Expr) -> Expr:
    """The n-fold iteration of ``x -> a*x + b`` from ``x0``, in closed form."""
    if a == 1:
        return add(x0, mul(Const(b), n))
    if a == 0:
        # x_n = b for n >= 1 (x0 for n = 0): 0^n is 1 at n = 0 and 0 after
        return add(mul(power(Const(0), n), sub(x0, Const(b))), Const(b))
    fixed = _div_num(b, num(1 - a))  # x* = b / (1 - a)
    return add(mul(sub(x0, Const(fixed)), power(Const(a), n)), Const(fixed))


def make_iterate(vars: tuple[str, ...], step: tuple[Expr, ...], init: tuple[Expr, ...],
                 count: Expr, component: int, closed: tuple[Expr, ...] | None = None,
                 rules: tuple[RuleRef, ...] = ()) -> Expr:
    """An Iterate node, folded to a constant when everything is known (count and init constant).

    ``closed`` is derived from ``step`` when not given: per component, if the
    step of each variable is affine in that variable alone.
    """
    if closed is None:
        closed = _derive_closed(vars, step)
    node = Iterate(tuple(vars), tuple(step), tuple(init), count, component, closed, tuple(rules))
    if isinstance(count, Const) and all(isinstance(x, Const) for x in init):
        return Const(evaluate(node, {}))
    return node


def _derive_closed(vars: tuple[str, ...], step: tuple[Expr, ...]) -> tuple[Expr, ...] | None:
    out = []
    for v, s in zip(vars, step):
        aff = as_affine(s, v)
        if aff is None:
            return None
        out.append(affine_closed_form(aff[0], aff[1], Var(v), Var(COUNT)))
    return tuple(out)


# --------------------------------------------------------------------------- evaluation


def evaluate(e: Expr, env: Mapping[str, Number], mode: str = "closed",
             memo: dict | None = None) -> Number:
    """The value of ``e`` with the variables of ``env``; raises SymbolicError.

    ``memo`` (a dict shared by calls with the same ``env`` and ``mode`` only): the value of
    each Iterate object is computed once, by ``id`` (the object kept beside its value, so
    its id stays its own); an IR shares its Iterate nodes between the places a rule applies.
    """
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Var):
        try:
            return env[e.name]
        except KeyError:
            raise SymbolicError(f"no value for '{e.name}'") from None
    if isinstance(e, Sum):
        total: Number = e.const
        for basis, k in e.terms:
            total = total + k * evaluate(basis, env, mode, memo)
        return _finite(total)
    if isinstance(e, Mul):
        return _finite(evaluate(e.left, env, mode, memo) * evaluate(e.right, env, mode, memo))
    if isinstance(e, Div):
        return _div_num(evaluate(e.left, env, mode, memo), evaluate(e.right, env, mode, memo))
    if isinstance(e, Pow):
        return _pow_num(evaluate(e.base, env, mode, memo),
                        evaluate(e.exponent, env, mode, memo))
    if isinstance(e, Func):
        return _func_num(e.name, evaluate(e.arg, env, mode, memo))
    if isinstance(e, Iterate):
        return identity_memo(memo, id(e), e, lambda: _evaluate_iterate(e, env, mode, memo))
    raise TypeError(f"not an expression: {e!r}")


def identity_memo(memo: dict | None, key, obj, compute):
    """``compute()`` once per ``memo`` for the object ``obj``, kept under ``key`` beside
    ``obj`` itself (so an id that a later object reuses never matches); without a memo,
    computed. The printers, the serialiser and the evaluator share an IR's nodes this way."""
    if memo is None:
        return compute()
    hit = memo.get(key)
    if hit is not None and hit[0] is obj:
        return hit[1]
    value = compute()
    memo[key] = (obj, value)
    return value


def _finite(x: Number) -> Number:
    try:
        return num(x)
    except OverflowError:
        raise SymbolicError("value overflows") from None


def _evaluate_iterate(e: Iterate, env: Mapping[str, Number], mode: str,
                      memo: dict | None) -> Number:
    # ``memo`` is for ``env``: the count and init only (the step and the closed form are
    # evaluated in their own environments, without it)
    count = evaluate(e.count, env, mode, memo)
    if mode == "real" and count != int(count):
        # A real-valued count (an instance between two integer ones): only a closed form,
        # a function of the count, has a value there.
        if e.closed is None or count < 0:
            raise SymbolicError(f"no closed form to evaluate {count} iterations at")
        init = tuple(evaluate(x, env, mode, memo) for x in e.init)
        local = dict(zip(e.vars, init))
        local[COUNT] = count
        return evaluate(e.closed[e.component], local, mode)
    if count != int(count) or count < 0:
        raise SymbolicError(f"iteration count must be an integer >= 0, got {count}")
    count = int(count)
    init = tuple(evaluate(x, env, mode, memo) for x in e.init)
    if mode in ("closed", "real") and e.closed is not None:
        local = dict(zip(e.vars, init))
        local[COUNT] = count
        return evaluate(e.closed[e.component], local, mode)
    state = init
    for _ in range(count):
        local = dict(zip(e.vars, state))
        state = tuple(evaluate(s, local, mode) for s in e.step)
    return state[e.component]


# --------------------------------------------------------------------------- printing


def format_number(v: Number) -> str:
    """``5``, ``0.5``, ``-2.25``, ``1/3`` (a Fraction with a finite decimal prints as one)."""
    if isinstance(v, int):
        return str(v)
    if isinstance(v, Fraction):
        d = v.denominator
        while d % 2 == 0:
            d //= 2
        while d % 5 == 0:
            d //= 5
        if d == 1 and v.denominator <= 10 ** 12:
            text = repr(float(v))
            if Fraction(text) == v:
                return text
        return f"{v.numerator}/{v.denominator}"
    if v == int(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


# precedence: 1 sum, 2 product, 3 unary minus, 4 power, 5 atom
def _prec(e: Expr) -> int:
    if isinstance(e, Sum):
        return 1 if (e.const != 0 or len(e.terms) > 1) else 2
    if isinstance(e, (Mul, Div)):
        return 2
    if isinstance(e, Const):
        return 3 if (e.value < 0 or isinstance(e.value, Fraction)
                     and "/" in format_number(e.value)) else 5
    if isinstance(e, Pow):
        return 4
    return 5


def _paren(e: Expr, at_least: int) -> str:
    text = to_str(e)
    return f"({text})" if _prec(e) < at_least else text


def _term(basis: Expr, k: Number) -> tuple[str, str]:
    """Sign and text of ``k * basis`` as a sum term."""
    sign = "-" if k < 0 else "+"
    k = -k if k < 0 else k
    body = _paren(basis, 2)
    if k == 1:
        return sign, body
    return sign, f"{format_number(k)}*{body}"


def to_str(e: Expr) -> str:
    """Readable text: ``5 + 0.5*i``, ``7 - i``, ``2*1.1^i``."""
    if isinstance(e, Const):
        return format_number(e.value)
    if isinstance(e, Var):
        return e.name if e.name != COUNT else "n"
    if isinstance(e, Sum):
        parts: list[str] = []
        if e.const != 0:
            parts.append(format_number(e.const))
        for basis, k in e.terms:
            sign, text = _term(basis, k)
            if not parts:
                parts.append(text if sign == "+" else f"-{text}")
            else:
                parts.append(f"{sign} {text}")
        return " ".join(parts)
    if isinstance(e, Mul):
        return f"{_paren(e.left, 2)}*{_paren(e.right, 3)}"
    if isinstance(e, Div):
        return f"{_paren(e.left, 2)}/{_paren(e.right, 3)}"
    if isinstance(e, Pow):
        return f"{_paren(e.base, 5)}^{_paren(e.exponent, 5)}"
    if isinstance(e, Func):
        return f"{e.name}({to_str(e.arg)})"
    if isinstance(e, Iterate):
        step = ", ".join(to_str(s) for s in e.step)
        names = ", ".join(e.vars)
        init = ", ".join(to_str(x) for x in e.init)
        if len(e.vars) > 1:
            names, step, init = f"({names})", f"({step})", f"({init})"
        comp = f"[{e.component}]" if len(e.vars) > 1 else ""
        return f"iterate({names} -> {step}; {init}; {to_str(e.count)} times){comp}"
    raise TypeError(f"not an expression: {e!r}")


# --------------------------------------------------------------------------- JSON


def number_to_json(v: Number):
    if isinstance(v, Fraction):
        return f"{v.numerator}/{v.denominator}"
    return v


def number_from_json(v) -> Number:
    if isinstance(v, str):
        p, _, q = v.partition("/")
        return num(Fraction(int(p), int(q)))
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"not a number: {v!r}")
    return num(v)


def expr_to_json(e: Expr):
    """A JSON value for ``e`` (see docs/ir.md, "Expressions")."""
    if isinstance(e, Const):
        return {"const": number_to_json(e.value)}
    if isinstance(e, Var):
        return {"var": e.name}
    if isinstance(e, Sum):
        return {"sum": {"const": number_to_json(e.const),
                        "terms": [[expr_to_json(b), number_to_json(k)] for b, k in e.terms]}}
    if isinstance(e, Mul):
        return {"mul": [expr_to_json(e.left), expr_to_json(e.right)]}
    if isinstance(e, Div):
        return {"div": [expr_to_json(e.left), expr_to_json(e.right)]}
    if isinstance(e, Pow):
        return {"pow": [expr_to_json(e.base), expr_to_json(e.exponent)]}
    if isinstance(e, Func):
        return {"func": {"name": e.name, "arg": expr_to_json(e.arg)}}
    if isinstance(e, Iterate):
        return {"iterate": {
            "vars": list(e.vars),
            "step": [expr_to_json(s) for s in e.step],
            "init": [expr_to_json(x) for x in e.init],
            "count": expr_to_json(e.count),
            "component": e.component,
            "closed": None if e.closed is None else [expr_to_json(c) for c in e.closed],
            "rules": [r.text for r in e.rules],
        }}
    raise TypeError(f"not an expression: {e!r}")


def expr_from_json(data, rule_spans: Mapping[str, Span] | None = None) -> Expr:
    """The inverse of :func:`expr_to_json` (nodes rebuilt as stored, not re-simplified)."""
    if not isinstance(data, dict) or len(data) != 1:
        raise ValueError(f"not an expression: {data!r}")
    (tag, body), = data.items()
    if tag == "const":
        return Const(number_from_json(body))
    if tag == "var":
        return Var(str(body))
    if tag == "sum":
        return Sum(number_from_json(body["const"]),
                   tuple((expr_from_json(b, rule_spans), number_from_json(k))
                         for b, k in body["terms"]))
    if tag in ("mul", "div", "pow"):
        left, right = body
        cls = {"mul": Mul, "div": Div, "pow": Pow}[tag]
        return cls(expr_from_json(left, rule_spans), expr_from_json(right, rule_spans))
    if tag == "func":
        return Func(str(body["name"]), expr_from_json(body["arg"], rule_spans))
    if tag == "iterate":
        spans = rule_spans or {}
        closed = body["closed"]
        return Iterate(
            tuple(body["vars"]),
            tuple(expr_from_json(s, rule_spans) for s in body["step"]),
            tuple(expr_from_json(x, rule_spans) for x in body["init"]),
            expr_from_json(body["count"], rule_spans),
            int(body["component"]),
            None if closed is None else tuple(expr_from_json(c, rule_spans) for c in closed),
            tuple(RuleRef(t, spans.get(t, NO_SPAN)) for t in body["rules"]))
    raise ValueError(f"unknown expression tag {tag!r}")
