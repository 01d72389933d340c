"""A hand-written recursive-descent parser for ``grammar/spectrl.lark``: the fast path of
:func:`spectrl_dsl.syntax.parser.parse`.

The grammar file stays the definition of the language and Lark's LALR parser its reference:
this module only accepts what that parser accepts and builds the identical AST, spans
included (``propagate_positions`` semantics: a node runs from the start of its first part to
the end of its last, where a parenthesised part counts with its parentheses).  On anything
else -- a syntax error, an unexpected character, brackets nested more than ``MAX_NESTING``
deep, a recursion limit -- it raises :class:`Fallback` and the caller parses the text again
with Lark, so every diagnostic is exactly Lark's.  ``tests/syntax/test_descent.py`` checks
the two against each other (examples, golden inputs, generated and mutated sources).

Why: Lark's pure-Python LALR parser costs about 0.2 ms per declaration (lexer, parse tree,
then lowering); this one builds the AST directly from a regular-expression tokenizer and
constructs the frozen nodes without their ``__init__`` (fields written straight into the
instance dict: the same objects, about half the cost).
"""

from __future__ import annotations

import re

from ..diagnostics import NO_SPAN, Span
from . import ast

__all__ = ["Fallback", "parse_fast", "KEYWORDS"]


class Fallback(Exception):
    """The fast path does not handle this text; parse it with Lark."""


# One match per token, whitespace before it skipped.  The groups, by ``lastindex``:
# 1 NAME (or keyword), 2 NUMBER, 3 STRING, 4 operator, 5 newline, 6 comment, 7 any other
# character (Fallback).  Every character but trailing blanks is matched, contiguously.
# NAME, NUMBER, STRING and COMMENT are the grammar's terminals; WS is common.WS
# ([ \t\f\r\n]+), newlines taken one by one to count lines as Lark does.
_TOKEN = re.compile(
    r"[ \t\f\r]*(?:([A-Za-z_][A-Za-z0-9_]*)|(\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)"
    r'|("[^"\n]*")|(\.\.|->|\+=|-=|\*=|[-+*/=,;()\[\]{}])|(\n)|(#[^\n]*)|([^ \t\f\r]))')
_BLANK = re.compile(r"[ \t\f\r]*\Z")

#: The keywords of the grammar (``grammar/spectrl.lark``); none of them can be used as a name
#: (``parser.RESERVED_WORDS`` is this table).
KEYWORDS = frozenset({
    "env", "const", "region", "pred", "spec", "task", "init", "update_pred", "update_init",
    "update_env", "shift", "scale", "train", "test", "learn", "achieve", "always", "ensuring",
    "or", "and", "repeat", "in",
})
_OPEN = frozenset("([{")
_CLOSE = frozenset(")]}")
#: Tokens that can start an expression (the lookahead of ``open_range`` vs ``closed_range``).
_EXPR_START = frozenset({"NAME", "NUMBER", "STRING", "(", "-"})

_BINARY = frozenset({"or", "and", "+", "-", "*", "/"})

_new = object.__new__


def _span(line, column, end_line, end_column):
    s = _new(Span)
    d = s.__dict__
    d["line"] = line
    d["column"] = column
    d["end_line"] = end_line
    d["end_column"] = end_column
    return s


def _node(cls, span, **fields):
    """``cls(**fields, span=span)`` without the frozen dataclass ``__init__``."""
    n = _new(cls)
    d = n.__dict__
    d.update(fields)
    d["span"] = span
    return n


def _tokenize_line(text: str):
    """One line's tokens (no newline in ``text``): kinds, texts, columns, end columns, and
    the bracket events (+1 opening, -1 closing) in order."""
    kinds: list = []
    texts: list = []
    cols: list = []
    ends: list = []
    events: list = []
    pos = 0
    keywords = KEYWORDS
    for m in _TOKEN.finditer(text):
        k = m.lastindex
        pos = m.end()
        if k == 6:
            continue
        if k == 7 or k == 5:
            raise Fallback("character")
        tok = m.group(k)
        if k == 1:
            kinds.append(tok if tok in keywords else "NAME")
        elif k == 4:
            kinds.append(tok)
            if tok in _OPEN:
                events.append(1)
            elif tok in _CLOSE:
                events.append(-1)
        elif k == 2:
            kinds.append("NUMBER")
        else:
            kinds.append("STRING")
        texts.append(tok)
        col = pos - len(tok) + 1
        cols.append(col)
        ends.append(col + len(tok))
    if pos != len(text) and not _BLANK.match(text, pos):
        raise Fallback("character")
    return kinds, texts, cols, ends, events


