"""The builder's one way to stop: ``_fail`` raises ``_Abort`` with one diagnostic (E6xx),
which ``build.build_ir`` turns into a ``SpecError``."""

from __future__ import annotations

from ..diagnostics import NO_SPAN, Diagnostic, Span

__all__ = ["_Abort", "_fail"]


class _Abort(Exception):
    """Internal: one diagnostic, raised as SpecError by build_ir."""

    def __init__(self, diagnostic: Diagnostic):
        self.diagnostic = diagnostic


def _fail(code: str, message: str, span: Span = NO_SPAN, help: str | None = None,
          notes: tuple[str, ...] = ()):
    raise _Abort(Diagnostic(code, message, span, help=help, notes=notes))
