"""Parse .spec text into the typed AST (``spectrl_dsl.syntax.ast``).

The grammar is ``grammar/spectrl.lark``, shipped inside the wheel as
``spectrl_dsl/grammar/spectrl.lark`` and found from an installed package as
well as from a checkout.  The parser is LALR(1), built with ``strict=True``
so a grammar conflict is an error.  Syntax errors become diagnostics
(E001-E006) in the one format of ``spectrl_dsl.diagnostics``.
"""

from __future__ import annotations

import difflib
import functools
import re
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from ..diagnostics import NO_SPAN, Diagnostic, Span, SpecError
from ..gc_pause import paused
from . import ast
from .descent import KEYWORDS, Fallback, parse_fast

if TYPE_CHECKING:  # Lark is imported where first used: parsing a valid text never needs it
    from lark import Lark, Token, Tree
    from lark.exceptions import UnexpectedInput

__all__ = ["parse", "parse_with_lark", "grammar_text", "get_parser", "MAX_NESTING",
           "RESERVED_WORDS"]

#: Deeper nesting of brackets than this is refused (E006) instead of
#: exhausting Python's stack in later phases.
MAX_NESTING = 100

_GRAMMAR_FILE = "spectrl.lark"

#: The keywords of the grammar; none of them can be used as a name (the fast path's table).
RESERVED_WORDS = KEYWORDS


def _grammar_locations() -> list:
    here = Path(__file__).resolve()
    places = []
    try:  # installed wheel: spectrl_dsl/grammar/spectrl.lark
        places.append(resources.files("spectrl_dsl") / "grammar" / _GRAMMAR_FILE)
    except (ModuleNotFoundError, TypeError):  # pragma: no cover
        pass
    places.append(here.parents[2] / "grammar" / _GRAMMAR_FILE)  # checkout / editable install
    return places


@functools.lru_cache(maxsize=1)
def grammar_text() -> str:
    """The text of the grammar, from the installed package or the checkout."""
    for place in _grammar_locations():
        try:
            if place.is_file():
                return place.read_text(encoding="utf-8")
        except OSError:  # pragma: no cover
            continue
    raise FileNotFoundError(
        "grammar file spectrl.lark not found; looked in: "
        + ", ".join(str(p) for p in _grammar_locations()))


@functools.lru_cache(maxsize=1)
def get_parser() -> Lark:
    """The LALR parser, built once (strict: conflicts are errors).

    The lexer is the basic (context-free) one, so a keyword is always a
    keyword: Lark's contextual lexer would lex ``env`` as a NAME wherever only
    a name can follow (``const env = 1``), making reserved words usable as
    names.
    """
    from lark import Lark

    return Lark(grammar_text(), parser="lalr", lexer="basic", strict=True,
                propagate_positions=True, maybe_placeholders=True)


# --------------------------------------------------------------------------- lowering


def _tok_span(tok: Token) -> Span:
    return Span(tok.line, tok.column, tok.end_line, tok.end_column)


def _meta_span(meta) -> Span:
    if getattr(meta, "empty", True):
        return NO_SPAN
    return Span(meta.line, meta.column, meta.end_line, meta.end_column)


def _fold(cls, children: list, meta):
    """A flat chain ``a op b op c`` (one parse-tree node) -> ``cls(cls(a, b), c)``.

    Built in a loop, so a chain of any length costs no recursion here; each
    inner node spans from the chain's start to the end of its last operand.
    """
    if len(children) == 1:
        return children[0]
    whole = _meta_span(meta)
    node = children[0]
    for child in children[1:-1]:
        end = child.span
        node = cls(node, child, span=Span(whole.line, whole.column, end.end_line,
                                          end.end_column))
    return cls(node, children[-1], span=whole)