def _tokenize(source: str, max_nesting: int):
    """Parallel lists: kind, text, line, column, end column (tokens never span lines).

    Line by line, each distinct line tokenised once: a file that repeats lines (generated
    specs, a block pasted many times) costs a list extension per repeat."""
    kinds: list = []
    texts: list = []
    lines: list = []
    cols: list = []
    ends: list = []
    seen: dict = {}
    depth = 0
    for number, text in enumerate(source.split("\n"), 1):
        entry = seen.get(text)
        if entry is None:
            entry = seen[text] = _tokenize_line(text)
        line_kinds, line_texts, line_cols, line_ends, events = entry
        for event in events:
            if event > 0:
                depth += 1
                if depth > max_nesting:
                    raise Fallback("nesting")
            elif depth:
                depth -= 1
        kinds.extend(line_kinds)
        texts.extend(line_texts)
        lines.extend([number] * len(line_kinds))
        cols.extend(line_cols)
        ends.extend(line_ends)
    kinds.append("$END")
    return kinds, texts, lines, cols, ends


class _Parser:
    """The grammar's rules as methods.  Each expression or spec method returns
    ``(node, first, last)``: the node and the indices of the first and last tokens of its
    *container* (the text it takes up, parentheses around it included)."""

    def __init__(self, source: str, max_nesting: int):
        (self.kinds, self.texts, self.lines, self.cols, self.ends) = _tokenize(source,
                                                                               max_nesting)
        self.i = 0

    # ---- helpers
    def span(self, first: int, last: int) -> Span:
        lines = self.lines
        return _span(lines[first], self.cols[first], lines[last], self.ends[last])

    def expect(self, kind: str) -> int:
        i = self.i
        if self.kinds[i] != kind:
            raise Fallback(kind)
        self.i = i + 1
        return i

    def name(self) -> str:
        i = self.i
        if self.kinds[i] != "NAME":
            raise Fallback("NAME")
        self.i = i + 1
        return self.texts[i]

    def fold(self, cls, parts: list, first: int, last: int):
        whole = self.span(first, last)
        node = parts[0]
        for child in parts[1:-1]:
            end = child.span
            node = _node(cls, _span(whole.line, whole.column, end.end_line, end.end_column),
                         left=node, right=child)
        return _node(cls, whole, left=node, right=parts[-1])

    # ---- declarations
    def module(self) -> ast.Module:
        kinds = self.kinds
        decls = []
        table = self._DECLS
        while True:
            kind = kinds[self.i]
            if kind == "$END":
                break
            method = table.get(kind)
            if method is None:
                raise Fallback(kind)
            decls.append(method(self))
        if not decls:
            return _node(ast.Module, NO_SPAN, decls=())
        first = decls[0].span
        last = decls[-1].span
        return _node(ast.Module, _span(first.line, first.column, last.end_line, last.end_column),
                     decls=tuple(decls))

    def env_decl(self):
        first = self.i
        self.i += 1
        name = self.name()
        args = ()
        if self.kinds[self.i] == "(":
            self.i += 1
            if self.kinds[self.i] != ")":
                args = self.args()
            last = self.expect(")")
        else:
            last = self.i - 1
        return _node(ast.EnvDecl, self.span(first, last), name=name, args=args)

    def const_def(self):
        first = self.i
        self.i += 1
        name = self.name()
        self.expect("=")
        value, _, last = self.expr()
        return _node(ast.ConstDef, self.span(first, last), name=name, value=value)

    def _def(self, cls, field):
        first = self.i
        self.i += 1
        name = self.name()
        params = self.params() if self.kinds[self.i] == "[" else ()
        self.expect("=")
        value, _, last = self.spec() if field == "body" else self.expr()
        n = _new(cls)
        d = n.__dict__
        d["name"] = name
        d["params"] = params
        d[field] = value
        d["span"] = self.span(first, last)
        return n

    def region_def(self):
        return self._def(ast.RegionDef, "value")

    def pred_def(self):
        return self._def(ast.PredDef, "value")

    def spec_def(self):
        return self._def(ast.SpecDef, "body")

    def params(self) -> tuple:
        self.expect("[")
        names = [self.name()]
        while self.kinds[self.i] == ",":
            self.i += 1
            names.append(self.name())
        self.expect("]")
        return tuple(names)

    def task_decl(self):
        first = self.i
        self.i += 1
        name = self.name()
        self.expect("{")
        items = []
        kinds = self.kinds
        while kinds[self.i] != "}":
            items.append(self.task_item())
        last = self.i
        self.i += 1
        return _node(ast.TaskDecl, self.span(first, last), name=name, items=tuple(items))

    def task_item(self):
        kind = self.kinds[self.i]
        first = self.i
        self.i += 1
        if kind == "init":
            value, _, last = self.expr()
            return _node(ast.InitItem, self.span(first, last), dist=value)
        if kind == "spec":
            value, _, last = self.spec()
            return _node(ast.SpecItem, self.span(first, last), spec=value)
        if kind == "update_pred":
            name = self.name()
            if self.kinds[self.i] == "[":
                params = self.params()
                self.expect("->")
                value, _, last = self.expr()
                return _node(ast.PredRewrite, self.span(first, last), name=name, params=params,
                             result=value)
            op = self.transform_op()
            value, _, last = self.expr()
            return _node(ast.PredTransform, self.span(first, last), name=name, op=op,
                         amount=value)
        if kind == "update_init":
            op = self.transform_op()
            value, _, last = self.expr()
            return _node(ast.InitTransform, self.span(first, last), op=op, amount=value)
        if kind == "update_env":
            name = self.name()
            op = self.kinds[self.i]
            if op not in ("+=", "-=", "*=", "="):
                raise Fallback(op)
            self.i += 1
            value, _, last = self.expr()
            return _node(ast.EnvUpdate, self.span(first, last), param=name, op=op, value=value)
        raise Fallback(kind)

    def transform_op(self) -> str:
        op = self.kinds[self.i]
        if op not in ("shift", "scale"):
            raise Fallback(op)
        self.i += 1
        return op

    def _instances(self, cls):
        first = self.i
        self.i += 1
        ranges = [self.instance_range()]
        while self.kinds[self.i] == ",":
            self.i += 1
            ranges.append(self.instance_range())
        return _node(cls, self.span(first, self._last), ranges=tuple(ranges))

    def instance_range(self):
        start, first, last = self.expr()
        stop = None
        is_open = False
        if self.kinds[self.i] == "..":
            last = self.i
            self.i += 1
            if self.kinds[self.i] in _EXPR_START:
                stop, _, last = self.expr()
            else:
                is_open = True
        self._last = last
        return _node(ast.InstanceRange, self.span(first, last), start=start, stop=stop,
                     open=is_open)

    def train_decl(self):
        return self._instances(ast.TrainDecl)

    def test_decl(self):
        return self._instances(ast.TestDecl)

    def learn_decl(self):
        first = self.i
        self.i += 1
        self.expect("{")
        settings = []
        kinds = self.kinds
        while kinds[self.i] != "}":
            start = self.i
            key = self.name()
            self.expect("=")
            value, _, last = self.expr()
            settings.append(_node(ast.Setting, self.span(start, last), key=key, value=value))
        last = self.i
        self.i += 1
        return _node(ast.LearnDecl, self.span(first, last), settings=tuple(settings))

    _DECLS = {"env": env_decl, "const": const_def, "region": region_def, "pred": pred_def,
              "spec": spec_def, "task": task_decl, "train": train_decl, "test": test_decl,
              "learn": learn_decl}

    # ---- specifications
    def spec(self):
        node, first, last = self.spec_or()
        kinds = self.kinds
        while kinds[self.i] == "ensuring":
            self.i += 1
            pred, _, last = self.atom()
            node = _node(ast.Ensuring, self.span(first, last), spec=node, pred=pred)
        return node, first, last

    def spec_or(self):
        node, first, last = self.spec_seq()
        kinds = self.kinds
        if kinds[self.i] != "or":
            return node, first, last
        parts = [node]
        while kinds[self.i] == "or":
            self.i += 1
            node, _, last = self.spec_seq()
            parts.append(node)
        return self.fold(ast.Choice, parts, first, last), first, last

    def spec_seq(self):
        node, first, last = self.spec_atom()
        kinds = self.kinds
        if kinds[self.i] != ";":
            return node, first, last
        parts = [node]
        while kinds[self.i] == ";":
            self.i += 1
            node, _, last = self.spec_atom()
            parts.append(node)
        return self.fold(ast.Sequence, parts, first, last), first, last

    def spec_atom(self):
        kind = self.kinds[self.i]
        first = self.i
        if kind == "achieve" or kind == "always":
            self.i += 1
            pred, _, last = self.atom()
            cls = ast.Achieve if kind == "achieve" else ast.Always
            return _node(cls, self.span(first, last), pred=pred), first, last
        if kind == "(":
            self.i += 1
            node, _, _ = self.spec()
            last = self.expect(")")
            return node, first, last
        if kind == "NAME":
            name = self.texts[first]
            self.i += 1
            indices = ()
            last = first
            if self.kinds[self.i] == "[":
                self.i += 1
                indices = self.exprs()
                last = self.expect("]")
            return (_node(ast.SpecRef, self.span(first, last), name=name, indices=indices),
                    first, last)
        if kind == "repeat":
            self.i += 1
            if self.kinds[self.i] == "NAME" and self.kinds[self.i + 1] == "in":
                var = self.texts[self.i]
                self.i += 2
                start, _, _ = self.expr()
                self.expect("..")
                stop, _, _ = self.expr()
                self.expect("{")
                body, _, _ = self.spec()
                last = self.expect("}")
                return (_node(ast.RepeatRange, self.span(first, last), var=var, start=start,
                              stop=stop, body=body), first, last)
            count, _, _ = self.expr()
            self.expect("{")
            body, _, _ = self.spec()
            last = self.expect("}")
            return (_node(ast.RepeatCount, self.span(first, last), count=count, body=body),
                    first, last)
        raise Fallback(kind)

    # ---- expressions
    # Precedence, loosest first: or, and, + -, * /, unary -.  ``expr`` parses the first
    # operand and returns at once when no binary operator follows (most expressions);
    # otherwise each level continues from the operand parsed so far.
    def expr(self):
        left = self.atom() if self.kinds[self.i] != "-" else self.factor()
        if self.kinds[self.i] in _BINARY:
            return self._or(self._and(self._arith(self._term(left))))
        return left

    def _or(self, left):
        kinds = self.kinds
        if kinds[self.i] != "or":
            return left
        node, first, last = left
        parts = [node]
        while kinds[self.i] == "or":
            self.i += 1
            node, _, last = self._and(self._arith(self._term(self.factor())))
            parts.append(node)
        return self.fold(ast.Or, parts, first, last), first, last

    def _and(self, left):
        kinds = self.kinds
        if kinds[self.i] != "and":
            return left
        node, first, last = left
        parts = [node]
        while kinds[self.i] == "and":
            self.i += 1
            node, _, last = self._arith(self._term(self.factor()))
            parts.append(node)
        return self.fold(ast.And, parts, first, last), first, last

    def _arith(self, left):
        kinds = self.kinds
        op = kinds[self.i]
        if op != "+" and op != "-":
            return left
        node, first, last = left
        while op == "+" or op == "-":
            self.i += 1
            right, _, last = self._term(self.factor())
            node = _node(ast.BinOp, self.span(first, last), op=op, left=node, right=right)
            op = kinds[self.i]
        return node, first, last

    def _term(self, left):
        kinds = self.kinds
        op = kinds[self.i]
        if op != "*" and op != "/":
            return left
        node, first, last = left
        while op == "*" or op == "/":
            self.i += 1
            right, _, last = self.factor()
            node = _node(ast.BinOp, self.span(first, last), op=op, left=node, right=right)
            op = kinds[self.i]
        return node, first, last

    def factor(self):
        if self.kinds[self.i] != "-":
            return self.atom()
        first = self.i
        self.i += 1
        operand, _, last = self.factor()
        span = self.span(first, last)
        if type(operand) is ast.Number:
            return _node(ast.Number, span, value=-operand.value), first, last
        return _node(ast.Neg, span, operand=operand), first, last

    def atom(self):
        i = self.i
        kinds = self.kinds
        kind = kinds[i]
        if kind == "NUMBER":
            self.i = i + 1
            text = self.texts[i]
            n = _new(ast.Number)
            d = n.__dict__
            d["value"] = float(text) if "." in text or "e" in text or "E" in text \
                else int(text)
            line = self.lines[i]
            d["span"] = _span(line, self.cols[i], line, self.ends[i])
            return n, i, i
        if kind == "NAME":
            nxt = kinds[i + 1]
            name = self.texts[i]
            if nxt == "(":
                self.i = i + 2
                args = () if kinds[i + 2] == ")" else self.args()
                last = self.i
                if kinds[last] != ")":
                    raise Fallback(")")
                self.i = last + 1
                n = _new(ast.Call)
                d = n.__dict__
                d["func"] = name
                d["args"] = args
                d["span"] = _span(self.lines[i], self.cols[i], self.lines[last], self.ends[last])
                return n, i, last
            if nxt == "[":
                self.i = i + 2
                indices = self.exprs()
                last = self.expect("]")
                return (_node(ast.Index, self.span(i, last), name=name, indices=indices),
                        i, last)
            self.i = i + 1
            n = _new(ast.Name)
            d = n.__dict__
            d["id"] = name
            line = self.lines[i]
            d["span"] = _span(line, self.cols[i], line, self.ends[i])
            return n, i, i
        if kind == "(":
            self.i = i + 1
            node, _, _ = self.expr()
            if kinds[self.i] != ",":
                last = self.expect(")")
                return node, i, last
            items = [node]
            while kinds[self.i] == ",":
                self.i += 1
                node, _, _ = self.expr()
                items.append(node)
            last = self.i
            if kinds[last] != ")":
                raise Fallback(")")
            self.i = last + 1
            n = _new(ast.Tuple)
            d = n.__dict__
            d["items"] = tuple(items)
            d["span"] = _span(self.lines[i], self.cols[i], self.lines[last], self.ends[last])
            return n, i, last
        if kind == "STRING":
            self.i = i + 1
            return _node(ast.String, self.span(i, i), value=self.texts[i][1:-1]), i, i
        raise Fallback(kind)

    def exprs(self) -> tuple:
        items = [self.expr()[0]]
        kinds = self.kinds
        while kinds[self.i] == ",":
            self.i += 1
            items.append(self.expr()[0])
        return tuple(items)

    def args(self) -> tuple:
        items = [self.arg()]
        kinds = self.kinds
        while kinds[self.i] == ",":
            self.i += 1
            items.append(self.arg())
        return tuple(items)

    def arg(self):
        i = self.i
        kinds = self.kinds
        if kinds[i] == "NAME" and kinds[i + 1] == "=":
            self.i = i + 2
            value, _, last = self.expr()
            name = self.texts[i]
        else:
            value, i, last = self.expr()
            name = None
        n = _new(ast.Arg)
        d = n.__dict__
        d["name"] = name
        d["value"] = value
        d["span"] = _span(self.lines[i], self.cols[i], self.lines[last], self.ends[last])
        return n


def parse_fast(source: str, max_nesting: int) -> ast.Module:
    """The AST of ``source``, or :class:`Fallback` where Lark must parse it (any error)."""
    try:
        return _Parser(source, max_nesting).module()
    except RecursionError:
        raise Fallback("recursion") from None
