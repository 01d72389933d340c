"""The semantic checker: every error of a parsed module, each at its node.

One pass over the module, in this order:

1. collect the top-level definitions (``const``, ``region``, ``pred``, ``spec``):
   duplicates (E105) and redefined built-ins (E108);
2. choose the environment (E501-E503);
3. order the definitions by their references; cycles are errors (E106);
4. check each definition's body, dependencies first, giving it a kind and,
   for constants, a value (names E1xx, kinds E2xx, numbers E3xx);
5. check the environment's arguments (E5xx), the task and its update rules
   (E4xx), the train/test instances (E41x) and the learning setup (E7xx).

Every expression node is visited exactly once, so an error is reported once,
at the innermost node it concerns; an expression that has an error gets the
kind ``error``, which every context accepts silently (no cascades).  Pure:
no I/O, no numpy, no torch; total on every AST the parser can produce.  The
one contact with the outside is ``gym_info``: for ``env gym("Id")`` with a
registered id (no ``module:`` part) gymnasium makes the environment once, so
that its parameters and spaces are checked here rather than at training.
Chains (``a; b; c``, ``p or q or r``) are checked in a loop, at any length.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

from .. import catalog
from ..diagnostics import Diagnostic, Span, did_you_mean
from ..gc_pause import paused
from ..syntax import ast
from . import kinds as K
from .graph import find_cycle, strongly_connected_components
from .gym_info import GymInfo, gym_id_known, gym_info
from .kinds import ERROR, NUMBER, SPEC, STRING, Kind

__all__ = ["check_module", "DEFAULT_TRAIN", "POSITION_DIM", "INSTANCE_NAME"]

#: The instance index: a name in predicate, region, init and env expressions, unless a
#: definition, a family parameter or a repeat variable of that name shadows it.
INSTANCE_NAME = "i"

#: The training instances when no ``train`` is declared (docs/design.md).
DEFAULT_TRAIN = (0, 5)
#: Positions (car, end effector) are 2-D in every built-in environment that has them.
POSITION_DIM = 2

#: Range constraints (catalog.check_constraint) of built-in function arguments.
ARG_CONSTRAINTS: dict[tuple[str, str], str] = {
    ("reach", "eps"): "positive",
    ("ball", "radius"): "positive",
    ("normal", "std"): "nonnegative",
    ("normal", "trunc"): "positive",
    ("hold_angle", "eps"): "positive",
    ("hold_angle", "steps"): "int>=1",
    ("reach_angle", "eps"): "positive",
    ("above", "dim"): "int>=0",
    ("below", "dim"): "int>=0",
}

#: What an environment quantity is called in messages.
QUANTITY_WORDS = {
    "position": "a position",
    "pole_angle": "a pole angle",
    "angle": "a pendulum angle",
    "tip_height": "a tip height",
    "obs": "an observation",
}

FUNCTIONS: dict[str, tuple[str, catalog.FunctionSignature]] = {
    **{n: ("a built-in predicate", s) for n, s in catalog.PREDICATES.items()},
    **{n: ("a built-in region constructor" if n != "center" else "a built-in function", s)
       for n, s in catalog.REGIONS.items()},
    **{n: ("a built-in distribution", s) for n, s in catalog.DISTRIBUTIONS.items()},
    **{n: ("a built-in math function", s) for n, s in catalog.MATH_FUNCTIONS.items()},
}

BUILTIN_NAMES = {**{n: "a built-in constant" for n in catalog.MATH_CONSTANTS},
                 **{n: "a built-in predicate" for n in catalog.BUILTIN_PREDICATE_NAMES}}

SORTS = {ast.ConstDef: "constant", ast.RegionDef: "region", ast.PredDef: "predicate",
         ast.SpecDef: "spec"}

#: The keyword that declares each sort of definition.
KEYWORDS = {"constant": "const", "region": "region", "predicate": "pred", "spec": "spec"}

Value = object  # float | tuple[float, ...] | ("box", lo, hi) | ("ball", c, r) | None


def check_module(module: ast.Module) -> list[Diagnostic]:
    """Every semantic error (and warning) of a parsed module, in no particular order
    (the cyclic garbage collector paused meanwhile: ``gc_pause``)."""
    with paused():
        return _Checker(module).run()


# --------------------------------------------------------------------------- helpers


_PARAM_NAMES: dict[int, tuple] = {}


def _param_names(sig: catalog.FunctionSignature) -> list[str]:
    """``[p[0] for p in sig.params]``, computed once per signature object."""
    cached = _PARAM_NAMES.get(id(sig))
    if cached is None or cached[0] is not sig:
        cached = _PARAM_NAMES[id(sig)] = (sig, [p[0] for p in sig.params])
    return cached[1]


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

# --------------------------------------------------------------------------- the checker


@dataclass
class _Checker:
    module: ast.Module
    diags: list[Diagnostic] = field(default_factory=list)
    defs: dict[str, DefInfo] = field(default_factory=dict)
    env: EnvInfo | None = None
    #: Where the instance index may not be used (a phrase for E109), None where it may.
    no_instance: str | None = "here"
    #: Environment parameters whose value on the env line uses the instance index.
    varying_env: set = field(default_factory=set)

    # ---- the instance index
    @contextmanager
    def instance_rule(self, where: str | None):
        """Within the block, the instance index may be used (``where`` None) or not (E109)."""
        old, self.no_instance = self.no_instance, where
        try:
            yield
        finally:
            self.no_instance = old

    def uses_instance(self, node: ast.Node, scope: Scope) -> bool:
        """Whether ``node`` mentions the instance index (not shadowed by a definition)."""
        if INSTANCE_NAME in self.defs or INSTANCE_NAME in scope:
            return False
        return any(isinstance(n, ast.Name) and n.id == INSTANCE_NAME for n in node.walk())

    # ---- reporting
    def error(self, code: str, message: str, span: Span, help: str | None = None,
              notes: tuple[str, ...] = ()) -> None:
        self.diags.append(Diagnostic(code, message, span, help, notes=notes))

    def scale_factor(self, amount, span: Span) -> bool:
        """Report a `scale` amount that is not a number > 0; True when it is fine."""
        if amount.kind.tag != "number":
            self.error("E201", f"a scale factor must be a number, found "
                       f"{K.describe(amount.kind)}", span)
            return False
        if isinstance(amount.value, float) and not amount.value > 0:
            self.error("E304", f"a scale factor must be > 0, found {fmt(amount.value)}", span)
            return False
        return True

    def run(self) -> list[Diagnostic]:
        duplicates = self.collect_defs()
        self.choose_env()
        for name in self.ordered_defs():
            self.check_def(self.defs[name])
        for info in duplicates:  # not in scope, but their bodies may have errors too
            self.check_def(info, store=False)
        self.check_env_args()
        self.check_tasks()
        self.check_instances()
        self.check_learn()
        return self.diags

    # ---- 1. definitions
    def collect_defs(self) -> list[DefInfo]:
        duplicates = []
        sorts, builtins, functions = SORTS, BUILTIN_NAMES, FUNCTIONS
        for decl in self.module.decls:
            sort = sorts.get(type(decl))
            if sort is None:
                continue
            info = DefInfo(decl, sort)
            name = decl.name
            builtin = builtins.get(name) or (
                functions[name][0] if name in functions else None)
            if builtin:
                self.error("E108", f"'{decl.name}' is {builtin}; it cannot be redefined",
                           decl.span, help="choose another name")
                duplicates.append(info)
            elif decl.name in self.defs:
                first = self.defs[decl.name]
                self.error("E105", f"'{decl.name}' is defined twice", decl.span,
                           notes=(f"first defined at {first.decl.span} as {first.describe()}",),
                           help="rename one of the definitions")
                duplicates.append(info)
            else:
                self.defs[decl.name] = info
        return duplicates

    def references(self, node: ast.Node, bound: frozenset[str]) -> list[str]:
        """Top-level definitions that ``node`` refers to (iteratively, in source order)."""
        out: list[str] = []
        defs = self.defs
        # Two parallel stacks, the nodes to visit and the names bound at each (a scope is
        # shared by all the children pushed with it: no pair built per node).
        work: list[ast.Node] = [node]
        scopes: list[frozenset[str]] = [bound]
        while work:
            current = work.pop()
            names = scopes.pop()
            if isinstance(current, ast.Name):
                ref = current.id
            elif isinstance(current, (ast.Index, ast.SpecRef)):
                ref = current.name
            else:
                ref = None
            if ref is not None and ref not in names and ref in defs:
                out.append(ref)
            if isinstance(current, ast.RepeatRange):
                work += (current.body, current.stop, current.start)
                scopes += (names | {current.var}, names, names)
                continue
            children = list(current.children())
            if children:
                children.reverse()
                work += children
                scopes += [names] * len(children)
        return out

    def ordered_defs(self) -> list[str]:
        """Definitions in checking order (dependencies first); cycles reported, kind error."""
        names = list(self.defs)
        edges: dict[str, list[str]] = {}
        for name, info in self.defs.items():
            body = info.decl.body if isinstance(info.decl, ast.SpecDef) else info.decl.value
            refs = self.references(body, frozenset(info.params))
            edges[name] = list(dict.fromkeys(refs))
        order: list[str] = []
        for component in strongly_connected_components(names, edges):
            cyclic = len(component) > 1 or component[0] in edges[component[0]]
            if cyclic:
                members = sorted(component, key=lambda n: self.defs[n].decl.span)
                first = members[0]
                cycle = find_cycle(first, members, edges)
                if len(cycle) == 2:
                    message = f"'{first}' is defined in terms of itself"
                else:
                    message = "cyclic definition: " + " -> ".join(f"'{n}'" for n in cycle)
                self.error("E106", message, self.defs[first].decl.span,
                           help="a definition may use definitions written after it, "
                                "but not itself, directly or through others")
                for member in component:
                    self.defs[member].kind = ERROR
            order.extend(sorted(component, key=lambda n: self.defs[n].decl.span))
        return order

    def bind_params(self, params: tuple[str, ...], span: Span, scope: Scope,
                    what: str = "index variable") -> Scope:
        """A new scope with ``params`` bound; each must be distinct and fresh (E107)."""
        inner = dict(scope)
        seen: set[str] = set()
        for param in params:
            if param in seen:
                self.error("E107", f"parameter '{param}' is listed twice", span)
                continue
            seen.add(param)
            clash = self.describe_name(param, scope)
            if clash is not None:
                self.error("E107", f"{what} '{param}' shadows {clash}", span,
                           help="choose a name that is not already in use")
            inner[param] = Local(what)
        return inner

    def describe_name(self, name: str, scope: Scope) -> str | None:
        """What ``name`` already is (for shadowing messages), or None."""
        if name in scope:
            return f"the {scope[name].what} '{name}'"
        if name in self.defs:
            return f"the {self.defs[name].sort} '{name}'"
        if name in BUILTIN_NAMES:
            return f"the built-in '{name}'"
        return None

    def check_def(self, info: DefInfo, store: bool = True) -> None:
        decl = info.decl
        scope = self.bind_params(info.params, decl.span, {}) if info.params else {}
        # self.instance_rule(...), inlined: this runs once per definition
        old, self.no_instance = (self.no_instance,
                                 "a constant" if isinstance(decl, ast.ConstDef) else None)
        try:
            self.check_def_body(info, decl, scope, store)
        finally:
            self.no_instance = old

    def check_def_body(self, info: DefInfo, decl, scope: Scope, store: bool) -> None:
        if isinstance(decl, ast.SpecDef):
            self.spec(decl.body, scope)
            result = _Result(SPEC)
        elif isinstance(decl, (ast.ConstDef, ast.RegionDef)):
            kind, what = (("const", "a constant must be a number or a vector")
                          if isinstance(decl, ast.ConstDef) else
                          ("region", "a region must be a box or a ball"))
            result = self.expr(decl.value, scope)
            if not K.accepts(kind, result.kind):
                self.error("E201", f"{what}, found {K.describe(result.kind)}", decl.value.span,
                           help=_declare_as_help(result.kind, decl.name))
                result = _ERR
        else:
            result = self.expr(decl.value, scope, role="predicate")
            self.expect_pred(result.kind, decl.value)
            if result.kind.tag != "pred":
                result = _ERR
        if store and info.kind is None:
            info.kind, info.value = result.kind, result.value

    # ---- 2. environment
    def choose_env(self) -> None:
        envs: list[ast.EnvDecl] = self.module.find(ast.EnvDecl)
        if not envs:
            self.error("E501", "the file declares no environment", Span.point(1, 1),
                       help="declare one, e.g. 'env car2d()'; built-in environments: "
                            + ", ".join(catalog.ENVIRONMENTS) + ", or gym(\"Id-v1\")")
            return
        for extra in envs[1:]:
            self.error("E502", "more than one environment is declared", extra.span,
                       notes=(f"the first is declared at {envs[0].span}",),
                       help="a file has one environment; remove this declaration")
        decl = envs[0]
        if decl.name == catalog.GYM_ENV:
            gym_id = _gym_id(decl)
            info = gym_info(gym_id) if gym_id is not None else None
            self.env = EnvInfo("gym", None, ("obs",), None, None,
                               info.obs_dim if info is not None else None, info, gym_id)
        elif decl.name in catalog.ENVIRONMENTS:
            sig = catalog.ENVIRONMENTS[decl.name]
            self.env = EnvInfo(sig.name, sig, sig.quantities, sig.init_dim,
                               POSITION_DIM if "position" in sig.quantities else None,
                               sig.obs_dim)
        else:
            self.error("E503", f"unknown environment '{decl.name}'", decl.span,
                       help=did_you_mean(decl.name, [*catalog.ENVIRONMENTS, catalog.GYM_ENV])
                       or "built-in environments: " + ", ".join(catalog.ENVIRONMENTS)
                       + "; any gymnasium environment: gym(\"Id-v1\")")

    def check_env_args(self) -> None:
        for decl in self.module.find(ast.EnvDecl):
            if decl.name == catalog.GYM_ENV:
                self.check_gym_args(decl)
                continue
            sig = catalog.ENVIRONMENTS.get(decl.name)
            seen: dict[str, ast.Arg] = {}
            for position, arg in enumerate(decl.args):
                with self.instance_rule(None):
                    result = self.expr(arg.value, {})
                if arg.name is not None and self.uses_instance(arg.value, {}):
                    self.varying_env.add(arg.name)
                if sig is None:
                    continue
                if arg.name is None:
                    hint = (f"write '{sig.params[position].name} = ...'"
                            if position < len(sig.params) else
                            "parameters: " + ", ".join(sig.param_names))
                    self.error("E507", f"{sig.name}'s parameters are given by name", arg.span,
                               help=hint)
                    continue
                param = sig.param(arg.name)
                if param is None:
                    self.error("E504", f"{sig.name} has no parameter '{arg.name}'", arg.span,
                               help=did_you_mean(arg.name, sig.param_names)
                               or "parameters: " + ", ".join(sig.param_names))
                    continue
                if arg.name in seen:
                    self.error("E510", f"parameter '{arg.name}' is given twice", arg.span,
                               notes=(f"first given at {seen[arg.name].span}",))
                    continue
                seen[arg.name] = arg
                self.check_env_value(sig, param, result, arg.value)

    def check_env_value(self, sig: catalog.EnvSignature, param: catalog.ParamSpec,
                        result: _Result, node: ast.Node) -> None:
        if not K.accepts("number", result.kind):
            self.error("E201", f"{sig.name} parameter '{param.name}' must be a number, found "
                       f"{K.describe(result.kind)}", node.span)
        elif isinstance(result.value, float):
            why = catalog.check_constraint(result.value, param.constraint)
            if why:
                self.error("E505", f"{sig.name} parameter '{param.name}' {why}, found "
                           f"{fmt(result.value)}", node.span,
                           help=f"the default is {fmt(param.default)}")

    def check_gym_args(self, decl: ast.EnvDecl) -> None:
        args = decl.args
        first = args[0] if args else None
        if first is None or first.name is not None or not isinstance(first.value, ast.String):
            self.error("E506", "'gym' needs the gymnasium id as its first argument",
                       first.span if first is not None else decl.span,
                       help="write env gym(\"Pendulum-v1\", ...)")
        info = self.env.gym if self.env is not None and self.env.gym_id == _gym_id(decl) \
            else None
        gym_id = _gym_id(decl)
        if gym_id is not None and info is None and gym_id_known(gym_id) is False:
            import gymnasium

            self.error("E511", f"gymnasium has no environment '{gym_id}'", first.value.span,
                       help=did_you_mean(gym_id, list(gymnasium.registry))
                       or "see the ids with gymnasium.pprint_registry()")
        seen: dict[str, ast.Arg] = {}
        for position, arg in enumerate(args):
            if position == 0 and arg.name is None and isinstance(arg.value, ast.String):
                continue
            with self.instance_rule(None):
                result = self.expr(arg.value, {})
            if arg.name is None:
                if position > 0:
                    self.error("E507", "gym environment parameters are given by name", arg.span,
                               help="write 'name = value' (the names are the attributes of "
                                    "the gymnasium environment)")
            elif arg.name in seen:
                self.error("E510", f"parameter '{arg.name}' is given twice", arg.span,
                           notes=(f"first given at {seen[arg.name].span}",))
            else:
                seen[arg.name] = arg
                if self.uses_instance(arg.value, {}):
                    self.varying_env.add(arg.name)
                if info is not None and info.resolve(arg.name) is None:
                    self.error("E504", f"gym(\"{gym_id}\") has no parameter '{arg.name}'",
                               arg.span, help=_gym_param_help(arg.name, info))
                elif not K.accepts("number", result.kind):
                    self.error("E201", f"gym parameter '{arg.name}' must be a number, found "
                               f"{K.describe(result.kind)}", arg.value.span)
        if info is not None and (info.obs_dim is None or info.action_dim is None):
            space = (f"observation space {info.obs_space}" if info.obs_dim is None
                     else f"action space {info.action_space}")
            self.error("E511", f"gym(\"{gym_id}\") has an unsupported {space}", decl.span,
                       help="spectrl trains on a Box observation space and a Box or Discrete "
                            "action space")

    # ---- names
    def all_names(self, scope: Scope) -> list[str]:
        return [*scope, *self.defs, *BUILTIN_NAMES, *FUNCTIONS]

    def candidates(self, scope: Scope, role: str | None) -> list[str]:
        """Names a misspelling may have meant: those that fit the role, else all in scope."""
        if role == "predicate":
            return [*(n for n, i in self.defs.items() if i.sort == "predicate"),
                    *catalog.BUILTIN_PREDICATE_NAMES, *catalog.PREDICATES]
        if role == "spec":
            return [n for n, i in self.defs.items() if i.sort in ("spec", "predicate")]
        return self.all_names(scope)

    def unknown(self, name: str, span: Span, scope: Scope, role: str | None) -> None:
        code, noun = {"predicate": ("E103", "predicate"), "spec": ("E104", "spec")}.get(
            role or "", ("E101", "name"))
        self.error(code, f"unknown {noun} '{name}'", span,
                   help=did_you_mean(name, self.candidates(scope, role)))

    # ---- expressions
    def expr(self, node: ast.Node, scope: Scope, role: str | None = None) -> _Result:
        """Kind and (when constant) value of an expression; reports its errors."""
        kind = type(node)
        if kind in _ROLE_TYPES:  # Name and Index: the role picks the message for unknowns
            return _EXPR_METHODS[kind](self, node, scope, role)
        return _EXPR_METHODS.get(kind, _Checker.expr_other)(self, node, scope)

    def expr_other(self, node: ast.Node, scope: Scope) -> _Result:  # pragma: no cover
        return _ERR

    def expr_number(self, node: ast.Number, scope: Scope) -> _Result:
        try:
            value = float(node.value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            self.error("E301", "number is out of range", node.span,
                       help="numbers must be finite, at most about 1.8e308 in magnitude")
            return _Result(NUMBER)
        return _Result(NUMBER, value)

    def expr_string(self, node: ast.String, scope: Scope) -> _Result:
        return _Result(STRING)

    def expr_name(self, node: ast.Name, scope: Scope, role: str | None = None) -> _Result:
        name = node.id
        if name in scope:
            return _Result(NUMBER)
        if name in self.defs:
            info = self.defs[name]
            if info.params:
                n = len(info.params)
                self.error("E204", f"'{name}' is {info.describe()} and needs "
                           f"{plural(n, 'index') if n > 1 else 'an index'}", node.span,
                           help=f"write '{name}[{', '.join(info.params)}]' with the "
                                f"{'indices' if n > 1 else 'index'} you mean")
                return _ERR
            if info.sort == "spec":
                return _Result(SPEC)
            return _Result(info.kind or ERROR, info.value)
        if name in catalog.MATH_CONSTANTS:
            return _Result(NUMBER, float(catalog.MATH_CONSTANTS[name]))
        if name in catalog.BUILTIN_PREDICATE_NAMES:
            return _Result(Kind("pred", None, frozenset({name}), True))
        if name in FUNCTIONS:
            self.error("E213", f"'{name}' is {FUNCTIONS[name][0]}; call it", node.span,
                       help=f"write '{name}(...)'")
            return _ERR
        if name == INSTANCE_NAME:
            if self.no_instance is None:
                return _Result(NUMBER)  # symbolic: no value known here
            self.error("E109", f"the instance index '{name}' cannot be used in "
                       f"{self.no_instance}", node.span,
                       help=INSTANCE_HELP.get(self.no_instance))
            return _ERR
        self.unknown(name, node.span, scope, role)
        return _ERR

    def index_values(self, indices: tuple, scope: Scope) -> None:
        for index in indices:
            result = self.expr(index, scope)
            if not K.accepts("number", result.kind):
                self.error("E201", f"a family index must be a number, found "
                           f"{K.describe(result.kind)}", index.span)
            elif isinstance(result.value, float) and not is_int(result.value):
                self.error("E306", f"a family index must be an integer, found "
                           f"{fmt(result.value)}", index.span)
            elif isinstance(result.value, float) and result.value < 0:
                self.error("E308", f"a family index must be >= 0, found {fmt(result.value)}",
                           index.span, help="family members are numbered from 0")

    def lookup_family(self, name: str, n: int, span: Span, scope: Scope,
                      role: str | None) -> DefInfo | None:
        """The family ``name`` indexed with ``n`` indices, or None after an error."""
        if name in self.defs:
            info = self.defs[name]
            if not info.params:
                self.error("E205", f"'{name}' is {info.describe()}, not a family; it cannot be "
                           "indexed", span,
                           help=f"write '{name}' without brackets" if info.sort == "constant"
                           else f"write '{name}' without brackets, or give its definition "
                                f"parameters: {KEYWORDS[info.sort]} {name}[j] = ...")
                return None
            if len(info.params) != n:
                self.error("E204", f"'{name}' takes {plural(len(info.params), 'index')}, "
                           f"found {n}", span,
                           help=f"write '{name}[{', '.join(info.params)}]'")
                return None
            return info
        what = None
        if name in scope:
            what = f"the {scope[name].what} '{name}'"
        elif name == INSTANCE_NAME:
            what = f"the instance index '{name}'"
        elif name in BUILTIN_NAMES:
            what = f"'{name}', {BUILTIN_NAMES[name]},"
        elif name in FUNCTIONS:
            what = f"'{name}', {FUNCTIONS[name][0]},"
        if what:
            self.error("E205", f"{what} is not a family; it cannot be indexed", span,
                       help=f"write '{name}(...)'" if name in FUNCTIONS else None)
            return None
        self.unknown(name, span, scope, role)
        return None

    def expr_index(self, node: ast.Index, scope: Scope, role: str | None = None) -> _Result:
        self.index_values(node.indices, scope)
        info = self.lookup_family(node.name, len(node.indices), node.span, scope, role)
        if info is None:
            return _ERR
        if info.sort == "spec":
            return _Result(SPEC)
        return _Result(info.kind or ERROR)

    def expr_tuple(self, node: ast.Tuple, scope: Scope) -> _Result:
        values: list[float] = []
        ok = True
        for item in node.items:
            result = self.expr(item, scope)
            if result.kind.is_error:
                ok = False
            elif result.kind.tag != "number":
                self.error("E201", f"the components of a vector must be numbers, found "
                           f"{K.describe(result.kind)}", item.span)
                ok = False
            elif isinstance(result.value, float) and values is not None:
                values.append(result.value)
            else:
                values = None  # type: ignore[assignment]
        if not ok:
            return _ERR
        return _Result(K.vector(len(node.items)), tuple(values) if values is not None else None)

    def expr_neg(self, node: ast.Neg, scope: Scope) -> _Result:
        result = self.expr(node.operand, scope)
        if result.kind.is_error:
            return _ERR
        if result.kind.tag not in ("number", "vector"):
            self.error("E211", f"cannot negate {K.describe(result.kind)}", node.span,
                       help="only numbers and vectors have a negation")
            return _ERR
        return _Result(result.kind, _neg(result.value))

    def expr_binop(self, node: ast.BinOp, scope: Scope) -> _Result:
        left = self.expr(node.left, scope)
        right = self.expr(node.right, scope)
        if left.kind.is_error or right.kind.is_error:
            return _ERR
        lt, rt = left.kind.tag, right.kind.tag
        verb = {"+": "add", "-": "subtract", "*": "multiply", "/": "divide"}[node.op]
        kind: Kind | None = None
        if lt == rt == "number":
            kind = NUMBER
        elif node.op in "+-" and lt == rt == "vector":
            if left.kind.dim != right.kind.dim:
                self.error("E212", f"cannot {verb} vectors of lengths {left.kind.dim} and "
                           f"{right.kind.dim}", node.span)
                return _ERR
            kind = left.kind
        elif node.op == "*" and {lt, rt} == {"number", "vector"}:
            kind = left.kind if lt == "vector" else right.kind
        elif node.op == "/" and lt == "vector" and rt == "number":
            kind = left.kind
        if kind is None:
            if node.op == "+":
                what = f"cannot add {K.describe(left.kind)} and {K.describe(right.kind)}"
            elif node.op == "-":
                what = f"cannot subtract {K.describe(right.kind)} from {K.describe(left.kind)}"
            elif node.op == "*":
                what = f"cannot multiply {K.describe(left.kind)} by {K.describe(right.kind)}"
            else:
                what = f"cannot divide {K.describe(left.kind)} by {K.describe(right.kind)}"
            help_text = ("combine predicates with 'and' / 'or'" if "pred" in (lt, rt) else
                         "arithmetic works on numbers and vectors (number * vector, "
                         "vector + vector)")
            self.error("E211", what, node.span, help=help_text)
            return _ERR
        value = None
        if left.value is not None and right.value is not None:
            if node.op == "/" and right.value == 0:
                self.error("E302", "division by zero", node.span)
                return _Result(kind)
            value = _arith(node.op, left.value, right.value)
            if not finite(value):
                self.error("E303", "the value of this expression is not a finite number",
                           node.span, help="it overflows: use smaller numbers")
                value = None
        return _Result(kind, value)

    def expr_logic(self, node: ast.And | ast.Or, scope: Scope) -> _Result:
        word = "and" if isinstance(node, ast.And) else "or"
        kinds = []
        for side in ast.chain(node, type(node)):  # a chain of any length, in a loop
            result = self.expr(side, scope, role="predicate")
            if not result.kind.is_error and result.kind.tag != "pred":
                self.error("E211", f"'{word}' combines predicates, found "
                           f"{K.describe(result.kind)}", side.span,
                           help=_pred_help(result.kind, side))
                result = _ERR
            kinds.append(result.kind)
        if any(k.is_error for k in kinds):
            return _ERR
        dim = next((k.dim for k in kinds if k.dim is not None), None)
        return _Result(Kind("pred", dim, frozenset().union(*(k.atoms for k in kinds)), False))

    def expr_call(self, node: ast.Call, scope: Scope) -> _Result:
        results = [self.expr(arg.value, scope) for arg in node.args]
        if node.func not in FUNCTIONS:
            what = self.describe_name(node.func, scope)
            if what is not None:
                family = node.func in self.defs and self.defs[node.func].params
                self.error("E213", f"{what} is not a function", node.span,
                           help=f"index a family with brackets: '{node.func}[...]'" if family
                           else None)
            else:
                self.error("E102", f"unknown function '{node.func}'", node.span,
                           help=did_you_mean(node.func, FUNCTIONS))
            return _ERR
        sig = FUNCTIONS[node.func][1]
        bound = self.bind_args(node, sig, results)
        if bound is None:
            return _ERR
        return _CALL_RULES.get(sig.returns, _Checker.call_math)(self, node, sig, bound)

    def bind_args(self, node: ast.Call, sig: catalog.FunctionSignature,
                  results: list[_Result]) -> dict[str, tuple[ast.Arg, _Result]] | None:
        """Arguments by parameter name, kinds and ranges checked; None after an error."""
        names = _param_names(sig)
        bound: dict[str, tuple[ast.Arg, _Result]] = {}
        ok = True
        position = 0
        keyword_seen = False
        for arg, result in zip(node.args, results):
            if arg.name is None:
                if keyword_seen:
                    self.error("E214", "a positional argument follows a keyword argument",
                               arg.span, help="give positional arguments first")
                    ok = False
                    continue
                if position >= len(names):
                    self.error("E206", f"'{sig.name}' takes at most "
                               f"{plural(len(names), 'argument')}, found {len(node.args)}",
                               arg.span, help=f"'{sig.name}' takes " + _signature(sig))
                    ok = False
                    break
                name = names[position]
                position += 1
            else:
                keyword_seen = True
                name = arg.name
                if name not in names:
                    self.error("E207", f"'{sig.name}' has no parameter '{name}'", arg.span,
                               help=did_you_mean(name, names)
                               or f"'{sig.name}' takes " + _signature(sig))
                    ok = False
                    continue
                if name in bound:
                    self.error("E209", f"argument '{name}' of '{sig.name}' is given twice",
                               arg.span, notes=(f"first given at {bound[name][0].span}",))
                    ok = False
                    continue
            bound[name] = (arg, result)
        for name, _, default in sig.params:
            if default is catalog.REQUIRED and name not in bound:
                self.error("E208", f"'{sig.name}' is missing its argument '{name}'", node.span,
                           help=f"'{sig.name}' takes " + _signature(sig))
                ok = False
        for name, expected, _ in sig.params:
            if name not in bound:
                continue
            arg, result = bound[name]
            if not K.accepts(expected, result.kind):
                self.error("E201", f"argument '{name}' of '{sig.name}' must be "
                           f"{K.describe_expected(expected)}, found {K.describe(result.kind)}",
                           arg.value.span, help=_arg_help(sig.name, expected, result.kind))
                ok = False
            elif result.kind.is_error:
                ok = False
            elif (sig.name, name) in ARG_CONSTRAINTS and isinstance(result.value, float):
                why = catalog.check_constraint(result.value, ARG_CONSTRAINTS[sig.name, name])
                if why:
                    self.error("E304", f"argument '{name}' of '{sig.name}' {why}, found "
                               f"{fmt(result.value)}", arg.value.span)
        return bound if ok else None

    def call_pred(self, node: ast.Call, sig, bound) -> _Result:
        name = sig.name
        if self.env is not None and sig.needs not in self.env.quantities:
            usable = sorted(n for n, s in catalog.PREDICATES.items()
                            if s.needs in self.env.quantities)
            self.error("E508", f"'{name}' needs {QUANTITY_WORDS.get(sig.needs, sig.needs)}, "
                       f"which {self.env_phrase()} does not provide", node.span,
                       help=f"predicates {self.env.name} can evaluate: " + ", ".join(usable))
        dim = None
        if name == "reach":
            arg, target = bound["target"]
            if target.kind.tag == "vector" and "eps" not in bound:
                self.error("E210", "'reach' of a point needs a tolerance 'eps'", node.span,
                           help="write 'reach(point, eps)', or reach a ball: "
                                "'reach(ball(center, radius))'")
            if target.kind.tag == "ball" and "eps" in bound:
                self.error("E210", "'reach' of a ball takes no 'eps'", bound["eps"][0].span,
                           help="the ball's radius is the tolerance; drop 'eps'")
            dim = self.check_position_dim(name, target.kind, arg.value)
        elif name in ("inside", "avoid"):
            arg, region = bound["region"]
            dim = self.check_position_dim(name, region.kind, arg.value)
        elif name in ("above", "below"):
            arg, index = bound["dim"]
            obs_dim = self.env.obs_dim if self.env is not None else None
            if isinstance(index.value, float) and obs_dim is not None and index.value >= obs_dim:
                self.error("E304", f"argument 'dim' of '{name}' must be < {obs_dim} "
                           f"({self.env_label()}'s observation has {obs_dim} components), found "
                           f"{fmt(index.value)}", arg.value.span)
        return _Result(Kind("pred", dim, frozenset({name}), True))

    def env_label(self) -> str:
        """``car2d`` or ``gym("MountainCarContinuous-v0")``."""
        if self.env.signature is None and self.env.gym_id is not None:
            return f'gym("{self.env.gym_id}")'
        return self.env.name

    def env_phrase(self) -> str:
        return "a gym environment" if self.env.signature is None else f"'{self.env.name}'"

    def check_position_dim(self, func: str, kind: Kind, node: ast.Node) -> int | None:
        want = self.env.position_dim if self.env is not None else None
        if want is not None and kind.dim is not None and kind.dim != want:
            self.error("E212", f"'{func}' needs a {want}-D {'point' if kind.tag == 'vector' else kind.tag}"
                       f" ({self.env.name}'s positions are {want}-D), found one of "
                       f"dimension {kind.dim}", node.span)
        return kind.dim

    def call_region(self, node: ast.Call, sig, bound) -> _Result:
        if sig.name == "box":
            lo_arg, lo = bound["lo"]
            hi_arg, hi = bound["hi"]
            if lo.kind.dim != hi.kind.dim:
                self.error("E212", f"the corners of a box have different dimensions "
                           f"({lo.kind.dim} and {hi.kind.dim})", node.span)
                return _ERR
            value = None
            lo_items = lo.value if isinstance(lo.value, tuple) else self.components(lo_arg.value)
            hi_items = hi.value if isinstance(hi.value, tuple) else self.components(hi_arg.value)
            for axis, (a, b) in enumerate(zip(lo_items, hi_items)):
                if a is not None and b is not None and a > b:  # known on this axis
                    self.error("E305", f"the box is empty: lo > hi on axis {axis} "
                               f"({fmt(a)} > {fmt(b)})", node.span,
                               help="write box(lo, hi) with the lower corner first")
                    break
            else:
                if isinstance(lo.value, tuple) and isinstance(hi.value, tuple):
                    value = ("box", lo.value, hi.value)
            return _Result(Kind("box", lo.kind.dim), value)
        if sig.name == "ball":
            _, center = bound["center"]
            _, radius = bound["radius"]
            value = None
            if isinstance(center.value, tuple) and isinstance(radius.value, float):
                value = ("ball", center.value, radius.value)
            return _Result(Kind("ball", center.kind.dim), value)
        return self.call_center(node, sig, bound)

    def components(self, node: ast.Node) -> tuple:
        """The constant components of a vector written ``(x, y)`` (None where not constant,
        e.g. ``2 * j``), without reporting anything; () for any other expression."""
        if not isinstance(node, ast.Tuple):
            return ()
        return tuple(self.constant(item) for item in node.items)

    def constant(self, node: ast.Node) -> float | None:
        """The value of a constant number expression (literals, constants, + - * /, unary
        minus), or None; silent (the expression has been checked already)."""
        if isinstance(node, ast.Number):
            value = float(node.value)
            return value if math.isfinite(value) else None
        if isinstance(node, ast.Name):
            info = self.defs.get(node.id)
            if info is not None and info.sort == "constant" and isinstance(info.value, float):
                return info.value
            if info is None and node.id in catalog.MATH_CONSTANTS:
                return float(catalog.MATH_CONSTANTS[node.id])
            return None
        if isinstance(node, ast.Neg):
            value = self.constant(node.operand)
            return -value if value is not None else None
        if isinstance(node, ast.BinOp):
            a, b = self.constant(node.left), self.constant(node.right)
            if a is None or b is None or (node.op == "/" and b == 0):
                return None
            value = _arith(node.op, a, b)
            return value if math.isfinite(value) else None
        return None

    def call_center(self, node: ast.Call, sig, bound) -> _Result:
        arg, of = bound["of"]
        kind = of.kind
        if kind.tag == "pred" and not (kind.single and kind.atoms <= K.POSITION_PREDICATES):
            self.error("E201", "'center' needs a predicate with one region (reach, inside or "
                       "avoid)", arg.value.span,
                       help="give the region itself: 'center(box(...))'")
            return _ERR
        value = None
        if isinstance(of.value, tuple) and of.value and of.value[0] == "box":
            value = tuple((a + b) / 2 for a, b in zip(of.value[1], of.value[2]))
        elif isinstance(of.value, tuple) and of.value and of.value[0] == "ball":
            value = of.value[1]
        return _Result(K.vector(kind.dim), value)

    def call_dist(self, node: ast.Call, sig, bound) -> _Result:
        first = bound["region" if sig.name == "uniform" else "mean"][1]
        return _Result(Kind("dist", first.kind.dim))

    def call_math(self, node: ast.Call, sig, bound) -> _Result:
        _, x = bound["x"]
        if not isinstance(x.value, float):
            return _Result(NUMBER)
        if sig.name == "sqrt" and x.value < 0:
            self.error("E303", f"'sqrt' of a negative number ({fmt(x.value)})", node.span)
            return _Result(NUMBER)
        value = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos, "abs": abs}[sig.name](
            x.value)
        return _Result(NUMBER, float(value))

    # ---- expectations
    def expect_pred(self, kind: Kind, node: ast.Node) -> bool:
        if kind.is_error or kind.tag == "pred":
            return True
        if kind.tag == "spec":
            name = _ref_name(node)
            self.error("E202", f"'{name}' is a spec, where a predicate is needed"
                       if name else "a spec is used where a predicate is needed", node.span,
                       help=f"'{name}' is a spec; use it directly, without achieve"
                       if name else None)
            return False
        self.error("E201", f"expected a predicate, found {K.describe(kind)}", node.span,
                   help=_pred_help(kind, node))
        return False

    # ---- specifications
    def spec(self, node: ast.Node, scope: Scope) -> None:
        if isinstance(node, (ast.Achieve, ast.Always)):
            self.expect_pred(self.expr(node.pred, scope, role="predicate").kind, node.pred)
        elif isinstance(node, ast.Ensuring):
            self.spec(node.spec, scope)
            self.expect_pred(self.expr(node.pred, scope, role="predicate").kind, node.pred)
        elif isinstance(node, (ast.Sequence, ast.Choice)):
            for part in ast.chain(node, type(node)):  # a flat list of any length, in a loop
                self.spec(part, scope)
        elif isinstance(node, ast.RepeatCount):
            count = self.integer(node.count, scope, "a repeat count")
            if count is not None and count < 1:
                self.error("E307", f"a repeat count must be at least 1, found {count}",
                           node.count.span)
            self.spec(node.body, scope)
        elif isinstance(node, ast.RepeatRange):
            start = self.integer(node.start, scope, "a repeat bound")
            stop = self.integer(node.stop, scope, "a repeat bound")
            if start is not None and stop is not None and start > stop:
                self.error("E307", f"the repeat range {start}..{stop} is empty",
                           node.start.span.merge(node.stop.span),
                           help=f"ranges are inclusive and increasing: write {stop}..{start}")
            inner = self.bind_params((node.var,), node.span, scope, "repeat variable")
            self.spec(node.body, inner)
        elif isinstance(node, ast.SpecRef):
            self.spec_ref(node, scope)

    def integer(self, node: ast.Node, scope: Scope, what: str) -> int | None:
        """The value of an integer expression when constant (None: symbolic or invalid)."""
        with self.instance_rule(what):
            result = self.expr(node, scope)
        if not K.accepts("number", result.kind):
            self.error("E201", f"{what} must be a number, found {K.describe(result.kind)}",
                       node.span)
            return None
        if not isinstance(result.value, float):
            return None
        if not is_int(result.value):
            self.error("E306", f"{what} must be an integer, found {fmt(result.value)}",
                       node.span)
            return None
        return int(result.value)

    def spec_ref(self, node: ast.SpecRef, scope: Scope) -> None:
        name = node.name
        with self.instance_rule("a spec index"):
            self.index_values(node.indices, scope)
        info = self.defs.get(name)
        if info is not None and info.sort == "spec":
            if node.indices or info.params:
                self.lookup_family(name, len(node.indices), node.span, scope, "spec")
            return
        if info is not None or name in BUILTIN_NAMES or name in scope:
            if info is not None:
                what = info.describe()
            elif name in scope:
                what = f"an {scope[name].what}"
            else:
                what = BUILTIN_NAMES[name]
            is_pred = (info is not None and info.sort == "predicate") or name == "true"
            is_region = info is not None and info.sort == "region"
            text = name + (f"[{', '.join('...' for _ in node.indices)}]" if node.indices else "")
            self.error("E203", f"'{name}' is {what}, where a spec is needed", node.span,
                       help=f"write 'achieve {text}'" if is_pred else
                       f"write 'achieve inside({text})'" if is_region else None)
            return
        self.unknown(name, node.span, scope, "spec")

    # ---- 5. tasks
    def check_tasks(self) -> None:
        tasks: list[ast.TaskDecl] = self.module.find(ast.TaskDecl)
        if not tasks:
            self.error("E401", "the file defines no task", Span.point(1, 1),
                       help="add one: task name { spec achieve ... }")
        for extra in tasks[1:]:
            self.error("E402", "more than one task is defined", extra.span,
                       notes=(f"the first task, '{tasks[0].name}', is at {tasks[0].span}",),
                       help="a file defines one task; move the others to files of their own")
        for task in tasks:
            self.check_task(task)

    def check_task(self, task: ast.TaskDecl) -> None:
        specs = [it for it in task.items if isinstance(it, ast.SpecItem)]
        inits = [it for it in task.items if isinstance(it, ast.InitItem)]
        if not specs:
            self.error("E403", f"task '{task.name}' has no spec", task.span,
                       help="add a specification: spec achieve ...")
        for extra in specs[1:]:
            self.error("E404", f"task '{task.name}' has more than one spec", extra.span,
                       notes=(f"the first is at {specs[0].span}",),
                       help="combine them with ';' (sequence) or 'or' (choice)")
        for extra in inits[1:]:
            self.error("E405", f"task '{task.name}' has more than one init", extra.span,
                       notes=(f"the first is at {inits[0].span}",))
        for item in task.items:
            with self.instance_rule(None if isinstance(item, (ast.SpecItem, ast.InitItem))
                                    else "an update rule"):
                self.check_task_item(item, inits)

    def check_task_item(self, item, inits) -> None:
        if isinstance(item, ast.SpecItem):
            self.spec(item.spec, {})
        elif isinstance(item, ast.InitItem):
            self.check_init(item)
        elif isinstance(item, ast.PredRewrite):
            self.check_rewrite(item)
        elif isinstance(item, ast.PredTransform):
            self.check_pred_transform(item)
        elif isinstance(item, ast.InitTransform):
            self.check_init_transform(item, has_init=bool(inits))
        elif isinstance(item, ast.EnvUpdate):
            self.check_env_update(item)

    def no_init_reason(self) -> str | None:
        """Why this environment cannot take an init, or None when it can."""
        if self.env is None or self.env.init_dim is not None:
            return None
        if self.env.signature is None:
            return "a gym environment's initial distribution is gymnasium's; it cannot be given"
        return f"{self.env.name}'s initial distribution is gymnasium's; it cannot be given"

    def check_init(self, item: ast.InitItem) -> None:
        result = self.expr(item.dist, {})
        reason = self.no_init_reason()
        if reason:
            self.error("E509", reason, item.span, help="remove the init")
            return
        if not K.accepts("dist", result.kind):
            self.error("E201", f"expected a distribution, found {K.describe(result.kind)}",
                       item.dist.span,
                       help="write 'uniform(box(lo, hi))' or 'normal(mean, std)'")
            return
        want = self.env.init_dim if self.env is not None else None
        if want is not None and result.kind.dim is not None and result.kind.dim != want:
            self.error("E212", f"the initial distribution of {self.env.name} is {want}-D, "
                       f"found one of dimension {result.kind.dim}", item.dist.span)

    def check_rewrite(self, item: ast.PredRewrite) -> None:
        name = item.name
        info = self.target_pred(name, item.span, "update_pred ... ->")
        scope = self.bind_params(item.params, item.span, {}, "rule parameter")
        if info is not None:
            if not info.params:
                self.error("E406", f"'{name}' is not a family; a rewrite 'update_pred "
                           f"{name}[...] -> ...' needs one", item.span,
                           help=f"to move it, write 'update_pred {name} shift v'")
                info = None
            elif len(info.params) != len(item.params):
                self.error("E204", f"'{name}' takes {plural(len(info.params), 'index')}, "
                           f"found {len(item.params)}", item.span,
                           help=f"write 'update_pred {name}[{', '.join(info.params)}] -> ...'")
                info = None
        result = item.result
        if isinstance(result, ast.Index):
            self.index_values(result.indices, scope)
        else:
            self.expr(result, scope)
        if info is None:
            return
        example = f"{name}[{', '.join(item.params)}]"
        if not isinstance(result, ast.Index) or result.name != name:
            self.error("E407", f"a rewrite of '{name}' must give a member of the same family",
                       result.span, help=f"write e.g. 'update_pred {example} -> "
                       f"{name}[{item.params[0]} + 1{', ...' if len(item.params) > 1 else ''}]'")
        elif len(result.indices) != len(info.params):
            self.error("E204", f"'{name}' takes {plural(len(info.params), 'index')}, found "
                       f"{len(result.indices)}", result.span)

    def target_pred(self, name: str, span: Span, rule: str) -> DefInfo | None:
        """The named predicate an update_pred rule acts on, or None after an error."""
        info = self.defs.get(name)
        if info is not None and info.sort == "predicate":
            return info
        if info is not None:
            help_text = None
            if info.sort == "region":
                help_text = "update the predicates that use it"
            self.error("E406", f"'{name}' is {info.describe()}; update_pred acts on "
                       "predicates", span, help=help_text)
            return None
        if name in BUILTIN_NAMES or name in FUNCTIONS:
            self.error("E406", f"'{name}' is built in; update_pred acts on named predicates",
                       span, help=f"name it first: pred p = {name}{'(...)' if name in FUNCTIONS else ''}")
            return None
        self.error("E103", f"unknown predicate '{name}'", span,
                   help=did_you_mean(name, [n for n, i in self.defs.items()
                                            if i.sort == "predicate"]))
        return None

    def check_pred_transform(self, item: ast.PredTransform) -> None:
        info = self.target_pred(item.name, item.span, f"update_pred ... {item.op}")
        amount = self.expr(item.amount, {})
        if info is None or amount.kind.is_error:
            return
        kind = info.kind or ERROR
        if kind.is_error:
            return
        if item.op == "scale":
            if self.scale_factor(amount, item.amount.span) and \
                    not kind.atoms & K.EXTENT_PREDICATES:
                self.error("E408", f"'{item.name}' has no extent to scale", item.span,
                           help="scale acts on tolerances, radii and box sizes "
                                "(reach, inside, avoid, hold_angle, reach_angle)")
            return
        positional = bool(kind.atoms & K.POSITION_PREDICATES)
        scalar = bool(kind.atoms & K.SCALAR_PREDICATES)
        if positional and scalar:
            self.error("E408", f"'{item.name}' mixes positions and scalar thresholds; a shift "
                       "of it is ambiguous", item.span,
                       help="name its parts as predicates of their own and shift those")
        elif not positional and not scalar:
            self.error("E408", f"'{item.name}' has no geometry to shift", item.span)
        elif positional:
            if amount.kind.tag != "vector":
                self.error("E408", f"'{item.name}' is shifted by a vector, found "
                           f"{K.describe(amount.kind)}", item.amount.span,
                           help=f"write e.g. 'update_pred {item.name} shift (0.5, 0)'")
            elif kind.dim is not None and amount.kind.dim != kind.dim:
                self.error("E212", f"'{item.name}' is {kind.dim}-D; its shift has "
                           f"{plural(amount.kind.dim, 'component')}", item.amount.span)
        elif amount.kind.tag != "number":
            self.error("E408", f"'{item.name}' is shifted by a number, found "
                       f"{K.describe(amount.kind)}", item.amount.span)

    def check_init_transform(self, item: ast.InitTransform, has_init: bool) -> None:
        amount = self.expr(item.amount, {})
        reason = self.no_init_reason()
        if reason:
            self.error("E509", reason.replace("it cannot be given", "it cannot be updated"),
                       item.span, help="remove the update_init rule")
            return
        if not has_init:
            self.error("E409", "update_init needs an init in the task", item.span,
                       help="give the initial distribution: init normal((x, y), 0.3)")
        if amount.kind.is_error:
            return
        if item.op == "scale":
            self.scale_factor(amount, item.amount.span)
            return
        want = self.env.init_dim if self.env is not None else None
        if amount.kind.tag != "vector":
            self.error("E201", f"update_init shift needs a vector, found "
                       f"{K.describe(amount.kind)}", item.amount.span)
        elif want is not None and amount.kind.dim != want:
            self.error("E212", f"the initial distribution of {self.env.name} is {want}-D; the "
                       f"shift has {plural(amount.kind.dim, 'component')}", item.amount.span)

    def env_param_names(self) -> tuple[str, ...]:
        """The parameters an env update may read: every parameter of a built-in environment;
        of a gym one, those given on the env line (the others have no value at instance 0)."""
        if self.env is None:
            return ()
        if self.env.signature is not None:
            return self.env.signature.param_names
        decl = self.module.find(ast.EnvDecl)[0]
        return tuple(a.name for a in decl.args if a.name is not None)

    def check_env_update(self, item: ast.EnvUpdate) -> None:
        sig = self.env.signature if self.env is not None else None
        if item.op != "=" and item.param not in self.defs:
            for node in item.value.walk():
                if isinstance(node, ast.Name) and node.id == item.param:
                    self.error("E101", f"'{item.param}' can only be mentioned in an '=' update",
                               node.span, help=f"write 'update_env {item.param} = "
                                               f"{item.param} {item.op[0]} ...'")
        # Every update reads the parameters' values at instance i (definitions shadow them).
        scope: Scope = {name: Local("environment parameter") for name in self.env_param_names()
                        if name not in self.defs}
        scope[item.param] = Local("environment parameter")
        result = self.expr(item.value, scope)
        param = None
        if sig is not None:
            param = sig.param(item.param)
            if param is None:
                self.error("E504", f"{sig.name} has no parameter '{item.param}'", item.span,
                           help=did_you_mean(item.param, sig.param_names)
                           or "parameters: " + ", ".join(sig.param_names))
        elif self.env is not None:
            self.check_gym_update(item)
        for node in item.value.walk():
            if isinstance(node, ast.Name) and node.id in self.varying_env \
                    and node.id != item.param and node.id in scope:
                self.error("E416", f"an update rule cannot read '{node.id}', which varies with "
                           "the instance index on the env line", node.span,
                           help=f"give '{node.id}' by update_env rules too, or write "
                                f"'{item.param}' as an expression of 'i' on the env line")
        if item.param in self.varying_env:
            self.error("E416", f"'{item.param}' already varies with the instance index on the "
                       "env line; an update_env rule would change it twice", item.span,
                       help="give the parameter either as an expression of 'i' on the env "
                            "line or by update_env rules, not both")
        if not K.accepts("number", result.kind):
            self.error("E201", f"an environment update must be a number, found "
                       f"{K.describe(result.kind)}", item.value.span)
            return
        if param is None or not isinstance(result.value, float):
            return
        if item.op == "=":
            why = catalog.check_constraint(result.value, param.constraint)
            if why:
                self.error("E505", f"{sig.name} parameter '{param.name}' {why}, found "
                           f"{fmt(result.value)}", item.value.span)
        elif item.op == "*=" and param.constraint in ("positive", "nonnegative") \
                and not result.value > 0:
            self.error("E505", f"{sig.name} parameter '{param.name}' must stay > 0; "
                       f"a factor of {fmt(result.value)} breaks it", item.value.span)

    def check_gym_update(self, item: ast.EnvUpdate) -> None:
        """A gym parameter must exist and have its instance-0 value on the env line."""
        info, gym_id = self.env.gym, self.env.gym_id
        if info is not None and info.resolve(item.param) is None:
            self.error("E504", f"gym(\"{gym_id}\") has no parameter '{item.param}'", item.span,
                       help=_gym_param_help(item.param, info))
            return
        if gym_id is None or item.param in self.env_param_names():
            return
        current = info.value(item.param) if info is not None else None
        example = fmt(current) if current is not None else "..."
        self.error("E512", f"update_env {item.param}: a gym parameter needs its value at "
                   "instance 0 on the env line", item.span,
                   help=f"write env gym(\"{gym_id}\", {item.param} = {example})"
                   + (" (gymnasium's default)" if current is not None else ""))

    # ---- train / test
    def check_instances(self) -> None:
        trains: list[ast.TrainDecl] = self.module.find(ast.TrainDecl)
        tests: list[ast.TestDecl] = self.module.find(ast.TestDecl)
        for decls, word in ((trains, "train"), (tests, "test")):
            for extra in decls[1:]:
                self.error("E415", f"more than one '{word}' declaration", extra.span,
                           notes=(f"the first is at {decls[0].span}",),
                           help=f"list all instances in one: {word} 0, 2, 4..6")
        train_sets = [self.instance_set(d, "train") for d in trains]
        test_sets = [self.instance_set(d, "test") for d in tests]
        if trains:
            train = train_sets[0]
            described = None
        else:
            train = [(DEFAULT_TRAIN[0], DEFAULT_TRAIN[1], None)]
            described = f"{DEFAULT_TRAIN[0]}..{DEFAULT_TRAIN[1]} (the default)"
        if not tests:
            return
        for lo, hi, node in test_sets[0]:
            for tlo, thi, _ in train:
                if max(lo, tlo) <= min(hi, thi):
                    first = max(lo, tlo)
                    last_train = max(h for _, h, _ in train)
                    self.error("E414", f"test instance {first} is also a training instance",
                               node.span,
                               help="test instances must be unseen; "
                                    + (f"no train is declared, so train is {described}; "
                                       if described else "")
                                    + f"start the test at {last_train + 1}")
                    break

    def instance_set(self, decl, word: str) -> list[tuple[float, float, ast.InstanceRange]]:
        """The checked intervals (lo, hi inclusive; hi inf when open) of a train/test."""
        out: list[tuple[float, float, ast.InstanceRange]] = []
        for rng in decl.ranges:
            start = self.instance_index(rng.start)
            stop = self.instance_index(rng.stop) if rng.stop is not None else None
            if rng.open and word == "train":
                self.error("E412", "a training range must be closed", rng.span,
                           help=f"give its last instance: train {fmt(start) if start is not None else 0}"
                                f"..{fmt(start + 5) if start is not None else 5}")
                continue
            if start is None or (rng.stop is not None and stop is None):
                continue
            if rng.open:
                hi = math.inf
            elif rng.stop is None:
                hi = start
            else:
                hi = stop
                if start > stop:
                    self.error("E411", f"the instance range {start}..{stop} is empty", rng.span,
                               help=f"ranges are inclusive and increasing: write "
                                    f"{stop}..{start}")
                    continue
            out.append((start, hi, rng))
        ordered = sorted(out, key=lambda t: (t[0], t[2].span))
        reach_hi, reach_node = -1.0, None
        for lo, hi, rng in ordered:
            if lo <= reach_hi and reach_node is not None:
                later = max(rng, reach_node, key=lambda r: r.span)
                self.error("E413", f"instance {int(lo)} is listed twice in '{word}'", later.span)
            if hi > reach_hi:
                reach_hi, reach_node = hi, rng
        return out

    def instance_index(self, node: ast.Node) -> int | None:
        with self.instance_rule("an instance index"):
            result = self.expr(node, {})
        if not K.accepts("number", result.kind):
            self.error("E201", f"an instance index must be a number, found "
                       f"{K.describe(result.kind)}", node.span)
            return None
        if not isinstance(result.value, float):
            return None
        if not is_int(result.value) or result.value < 0:
            self.error("E410", f"an instance index must be an integer >= 0, found "
                       f"{fmt(result.value)}", node.span)
            return None
        return int(result.value)

    # ---- learn
    def check_learn(self) -> None:
        decls: list[ast.LearnDecl] = self.module.find(ast.LearnDecl)
        for extra in decls[1:]:
            self.error("E706", "more than one 'learn' block", extra.span,
                       notes=(f"the first is at {decls[0].span}",),
                       help="put every setting in one learn { ... }")
        for index, decl in enumerate(decls):
            values: dict[str, object] = {}
            first_at: dict[str, ast.Setting] = {}
            for setting in decl.settings:
                value = self.check_setting(setting)
                if setting.key in first_at:
                    self.error("E705", f"learn setting '{setting.key}' is given twice",
                               setting.span, notes=(f"first given at {first_at[setting.key].span}",))
                    continue
                first_at[setting.key] = setting
                if value is not None:
                    values[setting.key] = value
            top = values.get("top_directions")
            directions = values.get("directions", catalog.LEARN_SETTINGS["directions"].default)
            if isinstance(top, float) and isinstance(directions, (int, float)) \
                    and top > directions:
                self.error("E704", f"top_directions ({fmt(top)}) exceeds directions "
                           f"({fmt(float(directions))})", first_at["top_directions"].span,
                           help="ARS keeps the best top_directions of the directions it "
                                "samples: top_directions <= directions"
                                + ("" if "directions" in values else
                                   f" (directions defaults to {directions})"))

    def check_setting(self, setting: ast.Setting) -> object:
        """The setting's value when valid (float, tuple of floats or word), else None."""
        spec = catalog.LEARN_SETTINGS.get(setting.key)
        with self.instance_rule("a learn setting"):
            if spec is not None and spec.kind == "word":
                return self.check_word(setting, spec)
            result = self.expr(setting.value, {})
        if spec is None:
            self.error("E701", f"unknown learn setting '{setting.key}'", setting.span,
                       help=did_you_mean(setting.key, catalog.LEARN_SETTINGS)
                       or "settings: " + ", ".join(sorted(catalog.LEARN_SETTINGS)))
            return None
        if result.kind.is_error:
            return None
        node = setting.value
        if spec.kind == "ints":
            if result.kind.tag == "number":
                values = (result.value,)
            elif result.kind.tag == "vector":
                values = result.value if isinstance(result.value, tuple) else None
            else:
                self.error("E702", f"'{setting.key}' must be an integer or a tuple of integers, "
                           f"found {K.describe(result.kind)}", node.span,
                           help=f"write e.g. {setting.key} = (30, 30)")
                return None
            if values is None or any(v is None for v in values):
                return None
            for v in values:
                if not is_int(v):
                    self.error("E702", f"'{setting.key}' must be integers, found {fmt(v)}",
                               node.span)
                    return None
                why = catalog.check_constraint(v, spec.constraint)
                if why:
                    self.error("E703", f"'{setting.key}' {why.replace('must be', 'must all be')}"
                               f", found {fmt(v)}", node.span)
                    return None
            return values
        noun = "an integer" if spec.kind == "int" else "a number"
        if result.kind.tag != "number":
            self.error("E702", f"'{setting.key}' must be {noun}, found "
                       f"{K.describe(result.kind)}", node.span,
                       help=f"the default is {fmt(spec.default)}")
            return None
        if not isinstance(result.value, float):
            return None
        if spec.kind == "int" and not is_int(result.value):
            self.error("E702", f"'{setting.key}' must be an integer, found {fmt(result.value)}",
                       node.span)
            return None
        why = catalog.check_constraint(result.value, spec.constraint)
        if why:
            self.error("E703", f"'{setting.key}' {why}, found {fmt(result.value)}", node.span,
                       help=f"the default is {fmt(spec.default)}")
            return None
        return result.value

    def check_word(self, setting: ast.Setting, spec: catalog.LearnSetting) -> object:
        """A word setting: a bare name or a string (``index`` or ``"index"``)."""
        node = setting.value
        choices = ", ".join(spec.choices)
        if isinstance(node, ast.Name):
            word = node.id
        elif isinstance(node, ast.String):
            word = node.value
        else:
            self.expr(node, {})
            self.error("E702", f"'{setting.key}' must be one of: {choices}", node.span,
                       help=f"write e.g. {setting.key} = {spec.default}")
            return None
        if spec.choices and word not in spec.choices:
            self.error("E703", f"'{setting.key}' must be one of: {choices}; found '{word}'",
                       node.span, help=did_you_mean(word, spec.choices))
            return None
        return word


