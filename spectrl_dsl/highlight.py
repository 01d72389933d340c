"""A Pygments lexer for ``.spec`` files (SPECTRL), registered as the ``pygments.lexers``
entry point ``spectrl``:

    pygmentize -l spectrl examples/tower.spec          # or: pygmentize examples/tower.spec
    pygmentize -l spectrl -f html -O full -o tower.html examples/tower.spec

and in Markdown/Sphinx code blocks tagged ``spec`` or ``spectrl``. Its tokens follow the
grammar's terminals (``grammar/spectrl.lark``): the reserved words as keywords, the
catalogue's environments, predicates, regions and distributions as built-ins, numbers as
the grammar reads them (``0..7`` is ``0``, ``..``, ``7``), strings, ``#`` comments.
"""

from __future__ import annotations

from pygments.lexer import RegexLexer, words
from pygments.token import (Comment, Keyword, Name, Number, Operator, Punctuation, String,
                            Text, Whitespace)

from . import catalog
from .syntax.parser import RESERVED_WORDS

__all__ = ["SpectrlLexer"]

_DECLARATIONS = ("env", "const", "region", "pred", "spec", "task", "train", "test", "learn")
_BUILTINS = tuple(sorted({*catalog.ENVIRONMENTS, *catalog.PREDICATES, *catalog.REGIONS,
                          *catalog.DISTRIBUTIONS, "gym"}))


class SpectrlLexer(RegexLexer):
    """SPECTRL specifications of inductive tasks (spectrl_dsl's ``.spec`` files)."""

    name = "SPECTRL"
    aliases = ["spectrl", "spec"]
    filenames = ["*.spec"]
    mimetypes = ["text/x-spectrl"]

    tokens = {
        "root": [
            (r"[ \t\r\f\v]+", Whitespace),
            (r"\n", Whitespace),
            (r"#[^\n]*", Comment.Single),
            (r'"[^"\n]*"', String.Double),
            (words(_DECLARATIONS, suffix=r"\b"), Keyword.Declaration),
            (words(tuple(sorted(RESERVED_WORDS - set(_DECLARATIONS))), suffix=r"\b"), Keyword),
            (words(_BUILTINS, suffix=r"\b"), Name.Builtin),
            (r"\bi\b", Name.Builtin.Pseudo),  # the instance index
            (r"\d+(\.\d+)?([eE][+-]?\d+)?", Number),
            (r"[A-Za-z_][A-Za-z0-9_]*", Name),
            (r"\.\.|->|[-+*/]=|[-+*/=<>!]=?", Operator),
            (r"[()\[\]{},;]", Punctuation),
            (r".", Text),
        ],
    }
