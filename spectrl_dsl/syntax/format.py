"""The canonical text of a .spec file: AST (+ comments) -> source.

``format_source(text)`` parses, collects the comments and prints the module in
the one canonical style; ``format_module(module, comments)`` prints an AST;
``format_expr`` and ``format_spec`` print an expression or a specification
alone (the IR printer and the docs use them).  Two laws hold and are tested:

* ``parse(format_module(m)) == m`` (spans are excluded from AST equality);
* ``format_source(format_source(t)) == format_source(t)`` (idempotence).

The canonical style
-------------------

* One declaration per line.  ``task`` and ``learn`` are blocks: the header
  ``task name {`` / ``learn {``, then one item per line indented 4 spaces, then
  ``}`` on its own line (an empty block is ``learn {`` + ``}``).
* Declarations are grouped by keyword: consecutive declarations of the same
  keyword (``const``, ``pred``, ...) stay together, a blank line separates
  groups of different keyword.  ``train`` and ``test`` form one group (they
  are read together, as the instance split), and every block stands alone
  between blank lines.  No blank lines inside blocks, except around comments
  that had one in the source.
* ``name = value`` in arguments, settings and definitions, with single spaces;
  spaces around binary operators, ``->``, ``+=`` and friends; a space after
  each comma; none inside brackets; ``a..b`` without spaces.  ``env car2d()``
  prints as ``env car2d``; a task item is its keyword, one space, its content.
* Parentheses only where precedence or associativity needs them.  Specs,
  loosest first: ``ensuring``, ``or``, ``;`` (so ``(s1 or s2); s3`` keeps its
  parentheses, ``s1; s2 or s3`` needs none); ``achieve`` and ``ensuring`` take
  an atom (``achieve (p or q)``).  Expressions, loosest first: ``or``, ``and``,
  ``+ -``, ``* /``, unary ``-``; binary operators associate to the left, so
  ``a - (b - c)`` keeps its parentheses and ``(a - b) - c`` prints ``a - b - c``.
* Numbers print so that they read back as the same value and type: an int as
  ``2``, a float by ``repr`` (``0.5``, ``2.0``, ``1e-05``).  A negative
  literal is one number (``Number(-2)`` prints ``-2``; ``a - -2`` reads back as
  ``a`` minus the number ``-2``).  Infinity prints as ``1e999`` (an overflowing
  literal, which is how the parser reads it); NaN, which no literal produces,
  prints as ``nan`` for display only.
* Strings in double quotes (the grammar has no escapes).

Comments (``#`` to the end of a line, outside strings) survive.  A comment on
a line of its own is printed on its own line before the declaration or block
item that follows it, at that item's indentation (before the ``}`` of a block:
at the block's inner indentation); a trailing comment stays at the end of the
line of the item it trails, after two spaces; comments after the last
declaration stay at the end of the file.  A comment inside a declaration that
spans several lines moves to its own line above the declaration, since the
declaration becomes one line.  Blank lines next to comments are kept (at most
one), so a file's header comment stays apart from the first declaration.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field
from typing import Iterable

from ..diagnostics import Diagnostic, Span, SpecError
from . import ast
from .parser import parse

__all__ = ["Comment", "scan_comments", "format_source", "format_module", "format_decl",
           "format_expr", "format_spec", "INDENT"]

#: The indentation of a block item.
INDENT = "    "

_WHITESPACE = " \t\f\r"

# --------------------------------------------------------------------------- comments


@dataclass(frozen=True)
class Comment:
    """A ``#`` comment of the source: where it starts and its text (with the ``#``).

    ``own_line``: nothing but whitespace precedes it on its line.
    ``blank_before`` / ``blank_after``: the line before / after it is blank.
    """

    line: int
    column: int
    text: str
    own_line: bool
    blank_before: bool = False
    blank_after: bool = False

    @property
    def position(self) -> tuple[int, int]:
        return (self.line, self.column)


def _is_blank(line: str) -> bool:
    return not line.strip(_WHITESPACE)


def scan_comments(source: str) -> tuple[Comment, ...]:
    """Every comment of ``source``, in order (``"..."`` strings end on their line)."""
    lines = source.split("\n")
    last_text = max((i for i, text in enumerate(lines, start=1) if not _is_blank(text)), default=0)
    comments = []
    for number, text in enumerate(lines, start=1):
        in_string = False
        for col, ch in enumerate(text):
            if ch == '"':
                in_string = not in_string
            elif ch == "#" and not in_string:
                comments.append(Comment(
                    line=number,
                    column=col + 1,
                    text=text[col:].rstrip(_WHITESPACE),
                    own_line=_is_blank(text[:col]),
                    blank_before=number > 1 and _is_blank(lines[number - 2]),
                    blank_after=number < last_text and _is_blank(lines[number]),
                ))
                break
    return tuple(comments)


# --------------------------------------------------------------------------- expressions

# Binding strength of an expression's outermost operator (higher binds tighter).
_OR, _AND, _SUM, _PRODUCT, _FACTOR, _ATOM = range(6)
_BINOP_LEVEL = {"+": _SUM, "-": _SUM, "*": _PRODUCT, "/": _PRODUCT}


def _number(value: int | float) -> str:
    if isinstance(value, bool):  # not a number of the language; print it as one
        value = int(value)
    if isinstance(value, int):
        return str(value)
    if math.isinf(value):  # the parser reads an overflowing literal as infinity
        return "1e999" if value > 0 else "-1e999"
    if math.isnan(value):
        return "nan"  # display only: no literal reads as NaN
    return repr(float(value))


def _expr(e: ast.Expr) -> tuple[str, int]:
    """The text of ``e`` and the binding strength of its outermost operator."""
    if isinstance(e, ast.Number):
        text = _number(e.value)
        return text, _FACTOR if text.startswith("-") else _ATOM
    if isinstance(e, ast.String):
        return f'"{e.value}"', _ATOM
    if isinstance(e, ast.Name):
        return e.id, _ATOM
    if isinstance(e, ast.Index):
        return f"{e.name}[{_exprs(e.indices)}]", _ATOM
    if isinstance(e, ast.Call):
        return f"{e.func}({_args(e.args)})", _ATOM
    if isinstance(e, ast.Tuple):
        return f"({_exprs(e.items)})", _ATOM
    if isinstance(e, ast.Neg):
        operand = _wrap(e.operand, _FACTOR)
        # '- -x', not '--x' (reads like a typo) nor '-(-x)' (parentheses count towards
        # the parser's nesting limit: a long run of minus signs would no longer parse)
        return f"- {operand}" if operand.startswith("-") else f"-{operand}", _FACTOR
    if isinstance(e, ast.BinOp):
        level = _BINOP_LEVEL[e.op]
        return f"{_wrap(e.left, level)} {e.op} {_wrap(e.right, level + 1)}", level
    if isinstance(e, ast.And):
        return _chain(e, ast.And, " and ", _AND, _wrap), _AND
    if isinstance(e, ast.Or):
        return _chain(e, ast.Or, " or ", _OR, _wrap), _OR
    raise TypeError(f"not an expression node: {type(e).__name__}")


def _chain(node, cls, sep: str, level: int, wrap) -> str:
    """A left-nested chain ``((a op b) op c)`` printed flat, ``a op b op c``, in a loop (a
    chain of any length costs no recursion); right operands of the same operator keep
    their parentheses."""
    rights = []
    while isinstance(node, cls):
        rights.append(node.right)
        node = node.left
    parts = [wrap(node, level)] + [wrap(r, level + 1) for r in reversed(rights)]
    return sep.join(parts)


def _wrap(e: ast.Expr, min_level: int) -> str:
    """``e``'s text, parenthesised when it binds looser than ``min_level``."""
    text, level = _expr(e)
    return f"({text})" if level < min_level else text