# --------------------------------------------------------------------------- tables and help


_EXPR_METHODS: dict[type, Callable] = {
    ast.Number: _Checker.expr_number,
    ast.String: _Checker.expr_string,
    ast.Name: _Checker.expr_name,
    ast.Index: _Checker.expr_index,
    ast.Call: _Checker.expr_call,
    ast.Tuple: _Checker.expr_tuple,
    ast.Neg: _Checker.expr_neg,
    ast.BinOp: _Checker.expr_binop,
    ast.And: _Checker.expr_logic,
    ast.Or: _Checker.expr_logic,
}
_ROLE_TYPES = frozenset({ast.Name, ast.Index})

_CALL_RULES: dict[str, Callable] = {
    "pred": _Checker.call_pred,
    "box": _Checker.call_region,
    "ball": _Checker.call_region,
    "point": _Checker.call_center,
    "dist": _Checker.call_dist,
    "number": _Checker.call_math,
}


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


def _signature(sig: catalog.FunctionSignature) -> str:
    parts = []
    for name, kind, default in sig.params:
        parts.append(name if default is catalog.REQUIRED else f"{name} = ...")
    return f"({', '.join(parts)})"


def _gym_id(decl: ast.EnvDecl) -> str | None:
    """The id of ``env gym("Id", ...)`` when written as its first argument."""
    first = decl.args[0] if decl.args else None
    if first is not None and first.name is None and isinstance(first.value, ast.String):
        return first.value.value
    return None