class _ToAst:
    """Lark parse tree -> AST. One method per rule alias, called as ``method(meta, children)``
    by :func:`_lower` (children already lowered)."""

    # ---- declarations
    def module(self, meta, children):
        return ast.Module(tuple(children), span=_meta_span(meta))

    def env_decl(self, meta, children):
        name, args = children
        return ast.EnvDecl(str(name), args or (), span=_meta_span(meta))

    def const_def(self, meta, children):
        name, value = children
        return ast.ConstDef(str(name), value, span=_meta_span(meta))

    def region_def(self, meta, children):
        name, params, value = children
        return ast.RegionDef(str(name), params or (), value, span=_meta_span(meta))

    def pred_def(self, meta, children):
        name, params, value = children
        return ast.PredDef(str(name), params or (), value, span=_meta_span(meta))

    def spec_def(self, meta, children):
        name, params, body = children
        return ast.SpecDef(str(name), params or (), body, span=_meta_span(meta))

    def params(self, meta, children):
        return tuple(str(c) for c in children)

    def task_decl(self, meta, children):
        name, *items = children
        return ast.TaskDecl(str(name), tuple(items), span=_meta_span(meta))

    def init_item(self, meta, children):
        return ast.InitItem(children[0], span=_meta_span(meta))

    def spec_item(self, meta, children):
        return ast.SpecItem(children[0], span=_meta_span(meta))

    def pred_rewrite(self, meta, children):
        name, params, result = children
        return ast.PredRewrite(str(name), params, result, span=_meta_span(meta))

    def pred_transform(self, meta, children):
        name, op, amount = children
        return ast.PredTransform(str(name), op, amount, span=_meta_span(meta))

    def init_transform(self, meta, children):
        op, amount = children
        return ast.InitTransform(op, amount, span=_meta_span(meta))

    def env_update(self, meta, children):
        name, op, value = children
        return ast.EnvUpdate(str(name), op, value, span=_meta_span(meta))

    def transform_op(self, meta, children):
        return str(children[0])

    def assign_op(self, meta, children):
        return str(children[0])

    def train_decl(self, meta, children):
        return ast.TrainDecl(children[0], span=_meta_span(meta))

    def test_decl(self, meta, children):
        return ast.TestDecl(children[0], span=_meta_span(meta))

    def instance_ranges(self, meta, children):
        return tuple(children)

    def single_instance(self, meta, children):
        return ast.InstanceRange(children[0], None, False, span=_meta_span(meta))

    def closed_range(self, meta, children):
        return ast.InstanceRange(children[0], children[1], False, span=_meta_span(meta))

    def open_range(self, meta, children):
        return ast.InstanceRange(children[0], None, True, span=_meta_span(meta))

    def learn_decl(self, meta, children):
        return ast.LearnDecl(tuple(children), span=_meta_span(meta))

    def setting(self, meta, children):
        key, value = children
        return ast.Setting(str(key), value, span=_meta_span(meta))

    # ---- specifications
    def ensuring(self, meta, children):
        spec, pred = children
        return ast.Ensuring(spec, pred, span=_meta_span(meta))

    def choice(self, meta, children):
        return _fold(ast.Choice, children, meta)

    def sequence(self, meta, children):
        return _fold(ast.Sequence, children, meta)

    def achieve(self, meta, children):
        return ast.Achieve(children[0], span=_meta_span(meta))

    def always(self, meta, children):
        return ast.Always(children[0], span=_meta_span(meta))

    def spec_ref(self, meta, children):
        name, indices = children
        return ast.SpecRef(str(name), indices or (), span=_meta_span(meta))

    def repeat_count(self, meta, children):
        count, body = children
        return ast.RepeatCount(count, body, span=_meta_span(meta))

    def repeat_range(self, meta, children):
        var, start, stop, body = children
        return ast.RepeatRange(str(var), start, stop, body, span=_meta_span(meta))

    # ---- expressions
    def or_(self, meta, children):
        return _fold(ast.Or, children, meta)

    def and_(self, meta, children):
        return _fold(ast.And, children, meta)

    def _binop(op):  # noqa: N805 - a method factory used in the class body
        def method(self, meta, children):
            return ast.BinOp(op, children[0], children[1], span=_meta_span(meta))
        return method

    add = _binop("+")
    sub = _binop("-")
    mul = _binop("*")
    div = _binop("/")
    del _binop

    def neg(self, meta, children):
        (operand,) = children
        span = _meta_span(meta)
        if isinstance(operand, ast.Number):
            return ast.Number(-operand.value, span=span)
        return ast.Neg(operand, span=span)

    def number(self, meta, children):
        (tok,) = children
        text = str(tok)
        if any(c in text for c in ".eE"):
            value: int | float = float(text)
        else:
            value = int(text)
        return ast.Number(value, span=_tok_span(tok))

    def string(self, meta, children):
        (tok,) = children
        return ast.String(str(tok)[1:-1], span=_tok_span(tok))

    def name(self, meta, children):
        (tok,) = children
        return ast.Name(str(tok), span=_tok_span(tok))

    def index(self, meta, children):
        name, indices = children
        return ast.Index(str(name), indices, span=_meta_span(meta))

    def call(self, meta, children):
        name, args = children
        return ast.Call(str(name), args or (), span=_meta_span(meta))

    def tuple(self, meta, children):
        return ast.Tuple(tuple(children), span=_meta_span(meta))

    def exprs(self, meta, children):
        return tuple(children)

    def args(self, meta, children):
        return tuple(children)

    def keyword_arg(self, meta, children):
        name, value = children
        return ast.Arg(str(name), value, span=_meta_span(meta))

    def positional_arg(self, meta, children):
        return ast.Arg(None, children[0], span=_meta_span(meta))


