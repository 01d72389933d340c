"""Checked AST -> ``TaskIR``: the abstract graph of the base task, symbolic in ``i``.

Phases of :func:`build_ir` (pure: no I/O, no global state):

1. **declarations**: the environment, constants (evaluated in order),
   regions, predicates, named specs, the task, ``train``/``test``/``learn``;
2. **update rules**, in source order, into step functions: a family rewrite
   ``f[j] -> f[e(j)]`` gives the step ``j -> e(j)``; several rules on one
   target compose in source order per step; ``shift v`` accumulates an offset
   (``o -> o + v``), ``scale c`` a factor (``s -> s*c``), ``update_env x op v``
   the step ``x -> x op v``.  Each quantity changed by rules is an
   ``Iterate`` node of its step from the base value, ``i`` times, with the
   closed form when the step is affine (``ir.symbolic``); env rules that read
   other ruled parameters are one ``Iterate`` over all of them;
3. **specification**: named specs and ``repeat`` forms expanded, ``always b``
   built as ``achieve true ensuring b``, predicates evaluated (a reference to
   a named predicate at instance ``i`` is its definition with the family
   indices rewritten ``i`` times, then shifted and scaled ``i`` times; the
   name ``i`` written in a definition, the init or the env line is the
   instance index itself, ``Var("i")``, 0 inside predicates the init reads);
4. **abstract graph** by DiRL's rules (docs/ir.md, "Constructs and their
   graphs"): achieve, ensuring, sequence (each final of G1 gets copies of
   G2's initial out-edges: several finals share one copy of G2), or (a new
   initial vertex), built in one pass over flat arrays, each fragment a
   contiguous range of vertex and edge numbers, so that sequencing never
   copies a sub-graph: linear in the size of the result;
5. **validation**: the result is a DAG whose every vertex lies on a path from
   the initial vertex; per-instance conditions (family indices >= 0,
   parameter constraints) are collected as ``InstanceCheck``s for
   ``instantiate``; the ones that do not depend on ``i`` are checked now.

The phases, one job each, are mixins of ``_Builder`` (the state lives here): ``rules``
(phase 2), ``envparams`` (the environment's parameters), ``initdist`` (the initial
distribution and accumulated moves), ``exprs`` (evaluation), ``refs`` (references to
named predicates and regions), ``specs`` (phases 3-4 with ``construct``, the graph
construction and its validation), ``checks`` (phase 5's instance conditions) and
``training`` (train, test, learn); ``kinds`` says what a value is and ``abort`` how
the builder stops.

Errors are ``SpecError``s with codes E601-E611 (docs/ir.md, "Diagnostics").
The checker (``spectrl_dsl.check``) runs first and reports most mistakes in
the user's terms; the ones here are the compiler's own, or a defence when it
is bypassed.
"""

from __future__ import annotations

import gc

from .. import catalog
from ..diagnostics import Diagnostic, Span, SpecError
from ..syntax import ast
from . import symbolic as sym
from .abort import _Abort, _fail
from .checks import ChecksMixin
from .construct import _GraphBuilder, validate_graph
from .envparams import EnvParamsMixin
from .exprs import ExprMixin
from .graph import InstanceCheck, TaskIR
from .initdist import InitMixin
from .kinds import _I
from .refs import RefsMixin
from .rules import RulesMixin, _Rewrite, _Transform
from .specs import SpecMixin
from .symbolic import Expr
from .training import TrainingMixin

__all__ = ["build_ir", "DEFAULT_TRAIN"]

#: ``train`` when the file has none (design.md: |T| = 6, the paper's common setting).
DEFAULT_TRAIN = catalog.DEFAULT_TRAIN


def build_ir(module: ast.Module, source: str | None = None,
             filename: str = "<input>") -> TaskIR:
    """The IR of a checked module (see the module docstring for the phases).

    Raises ``SpecError`` (E6xx; E006 for a spec nested too deeply).  The cyclic
    garbage collector is paused while building (and restored after): the
    builder allocates many small objects and no cycles, and CPython's
    generational collections would otherwise make a large build superlinear
    (measured: 1.41x the time per edge from 1,000 to 4,000 edges, 1.0x paused).
    """
    paused = gc.isenabled()
    gc.disable()
    try:
        return _Builder(module, source).build(filename)
    except _Abort as abort:
        raise SpecError([abort.diagnostic], source, filename) from None
    except RecursionError:
        raise SpecError([Diagnostic("E006", "specification nested too deeply to compile",
                                    Span.point(1, 1),
                                    help="split it into named predicates and specs")],
                        source, filename) from None
    finally:
        if paused:
            gc.enable()