def _gym_param_help(name: str, info: GymInfo) -> str:
    names = info.param_names
    lower = {n.lower(): n for n in names}
    close = did_you_mean(name, names) or did_you_mean(name.lower(), lower)
    listing = "its parameters: " + ", ".join(names) if names else "it has no numeric parameters"
    return f"{close} {listing}" if close else listing


#: Where the instance index cannot be used, and why (E109).
INSTANCE_HELP = {
    "a constant": "a constant has one value for all instances; use 'i' in the pred, region, "
                  "init or env expression that needs it",
    "an update rule": "an update rule is applied once per instance and cannot read 'i'; write "
                      "the closed form where the value is used instead, e.g. "
                      "'pred g = reach((4, 5 + 0.5 * i), 1)'",
    "a repeat count": "every instance shares one abstract graph: repeat counts are constant",
    "a repeat bound": "every instance shares one abstract graph: repeat bounds are constant",
    "a spec index": "every instance shares one abstract graph: spec indices are constant "
                    "(a predicate family index may use 'i')",
    "an instance index": "train and test list instances by constant indices",
    "a learn setting": "learn settings are the same for all instances",
}


def _ref_name(node: ast.Node) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Index):
        return node.name
    return None


def _pred_help(kind: Kind, node: ast.Node) -> str | None:
    name = _ref_name(node) or "..."
    if kind.tag in ("box", "ball"):
        return f"a region is not a predicate: write 'inside({name})' or 'avoid({name})'"
    if kind.tag == "vector":
        return f"a point is not a predicate: write 'reach({name}, eps)'"
    return None


def _declare_as_help(kind: Kind, name: str) -> str | None:
    if kind.tag in ("box", "ball"):
        return f"declare a region: region {name} = ..."
    if kind.tag == "pred":
        return f"declare a predicate: pred {name} = ..."
    return None


def _arg_help(func: str, expected: str, kind: Kind) -> str | None:
    if expected in ("point", "point|ball") and kind.tag == "box":
        if func == "reach":
            return "to reach a box, write 'inside(box(...))'"
        return "for the centre of a box, write 'center(box(...))'"
    if expected in ("point", "point|ball") and kind.tag == "ball" or \
            expected == "point" and kind.tag == "pred":
        return "for its centre, write 'center(...)'"
    if expected == "region" and kind.tag == "vector":
        return "for a point, write 'reach(point, eps)' or a ball: 'ball(point, radius)'"
    return None
