"""The compile pipeline: read -> parse -> check -> build IR.

Phases, each a function of its own:

1. ``read_source(path)``      file bytes -> text (missing file, directory, not UTF-8: E004/E005)
2. ``syntax.parser.parse``    text -> AST (syntax errors E001-E006)
3. ``check.check_module``     AST -> every semantic error at once (E1xx-E5xx)
4. ``ir.build.build_ir``      checked AST -> abstract-graph IR, symbolic in the instance index

``check_source`` runs 2-3, ``compile_source`` 2-4; both raise ``SpecError``
carrying all diagnostics of the first phase that failed.  Pure: no global
state, no torch.
"""

from __future__ import annotations

from pathlib import Path

from .diagnostics import NO_SPAN, Diagnostic, Span, SpecError
from .syntax import ast
from .syntax.parser import parse

__all__ = ["read_source", "check_source", "compile_source", "compile_file", "MAX_SOURCE_BYTES"]

#: Larger files are refused (E005) rather than parsed.
MAX_SOURCE_BYTES = 16 * 1024 * 1024


def read_source(path: str | Path) -> str:
    """The text of a .spec file; a clear ``SpecError`` when it cannot be read."""
    path = Path(path)
    name = str(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise SpecError([Diagnostic("E004", f"no such file: {name}", NO_SPAN)], "", name) from None
    except OSError as err:
        raise SpecError([Diagnostic("E004", f"cannot read {name}: {err.strerror}", NO_SPAN)],
                        "", name) from None
    if path.is_dir():
        raise SpecError([Diagnostic("E004", f"{name} is a directory, not a .spec file", NO_SPAN)],
                        "", name)
    if size > MAX_SOURCE_BYTES:
        raise SpecError([Diagnostic("E005", f"file is too large ({size} bytes; the limit is "
                                    f"{MAX_SOURCE_BYTES})", NO_SPAN)], "", name)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise SpecError([Diagnostic("E004", f"cannot read {name}: {err.strerror}", NO_SPAN)],
                        "", name) from None
    return decode_source(data, name)


def decode_source(data: bytes, filename: str = "<input>") -> str:
    """Bytes -> text: UTF-8 (a BOM is allowed); NUL bytes and other encodings are E005."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise SpecError([Diagnostic("E005", "the file is not UTF-8 text "
                                    f"(invalid byte 0x{data[err.start]:02x})",
                                    Span.point(line, col),
                                    help="save the file as UTF-8")], "", filename) from None
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        col = nul - (text.rfind("\n", 0, nul) + 1) + 1
        raise SpecError([Diagnostic("E005", "the file contains a NUL byte: not a text file",
                                    Span.point(line, col))], text, filename)
    return text


def check_source(source: str, filename: str = "<input>") -> ast.Module:
    """Parse and check; return the checked AST or raise ``SpecError`` with every error."""
    from .check import check_module

    module = parse(source, filename)
    try:
        diagnostics = check_module(module)
    except RecursionError:
        diagnostics = [Diagnostic("E006", "specification nested too deeply to check",
                                  Span.point(1, 1))]
    errors = [d for d in diagnostics if d.severity == "error"]
    if errors:
        raise SpecError(diagnostics, source, filename)
    return module


def compile_source(source: str, filename: str = "<input>"):
    """Parse, check and build the IR (``spectrl_dsl.ir.TaskIR``) of .spec text."""
    from .ir.build import build_ir

    module = check_source(source, filename)
    try:
        return build_ir(module, source=source, filename=filename)
    except RecursionError:
        raise SpecError([Diagnostic("E006", "specification nested too deeply to compile",
                                    Span.point(1, 1))], source, filename) from None


def compile_file(path: str | Path):
    """``compile_source`` of a file's text."""
    return compile_source(read_source(path), str(path))
