"""Names and scopes: the top-level definitions, their order, and what a name is.

Collects the definitions (duplicates E105, redefined built-ins E108), orders them by
their references, dependencies first (cycles E106), checks each body, binds family
parameters, repeat variables and rule parameters (shadowing E107), says where the
instance index may be used (E109) and reports unknown names with their closest match
(E101, E103, E104) and misused families (E204, E205).
"""

from __future__ import annotations

from contextlib import contextmanager

from .. import catalog
from ..diagnostics import Span, did_you_mean
from ..syntax import ast
from . import kinds as K
from .common import _ERR, INSTANCE_NAME, DefInfo, Local, Scope, _Result, plural
from .graph import find_cycle, strongly_connected_components
from .help_texts import _declare_as_help
from .kinds import ERROR, SPEC

__all__ = ["FUNCTIONS", "BUILTIN_NAMES", "SORTS", "KEYWORDS", "NamesMixin"]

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


_PARAM_NAMES: dict[int, tuple] = {}


def _param_names(sig: catalog.FunctionSignature) -> list[str]:
    """``[p[0] for p in sig.params]``, computed once per signature object."""
    cached = _PARAM_NAMES.get(id(sig))
    if cached is None or cached[0] is not sig:
        cached = _PARAM_NAMES[id(sig)] = (sig, [p[0] for p in sig.params])
    return cached[1]


class NamesMixin:
    """The checker's definitions, scopes and name lookups (part of ``_Checker``)."""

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