_TRANSFORMER = _ToAst()


@functools.lru_cache(maxsize=1)
def _lowering_table() -> dict:
    return {name: getattr(_TRANSFORMER, name) for name in dir(_ToAst)
            if not name.startswith("__")}


def _lower(root: Tree):
    """The AST of a parse tree: post-order, in a loop (no recursion, so a tree of any depth,
    and no per-node dispatch through Lark's ``Transformer``)."""
    from lark import Tree

    table = _lowering_table()
    values: list = []
    stack: list = [(root, False)]
    while stack:
        node, ready = stack.pop()
        if not isinstance(node, Tree):
            values.append(node)  # a token, or None for an omitted optional part
        elif ready:
            n = len(node.children)
            children = values[len(values) - n:] if n else []
            if n:
                del values[len(values) - n:]
            values.append(table[node.data](node.meta, children))
        else:
            stack.append((node, True))
            stack.extend((child, False) for child in reversed(node.children))
    return values[0]

# --------------------------------------------------------------------------- syntax errors

_FRIENDLY = {
    "NAME": "a name",
    "NUMBER": "a number",
    "STRING": "a string",
    "$END": "end of file",
}


def _describe_terminal(name: str) -> str:
    if name in _FRIENDLY:
        return _FRIENDLY[name]
    try:
        term = get_parser().get_terminal(name)
    except KeyError:
        return name
    pattern = term.pattern
    if pattern.type == "str":
        return f"'{pattern.value}'"
    return name.lower()


def _expected(expected) -> str:
    names = sorted({_describe_terminal(e) for e in expected})
    keywords = [n for n in names if n.startswith("'")]
    others = [n for n in names if not n.startswith("'")]
    ordered = others + keywords
    if len(ordered) > 8:
        ordered = ordered[:8] + ["..."]
    return ", ".join(ordered)


def _check_nesting(source: str) -> Diagnostic | None:
    depth = 0
    line, col = 1, 1
    in_comment = in_string = False
    for ch in source:
        if ch == "\n":
            line, col = line + 1, 1
            in_comment = in_string = False
            continue
        if not in_comment and not in_string:
            if ch == "#":
                in_comment = True
            elif ch == '"':
                in_string = True
            elif ch in "([{":
                depth += 1
                if depth > MAX_NESTING:
                    return Diagnostic(
                        "E006", f"brackets nested more than {MAX_NESTING} deep",
                        Span.point(line, col),
                        help="split the expression into named constants or predicates")
            elif ch in ")]}":
                depth = max(depth - 1, 0)
        elif in_string and ch == '"':
            in_string = False
        col += 1
    return None


def _end_of_file(source: str) -> Span:
    """Just after the last character of the last line (a final newline ends that line).

    Lines are split at '\\n' only, as Lark counts them: ``str.splitlines`` also
    splits at form feeds, \\x1c-\\x1e, \\x85 and U+2028/9, which would put the
    diagnostic on a line that does not exist.
    """
    text = source[:-1] if source.endswith("\n") else source
    last = text.split("\n")[-1].rstrip("\r")
    return Span.point(text.count("\n") + 1, len(last) + 1)