def _exprs(items: Iterable[ast.Expr]) -> str:
    return ", ".join(_wrap(item, _OR) for item in items)


def _args(args: Iterable[ast.Arg]) -> str:
    return ", ".join(_wrap(a.value, _OR) if a.name is None else f"{a.name} = {_wrap(a.value, _OR)}"
                     for a in args)


def format_expr(expr: ast.Expr) -> str:
    """The canonical text of an expression (minimal parentheses)."""
    return _wrap(expr, _OR)


# --------------------------------------------------------------------------- specifications

_ENSURING, _CHOICE, _SEQUENCE, _SPEC_ATOM = range(4)


def _spec(s: ast.Spec) -> tuple[str, int]:
    if isinstance(s, ast.Achieve):
        return f"achieve {_wrap(s.pred, _ATOM)}", _SPEC_ATOM
    if isinstance(s, ast.Always):
        return f"always {_wrap(s.pred, _ATOM)}", _SPEC_ATOM
    if isinstance(s, ast.Ensuring):
        return f"{_wrap_spec(s.spec, _ENSURING)} ensuring {_wrap(s.pred, _ATOM)}", _ENSURING
    if isinstance(s, ast.Choice):
        return _chain(s, ast.Choice, " or ", _CHOICE, _wrap_spec), _CHOICE
    if isinstance(s, ast.Sequence):
        return _chain(s, ast.Sequence, "; ", _SEQUENCE, _wrap_spec), _SEQUENCE
    if isinstance(s, ast.SpecRef):
        return (f"{s.name}[{_exprs(s.indices)}]" if s.indices else s.name), _SPEC_ATOM
    if isinstance(s, ast.RepeatCount):
        return f"repeat {format_expr(s.count)} {{ {format_spec(s.body)} }}", _SPEC_ATOM
    if isinstance(s, ast.RepeatRange):
        return (f"repeat {s.var} in {format_expr(s.start)}..{format_expr(s.stop)} "
                f"{{ {format_spec(s.body)} }}", _SPEC_ATOM)
    raise TypeError(f"not a specification node: {type(s).__name__}")


