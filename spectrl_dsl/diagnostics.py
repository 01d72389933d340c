"""Source spans and diagnostics: one type, one renderer, for every phase.

A diagnostic renders as::

    tower.spec:12:17: error[E103]: unknown predicate 'sourse'
       12 |     spec achieve sourse[h - 1]
          |                  ^^^^^^
       = help: did you mean 'source'?

Lines and columns are 1-based; a span's end column is exclusive.  Codes are
catalogued in docs/diagnostics.md.  This module imports nothing else of the
package but ``gc_pause`` (which imports nothing), so every layer can use it.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from .gc_pause import paused

__all__ = [
    "Span",
    "Diagnostic",
    "SpecError",
    "render",
    "render_all",
    "did_you_mean",
    "NO_SPAN",
    "MAX_ERRORS",
    "diagnostic_json",
]


@dataclass(frozen=True, order=True)
class Span:
    """A region of source text: 1-based line and column, end column exclusive."""

    line: int
    column: int
    end_line: int
    end_column: int

    @staticmethod
    def point(line: int, column: int) -> "Span":
        return Span(line, column, line, column + 1)

    def merge(self, other: "Span") -> "Span":
        """The smallest span that covers both."""
        start = min((self.line, self.column), (other.line, other.column))
        end = max((self.end_line, self.end_column), (other.end_line, other.end_column))
        return Span(start[0], start[1], end[0], end[1])

    def __str__(self) -> str:
        return f"{self.line}:{self.column}"


#: The span of something that has no place in the source (built-ins, defaults).
NO_SPAN = Span(0, 0, 0, 0)


@dataclass(frozen=True)
class Diagnostic:
    """One error (or warning) with its place in the source."""

    code: str
    message: str
    span: Span = NO_SPAN
    help: str | None = None
    severity: str = "error"
    notes: tuple[str, ...] = field(default=())

    def sort_key(self) -> tuple:
        return (self.span.line, self.span.column, self.code, self.message)


def diagnostic_json(d: Diagnostic, filename: str) -> dict:
    """One diagnostic as ``spectrlc check --format json`` prints it (docs/cli.md)::

        {"file": "tower.spec", "range": {"start": {"line": 12, "column": 17},
         "end": {"line": 12, "column": 23}}, "code": "E103", "severity": "error",
         "message": "unknown predicate 'sourse'", "help": "did you mean 'source'?",
         "notes": []}

    Lines and columns are 1-based, the end column exclusive; ``range`` is null for a
    diagnostic without a place in the source (a missing file), ``help`` null without one.
    """
    span = d.span
    where = None
    if span != NO_SPAN and span.line > 0:
        where = {"start": {"line": span.line, "column": span.column},
                 "end": {"line": span.end_line, "column": span.end_column}}
    return {"file": filename, "range": where, "code": d.code, "severity": d.severity,
            "message": d.message, "help": d.help, "notes": list(d.notes)}


#: At most this many diagnostics are printed by default; then a line says how many more.
MAX_ERRORS = 50


class SpecError(Exception):
    """Raised by a phase that found errors in the user's spec.

    Carries every diagnostic the phase collected, sorted by position.
    """

    def __init__(self, diagnostics: Iterable[Diagnostic], source: str | None = None,
                 filename: str | None = None):
        with paused():  # tens of thousands of diagnostics: no full collections meanwhile
            self.diagnostics = sorted(diagnostics, key=Diagnostic.sort_key)
        self.source = source
        self.filename = filename
        super().__init__(self.summary())

    def summary(self) -> str:
        if not self.diagnostics:
            return "specification error"
        first = self.diagnostics[0]
        more = len(self.diagnostics) - 1
        text = f"error[{first.code}]: {first.message}"
        return text + (f" (and {more} more)" if more else "")

    def render(self, source: str | None = None, filename: str | None = None,
               color: bool = False, max_errors: int | None = MAX_ERRORS) -> str:
        return render_all(self.diagnostics, source if source is not None else self.source or "",
                          filename or self.filename or "<input>", color=color,
                          max_errors=max_errors)


def _caret_line(text: str, span: Span) -> tuple[int, int]:
    """Start (0-based) and width of the caret run under one source line."""
    start = max(span.column - 1, 0)
    if span.end_line == span.line:
        width = max(span.end_column - span.column, 1)
    else:
        width = max(len(text) - start, 1)
    start = min(start, len(text))
    return start, width


#: Source lines longer than this are shown as a window around the caret.
MAX_SHOWN = 120


def _window(text: str, start: int, width: int) -> tuple[str, int, int]:
    """Cut a long source line to a window around the caret run (``...`` marks the cuts)."""
    if len(text) <= MAX_SHOWN:
        return text, start, width
    width = min(width, MAX_SHOWN // 2)
    left = max(0, min(start - MAX_SHOWN // 3, len(text) - MAX_SHOWN))
    shown = text[left:left + MAX_SHOWN]
    prefix = "..." if left > 0 else ""
    suffix = "..." if left + MAX_SHOWN < len(text) else ""
    return prefix + shown + suffix, start - left + len(prefix), width


def render(diagnostic: Diagnostic, source: str, filename: str = "<input>",
           color: bool = False) -> str:
    """Render one diagnostic with its source line and caret run."""
    return _render(diagnostic, source.split("\n"), filename, color)


def _render(diagnostic: Diagnostic, lines: Sequence[str], filename: str, color: bool) -> str:
    """``render`` with the source already split into lines (at "\n" only, as the parser
    counts them): rendering many diagnostics splits the source once."""
    span = diagnostic.span
    bold = (lambda s: f"\x1b[1m{s}\x1b[0m") if color else (lambda s: s)
    red = (lambda s: f"\x1b[1;31m{s}\x1b[0m") if color else (lambda s: s)
    sev = red(f"{diagnostic.severity}[{diagnostic.code}]")
    if span.line > 0:
        head = f"{bold(f'{filename}:{span.line}:{span.column}:')} {sev}: {diagnostic.message}"
    else:
        head = f"{bold(f'{filename}:')} {sev}: {diagnostic.message}"
    out = [head]
    if 0 < span.line <= len(lines):
        text = lines[span.line - 1].rstrip("\r").expandtabs(1)
        text = "".join(c if c.isprintable() else " " for c in text)
        gutter = " " * len(str(span.line))
        start, width = _caret_line(text, span)
        text, start, width = _window(text, start, width)
        out.append(f" {span.line} | {text}")
        out.append(f" {gutter} | {' ' * start}{red('^' * width)}")
        pad = f" {gutter} "
    else:
        pad = " "
    for note in diagnostic.notes:
        out.append(f"{pad}= note: {note}")
    if diagnostic.help:
        out.append(f"{pad}= help: {diagnostic.help}")
    return "\n".join(out)


def render_all(diagnostics: Sequence[Diagnostic], source: str, filename: str = "<input>",
               color: bool = False, max_errors: int | None = MAX_ERRORS) -> str:
    """Render the diagnostics, sorted by position, followed by a count.

    At most ``max_errors`` are shown (None: all), then a line says how many were
    left out.  Linear in the size of the source plus the number of diagnostics:
    the source is split into lines once, and only the shown lines are rendered.
    """
    with paused():
        ordered = sorted(diagnostics, key=Diagnostic.sort_key)
    shown = ordered if max_errors is None else ordered[:max(max_errors, 0)]
    lines = source.split("\n") if shown else []
    parts = [_render(d, lines, filename, color) for d in shown]
    left = len(ordered) - len(shown)
    if left:
        parts.append(f"... and {left} more (the first {len(shown)} are shown)")
    errors = sum(1 for d in ordered if d.severity == "error")
    if errors:
        parts.append(f"{errors} error{'s' if errors != 1 else ''} found in {filename}")
    return "\n".join(parts)


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """A 'did you mean' help text, or None when nothing is close."""
    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
