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

The parts, one job each, are mixins of ``_Checker`` (the state lives here):

* ``names``: definitions, their order and scopes, name lookups (E1xx, E204, E205);
* ``exprs``: expression kinds and constant values, arithmetic (E2xx, E3xx);
* ``calls``: calls of built-in functions, argument kinds and ranges (E2xx, E304, E508);
* ``env``: the environment, its parameters, gym ids and ``update_env`` (E5xx, E416);
* ``tasks``: the task, init, update rules and specifications (E4xx, E307);
* ``instances``: ``train`` / ``test`` (E41x); ``learn``: the learning setup (E7xx);
* ``common`` (shared values and records), ``help_texts`` (the diagnostics' help lines),
  ``kinds``, ``graph`` (definition order), ``gym_info`` (gymnasium's metadata).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..diagnostics import Diagnostic, Span
from ..gc_pause import paused
from ..syntax import ast
from .calls import CallsMixin
from .common import DEFAULT_TRAIN, INSTANCE_NAME, POSITION_DIM, DefInfo, EnvInfo, fmt
from .env import EnvMixin
from .exprs import ExprMixin
from .instances import InstancesMixin
from .learn import LearnMixin
from .names import NamesMixin
from .tasks import TasksMixin

__all__ = ["check_module", "DEFAULT_TRAIN", "POSITION_DIM", "INSTANCE_NAME", "fmt"]


def check_module(module: ast.Module) -> list[Diagnostic]:
    """Every semantic error (and warning) of a parsed module, in no particular order
    (the cyclic garbage collector paused meanwhile: ``gc_pause``)."""
    with paused():
        return _Checker(module).run()


@dataclass
class _Checker(NamesMixin, ExprMixin, CallsMixin, EnvMixin, TasksMixin, InstancesMixin,
               LearnMixin):
    """One module's check: the state every part reads and writes; the parts are the
    mixins (names, exprs, calls, env, tasks, instances, learn)."""

    module: ast.Module
    diags: list[Diagnostic] = field(default_factory=list)
    defs: dict[str, DefInfo] = field(default_factory=dict)
    env: EnvInfo | None = None
    #: Where the instance index may not be used (a phrase for E109), None where it may.
    no_instance: str | None = "here"
    #: Environment parameters whose value on the env line uses the instance index.
    varying_env: set = field(default_factory=set)

    # ---- reporting
    def error(self, code: str, message: str, span: Span, help: str | None = None,
              notes: tuple[str, ...] = ()) -> None:
        self.diags.append(Diagnostic(code, message, span, help, notes=notes))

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