_CLOSERS = {"(": ")", "[": "]", "{": "}"}
_SPEC_KEYWORD = re.compile(r"\b(achieve|always|ensuring)\b")
_OPEN_AFTER_KEYWORD = re.compile(r"\b(achieve|always|ensuring)\s*\(\s*$")
_NEXT_ATOM = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*(?:\[[^\]\n]*\])?)")


def _open_brackets(source: str, end: int) -> list[tuple[str, int, int]]:
    """The brackets still open at offset ``end`` (strings and comments skipped), innermost
    last: ``(char, line, column)``."""
    stack: list[tuple[str, int, int]] = []
    line, col = 1, 1
    in_comment = in_string = False
    for ch in source[:end]:
        if ch == "\n":
            line, col = line + 1, 1
            in_comment = in_string = False
            continue
        if in_string:
            in_string = ch != '"'
        elif not in_comment:
            if ch == "#":
                in_comment = True
            elif ch == '"':
                in_string = True
            elif ch in _CLOSERS:
                stack.append((ch, line, col))
            elif ch in ")]}" and stack:
                stack.pop()
        col += 1
    return stack


def _unclosed_note(source: str, end: int, accepts) -> tuple[str, ...]:
    """A note naming the innermost bracket open at ``end`` when the file never closes it and
    its closer could come here."""
    stack = _open_brackets(source, end)
    if not stack or stack[-1] not in _open_brackets(source, len(source)):
        return ()
    ch, line, col = stack[-1]
    closer = _CLOSERS[ch]
    if accepts is not None and closer not in {_describe_terminal(a).strip("'") for a in accepts}:
        return ()
    what = "block" if ch == "{" else "bracket"
    return (f"the {what} '{ch}' opened at {line}:{col} is not closed (a '{closer}' is missing)",)


def _keyword_hint(tok: Token, source: str, accepts) -> str | None:
    """Help for two common slips: ``ensuring p and q`` and ``achieve (achieve p)``."""
    before = source[max(0, tok.start_pos - 200):tok.start_pos]  # a window: linear time
    if str(tok) == "and":
        found = None
        for found in _SPEC_KEYWORD.finditer(before):  # the last keyword before 'and'
            pass
        if found is not None:
            keyword = found.group(1)
            atom = " ".join(before[found.end():].split())
            if atom and len(atom) <= 60:
                return (f"'{keyword}' takes one predicate: put a conjunction in parentheses, "
                        f"'{keyword} ({atom} and ...)'")
        return "put a conjunction of predicates in parentheses: '(p and q)'"
    if str(tok) in ("achieve", "always") and "NUMBER" in (accepts or ()):  # an expression
        outer = _OPEN_AFTER_KEYWORD.search(before)
        inner = _NEXT_ATOM.match(source, tok.end_pos)
        if outer is not None and inner is not None:
            return (f"'{outer.group(1)}' takes a predicate, not a specification: write "
                    f"'{outer.group(1)} {inner.group(1)}'")
        return (f"'{tok}' starts a specification, but a predicate is needed here: a name, a "
                "call such as reach(...), or predicates joined by 'and' / 'or'")
    return None


_WORD_BEFORE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)[ \t]*$")


def _misspelled_keyword(tok: Token, source: str, accepts) -> str | None:
    """``taks t { ... }`` or ``spec acheive goal``: the unexpected name, or the name just
    before it, is a keyword misspelt. Only where it is close to a keyword (difflib's 0.75)
    and the name itself is not one."""
    words = sorted(RESERVED_WORDS)
    if tok.type == "NAME" and str(tok) not in RESERVED_WORDS:
        accepted = {_describe_terminal(a) for a in accepts or ()}
        wanted = [w for w in words if f"'{w}'" in accepted]
        close = difflib.get_close_matches(str(tok), wanted or words, n=1, cutoff=0.75)
        if close:
            return f"did you mean '{close[0]}'?"
    before = _WORD_BEFORE.search(source[max(0, tok.start_pos - 80):tok.start_pos])
    if before is not None and before.group(1) not in RESERVED_WORDS:
        close = difflib.get_close_matches(before.group(1), words, n=1, cutoff=0.75)
        if close:
            return (f"did you mean '{close[0]}'? ('{before.group(1)}' just before is read as "
                    f"a name)")
    return None