def _wrap_spec(s: ast.Spec, min_level: int) -> str:
    text, level = _spec(s)
    return f"({text})" if level < min_level else text


def format_spec(spec: ast.Spec) -> str:
    """The canonical text of a specification (minimal parentheses)."""
    return _wrap_spec(spec, _ENSURING)


# --------------------------------------------------------------------------- declarations


def _params(params: tuple[str, ...]) -> str:
    return f"[{', '.join(params)}]" if params else ""


def _range(r: ast.InstanceRange) -> str:
    if r.open:
        return f"{format_expr(r.start)}.."
    if r.stop is None:
        return format_expr(r.start)
    return f"{format_expr(r.start)}..{format_expr(r.stop)}"


def _item(item: ast.TaskItem) -> str:
    if isinstance(item, ast.InitItem):
        return f"init {format_expr(item.dist)}"
    if isinstance(item, ast.SpecItem):
        return f"spec {format_spec(item.spec)}"
    if isinstance(item, ast.PredRewrite):
        return f"update_pred {item.name}{_params(item.params)} -> {format_expr(item.result)}"
    if isinstance(item, ast.PredTransform):
        return f"update_pred {item.name} {item.op} {format_expr(item.amount)}"
    if isinstance(item, ast.InitTransform):
        return f"update_init {item.op} {format_expr(item.amount)}"
    if isinstance(item, ast.EnvUpdate):
        return f"update_env {item.param} {item.op} {format_expr(item.value)}"
    raise TypeError(f"not a task item: {type(item).__name__}")


def _line_decl(d: ast.Decl) -> str:
    """The one-line text of a declaration that is not a block."""
    if isinstance(d, ast.EnvDecl):
        return f"env {d.name}({_args(d.args)})" if d.args else f"env {d.name}"
    if isinstance(d, ast.ConstDef):
        return f"const {d.name} = {format_expr(d.value)}"
    if isinstance(d, ast.RegionDef):
        return f"region {d.name}{_params(d.params)} = {format_expr(d.value)}"
    if isinstance(d, ast.PredDef):
        return f"pred {d.name}{_params(d.params)} = {format_expr(d.value)}"
    if isinstance(d, ast.SpecDef):
        return f"spec {d.name}{_params(d.params)} = {format_spec(d.body)}"
    if isinstance(d, ast.TrainDecl):
        return "train " + ", ".join(_range(r) for r in d.ranges)
    if isinstance(d, ast.TestDecl):
        return "test " + ", ".join(_range(r) for r in d.ranges)
    raise TypeError(f"not a declaration: {type(d).__name__}")


#: Declarations of one group stay together; a blank line separates groups.
_GROUP = {
    ast.EnvDecl: "env", ast.ConstDef: "const", ast.RegionDef: "region", ast.PredDef: "pred",
    ast.SpecDef: "spec", ast.TrainDecl: "instances", ast.TestDecl: "instances",
}
_BLOCKS = (ast.TaskDecl, ast.LearnDecl)


def _separated(previous: ast.Decl, decl: ast.Decl) -> bool:
    if isinstance(previous, _BLOCKS) or isinstance(decl, _BLOCKS):
        return True
    return _GROUP[type(previous)] != _GROUP[type(decl)]


# --------------------------------------------------------------------------- layout


def _start(span: Span) -> tuple[int, int]:
    return (span.line, span.column)


def _end(span: Span) -> tuple[int, int]:
    return (span.end_line, span.end_column)


@dataclass
class _Line:
    """One output line and the comments it carries.

    ``start``/``end``: where its content lies in the source (``end`` is None
    for a block header, whose extent the AST does not record).
    """

    text: str
    indent: str
    start: tuple[int, int]
    end: tuple[int, int] | None
    comment_indent: str = ""
    separated: bool = False      # a blank line before it (canonical)
    opens_block: bool = False    # a block header: no blank line right after it
    closes_block: bool = False   # a block's '}': no blank line right before it
    leading: list = field(default_factory=list)
    trailing: list = field(default_factory=list)


