"""The task: its spec, init and update rules (E4xx), and specifications (E2xx, E307).

One task per file with one spec and at most one init (E401-E405); the initial
distribution's kind and dimension (E201, E212, E509); ``update_pred`` rewrites (E406,
E407), shifts and scales (E408); ``update_init`` (E409, E509); scale factors (E304); and
the specification forms: achieve, ensuring, sequence, choice, repeat (E307) and named
specs (E203).
"""

from __future__ import annotations

from ..syntax import ast
from ..diagnostics import Span, did_you_mean
from . import kinds as K
from .common import DefInfo, Scope, fmt, is_int, plural
from .kinds import ERROR
from .names import BUILTIN_NAMES, FUNCTIONS

__all__ = ["TasksMixin"]


class TasksMixin:
    """The checker's task and specifications (part of ``_Checker``)."""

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