def _syntax_diagnostic(err: UnexpectedInput, source: str) -> Diagnostic:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

    if isinstance(err, UnexpectedToken):
        tok = err.token
        accepts = err.accepts or err.expected
        expected = _expected(accepts)
        if tok.type == "$END":
            return Diagnostic("E003", "unexpected end of file", _end_of_file(source),
                              help=f"expected {expected}" if expected else None,
                              notes=_unclosed_note(source, len(source), None))
        span = _tok_span(tok)
        notes = _unclosed_note(source, tok.start_pos, accepts)
        hint = _keyword_hint(tok, source, accepts) or _misspelled_keyword(tok, source, accepts)
        if str(tok) in RESERVED_WORDS and "NAME" in (accepts or ()):
            return Diagnostic("E001", f"unexpected keyword '{tok}'", span,
                              help=hint or f"'{tok}' is a reserved word and cannot be used as a "
                              "name" + (f"; expected {expected}" if expected != "a name" else ""),
                              notes=notes)
        what = f"'{tok}'" if tok.type not in ("NAME", "NUMBER", "STRING") else \
            f"{_FRIENDLY[tok.type].removeprefix('a ')} '{tok}'"
        return Diagnostic("E001", f"unexpected {what}", span,
                          help=hint or (f"expected {expected}" if expected else None),
                          notes=notes)
    if isinstance(err, UnexpectedCharacters):
        ch = source[err.pos_in_stream] if 0 <= err.pos_in_stream < len(source) else "?"
        shown = repr(ch)[1:-1] if not ch.isprintable() or ch == "'" else ch
        # The basic lexer allows every terminal here, so listing them would not help.
        help_text = None
        if ch == '"':
            help_text = "strings end on the same line they start"
        elif ch.isprintable() and not ch.isspace():
            help_text = f"'{shown}' is not part of the language"
        return Diagnostic("E002", f"unexpected character '{shown}'",
                          Span.point(err.line, err.column), help=help_text)
    if isinstance(err, UnexpectedEOF):
        return Diagnostic("E003", "unexpected end of file", _end_of_file(source),
                          help=f"expected {_expected(err.expected)}" if err.expected else None)
    return Diagnostic("E001", str(err).splitlines()[0], NO_SPAN)  # pragma: no cover


def parse(source: str, filename: str = "<input>") -> ast.Module:
    """Parse .spec text into an ``ast.Module``.

    Raises ``SpecError`` with one syntax diagnostic (the first error; LALR
    parsing stops there).  A valid text is parsed by the recursive-descent fast
    path (``descent.py``: the same AST and spans, several times faster); any
    text it does not accept is parsed again by Lark (:func:`parse_with_lark`),
    which is the reference and gives every syntax diagnostic.  The cyclic
    garbage collector is paused meanwhile (``gc_pause``: the AST is many live
    objects, no cycles).
    """
    with paused():
        try:
            return parse_fast(source, MAX_NESTING)
        except Fallback:
            return _parse(source, filename)


def parse_with_lark(source: str, filename: str = "<input>") -> ast.Module:
    """:func:`parse` by Lark's LALR parser only: the reference the fast path is tested
    against (``tests/syntax/test_descent.py``)."""
    with paused():
        return _parse(source, filename)


def _parse(source: str, filename: str) -> ast.Module:
    from lark.exceptions import UnexpectedInput

    nesting = _check_nesting(source)
    if nesting is not None:
        raise SpecError([nesting], source, filename)
    try:
        tree = get_parser().parse(source)
    except UnexpectedInput as err:
        raise SpecError([_syntax_diagnostic(err, source)], source, filename) from None
    except RecursionError:
        raise SpecError([Diagnostic("E006", "specification nested too deeply to parse",
                                    Span.point(1, 1))], source, filename) from None
    return _lower(tree)  # a loop: trees of any depth (later phases refuse them with E006)