class _Builder(RulesMixin, EnvParamsMixin, InitMixin, ExprMixin, RefsMixin, SpecMixin,
               ChecksMixin, TrainingMixin):
    """One module's build: the state every phase reads and writes; the phases are the
    mixins (rules, envparams, initdist, exprs, refs, specs, checks, training)."""

    def __init__(self, module: ast.Module, source: str | None):
        self.module = module
        self.source = source
        self.consts: dict[str, object] = {}
        self.defs: dict[str, ast.RegionDef | ast.PredDef] = {}
        self.specs: dict[str, ast.SpecDef] = {}
        self.rewrites: dict[str, _Rewrite] = {}
        self.transforms: dict[str, _Transform] = {}
        self.ref_cache: dict[tuple, object] = {}
        #: ``offset``/``factor`` of a rule list, by (id, length, dimension): every reference
        #: to a moved predicate shares its Iterate nodes (built and printed once).
        self.move_cache: dict[tuple, tuple[list, object]] = {}
        self.active: list[str] = []   # definitions being expanded (recursion check)
        self.base_only = False        # evaluate references at instance 0 (the init)
        #: What the name ``i`` (the instance index) stands for; None where it cannot be used.
        self.instance_value: Expr | None = None
        self.checks: dict[tuple, InstanceCheck] = {}
        self.graph = _GraphBuilder()

    # ---- source text of a node (for rule descriptions)

    def text(self, node: ast.Node) -> str:
        """The node's source text, whitespace collapsed (falls back to a rendering)."""
        return " ".join(self._text(node).split())

    def _text(self, node: ast.Node) -> str:
        span = node.span
        if self.source and span.line > 0:
            lines = self.source.splitlines()
            if span.end_line <= len(lines):
                if span.line == span.end_line:
                    return lines[span.line - 1][span.column - 1: span.end_column - 1]
                parts = [lines[span.line - 1][span.column - 1:]]
                parts += lines[span.line: span.end_line - 1]
                parts.append(lines[span.end_line - 1][: span.end_column - 1])
                return " ".join(p.strip() for p in parts)
        return _ast_text(node)

    # ---- the phases

    def build(self, filename: str) -> TaskIR:
        decls = self.module.decls
        tasks = [d for d in decls if isinstance(d, ast.TaskDecl)]
        if not tasks:
            _fail("E609", "the file declares no task", Span.point(1, 1),
                  help="add `task NAME { spec ... }`")
        if len(tasks) > 1:
            _fail("E609", "more than one task in one file", tasks[1].span,
                  help="put each task in its own .spec file")
        task = tasks[0]
        envs = [d for d in decls if isinstance(d, ast.EnvDecl)]
        if not envs:
            _fail("E609", "the file declares no environment", Span.point(1, 1),
                  help="add e.g. `env car2d`")
        for d in decls:
            if isinstance(d, ast.ConstDef):
                self.consts[d.name] = self.eval(d.value, {})
            elif isinstance(d, (ast.RegionDef, ast.PredDef)):
                self.defs[d.name] = d
            elif isinstance(d, ast.SpecDef):
                self.specs[d.name] = d
        self.collect_rules(task, envs[0])
        self.instance_value = _I  # from here on, `i` is the instance index
        env = self.build_env(envs[0], task)
        spec_item = next((it for it in task.items if isinstance(it, ast.SpecItem)), None)
        if spec_item is None:
            _fail("E609", f"task '{task.name}' has no spec", task.span,
                  help="add `spec achieve ...` to the task")
        spec, frag = self.spec(spec_item.spec, {})
        init = self.build_init(task)
        initial, vertices, edges, finals = self.graph.finish(frag)
        validate_graph(initial, vertices, edges, finals, spec_item.span)
        self.collect_checks(vertices, edges, init)
        train = self.instances(decls, ast.TrainDecl, DEFAULT_TRAIN)
        test = self.instances(decls, ast.TestDecl, ())
        learn = self.learn(decls)
        return TaskIR(task.name, env, vertices, edges, initial, finals, init, spec, learn,
                      train, test, tuple(self.checks.values()), span=task.span,
                      source=self.source, filename=filename)


def _ast_text(node) -> str:
    """A rough rendering of an AST node, used when the source text is not at hand."""
    if isinstance(node, ast.Number):
        return sym.format_number(sym.exact(node.value))
    if isinstance(node, ast.String):
        return f'"{node.value}"'
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Index):
        return f"{node.name}[{', '.join(_ast_text(x) for x in node.indices)}]"
    if isinstance(node, ast.Tuple):
        return f"({', '.join(_ast_text(x) for x in node.items)})"
    if isinstance(node, ast.Neg):
        return f"-{_ast_text(node.operand)}"
    if isinstance(node, ast.BinOp):
        return f"{_ast_text(node.left)} {node.op} {_ast_text(node.right)}"
    if isinstance(node, ast.Call):
        args = ", ".join((f"{a.name} = " if a.name else "") + _ast_text(a.value)
                         for a in node.args)
        return f"{node.func}({args})"
    if isinstance(node, ast.PredRewrite):
        return f"update_pred {node.name}[{', '.join(node.params)}] -> {_ast_text(node.result)}"
    if isinstance(node, ast.PredTransform):
        return f"update_pred {node.name} {node.op} {_ast_text(node.amount)}"
    if isinstance(node, ast.InitTransform):
        return f"update_init {node.op} {_ast_text(node.amount)}"
    if isinstance(node, ast.EnvUpdate):
        return f"update_env {node.param} {node.op} {_ast_text(node.value)}"
    return type(node).__name__
