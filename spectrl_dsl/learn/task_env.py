"""The environment of a task, made from its IR, with errors that point into the .spec.

The checker validates built-in environments completely, but a ``gym("Id-v1", ...)``
environment can only be checked when it is made (its id and parameters depend on what
gymnasium has installed).  ``make_task_env`` turns those failures into spec diagnostics at
the ``env`` declaration (E511: unknown id or unusable environment; E504: a parameter it does
not have, with the closest and the full list), so ``spectrl run`` reports them like any
other spec error instead of failing inside training.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..diagnostics import Diagnostic, SpecError
from ..envs import make_env
from ..envs.base import BatchedEnv, EnvError, EnvParameterError

__all__ = ["make_task_env"]


def make_task_env(ir, params: Mapping[str, float]) -> BatchedEnv:
    """``envs.make_env`` for ``ir``'s environment; a ``SpecError`` when it cannot be made."""
    try:
        return make_env(ir.env.name, params, ir.env.gym_id)
    except EnvParameterError as err:
        span = next((p.span for p in ir.env.params if p.name == err.name), ir.env.span)
        diagnostic = Diagnostic("E504", str(err), span,
                                help="gymnasium environments are checked when they are made")
    except EnvError as err:
        diagnostic = Diagnostic("E511", str(err), ir.env.span,
                                help="check the id with gymnasium.pprint_registry()")
    raise SpecError([diagnostic], ir.source or "", ir.filename or "<input>")