def _lines(module: ast.Module) -> list[_Line]:
    out: list[_Line] = []
    previous = None
    for decl in module.decls:
        separated = previous is not None and _separated(previous, decl)
        previous = decl
        if isinstance(decl, _BLOCKS):
            if isinstance(decl, ast.TaskDecl):
                header, children = f"task {decl.name} {{", [(it, _item(it)) for it in decl.items]
            else:
                header = "learn {"
                children = [(s, f"{s.key} = {format_expr(s.value)}") for s in decl.settings]
            out.append(_Line(header, "", _start(decl.span), None, separated=separated,
                             opens_block=True))
            for child, text in children:
                out.append(_Line(text, INDENT, _start(child.span), _end(child.span),
                                 comment_indent=INDENT))
            close = (decl.span.end_line, max(decl.span.end_column - 1, 0))
            out.append(_Line("}", "", close, None, comment_indent=INDENT, closes_block=True))
        else:
            out.append(_Line(_line_decl(decl), "", _start(decl.span), _end(decl.span),
                             separated=separated))
    return out


def _attach(lines: list[_Line], comments: Iterable[Comment]) -> list[tuple[Comment, bool]]:
    """Give each comment to the line it belongs to; returns the end-of-file comments.

    Leading and end-of-file comments are kept with a flag: True when the
    comment lay inside a multi-line declaration (its blank-line neighbours
    mean nothing then).
    """
    starts = [line.start for line in lines]
    tail: list[tuple[Comment, bool]] = []
    for c in sorted(comments, key=lambda c: c.position):
        i = bisect_left(starts, c.position)  # lines[i] is the first to start after c
        before = lines[i - 1] if i > 0 else None
        if before is not None and before.end is not None and c.position < before.end:
            before.leading.append((c, True))     # inside a declaration spanning lines
        elif c.own_line or before is None:
            if i < len(lines):
                lines[i].leading.append((c, False))
            else:
                tail.append((c, False))
        else:
            before.trailing.append(c)
    for line in lines:  # one trailing comment per line: the others move above it
        if len(line.trailing) > 1:
            line.leading.extend((c, True) for c in line.trailing[:-1])
            del line.trailing[:-1]
    return tail


def _render(lines: list[_Line], tail: list[tuple[Comment, bool]]) -> str:
    out: list[str] = []

    def blank() -> None:
        if out and out[-1] != "":
            out.append("")

    after_header = False
    for line in lines:
        if line.separated:
            blank()
        for k, (c, inside) in enumerate(line.leading):
            if k == 0 and c.blank_before and not inside and not after_header:
                blank()
            out.append(line.comment_indent + c.text)
            last = k == len(line.leading) - 1
            if c.blank_after and not inside and not (last and line.closes_block):
                blank()
        text = line.indent + line.text
        if line.trailing:
            text += "  " + line.trailing[0].text
        out.append(text)
        after_header = line.opens_block
    for k, (c, inside) in enumerate(tail):
        if k == 0 and c.blank_before:
            blank()
        out.append(c.text)
        if c.blank_after and k < len(tail) - 1:
            blank()
    while out and out[-1] == "":
        out.pop()
    return "\n".join(out) + "\n" if out else ""


def format_module(module: ast.Module, comments: Iterable[Comment] = ()) -> str:
    """The canonical text of a module, with ``comments`` placed by the AST's spans.

    ``comments`` come from ``scan_comments`` of the text the module was parsed
    from; without spans (a module built in code) they cannot be placed: own-line
    comments go to the end, trailing ones trail the last line.  Raises ``RecursionError`` on a tree too deep for Python's
    stack (``format_source`` turns it into the diagnostic E006).
    """
    lines = _lines(module)
    tail = _attach(lines, comments)
    return _render(lines, tail)


def format_decl(decl: ast.Decl) -> str:
    """The canonical text of one declaration (several lines for a block), no comments."""
    return format_module(ast.Module((decl,)))


def format_source(source: str, filename: str = "<input>") -> str:
    """Parse ``source`` and print it canonically, keeping its comments.

    Raises ``SpecError`` when the text does not parse.
    """
    module = parse(source, filename)
    try:
        return format_module(module, scan_comments(source))
    except RecursionError:
        raise SpecError([Diagnostic(
            "E006", "specification nested too deeply to format", Span.point(1, 1),
            help="split long expressions into named constants or predicates")],
            source, filename) from None
