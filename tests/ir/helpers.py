"""Shared helpers of the IR tests: compile .spec text without the checker."""

from __future__ import annotations

from spectrl_dsl.ir.build import build_ir
from spectrl_dsl.syntax.parser import parse

CAR = "env car2d\n"


def compile_text(body: str, filename: str = "<test>"):
    """Parse and build (the checker is tested elsewhere; the builder must stand alone)."""
    has_env = any(line.startswith("env") for line in body.splitlines())
    source = body if has_env else CAR + body
    return build_ir(parse(source, filename), source=source, filename=filename)


def task(spec: str, extra: str = "", decls: str = "") -> str:
    """A car2d file with predicates a..h and the given spec and task items."""
    preds = "".join(f"pred {n} = reach(({k}, {k}), 1)\n" for k, n in enumerate("abcdefgh"))
    return f"{CAR}{preds}{decls}task t {{\n  spec {spec}\n{extra}}}\n"


def shape(ir):
    """(edges as (source, dest) pairs, finals) of an IR."""
    return [e.key for e in ir.edges], list(ir.finals)
