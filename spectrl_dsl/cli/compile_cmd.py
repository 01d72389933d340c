"""``spectrlc compile FILE``: the IR JSON, the Graphviz drawing and a summary of a .spec file.

    spectrlc compile FILE [-o DIR] [--emit ir,dot,svg,png] [--instance I]
                          [--dump-ast] [--dump-ir]

Writes ``DIR/STEM.ir.json`` and ``DIR/STEM.dot`` (DIR defaults to
``build/``), and ``STEM.svg`` / ``STEM.png`` when Graphviz's ``dot`` is
installed (otherwise a one-line note; the exit status stays 0; a drawing of
more than ``render.LARGE_GRAPH_EDGES`` edges is laid out with ``nslimit=0``).  Prints the
number of vertices, edges and initial-to-final paths and the
instance-dependent parameters in closed form (on stderr with ``--dump-ast`` or
``--dump-ir``, whose dump is then all of stdout).  ``--instance I`` labels the
drawing with instance I's concrete predicates.  Spec errors propagate as
``SpecError`` (the ``spectrlc`` shell prints them and exits 1); a bad flag
value is a usage error (exit 2).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields, is_dataclass
from pathlib import Path

import click

from ..diagnostics import Diagnostic, Span, SpecError
from ..ir.build import build_ir
from ..ir.instantiate import instantiate
from ..ir.serialize import dump_json, dump_text
from ..pipeline import check_module_source, read_source, validate_instances
from ..render import to_pydot, write_outputs
from .common import EXIT_OK, UserError, traceback_option, write_text_atomic

__all__ = ["compile_command", "EMIT_CHOICES", "format_ast"]

EMIT_CHOICES = ("ir", "dot", "svg", "png")
_DEFAULT_EMIT = "ir,dot,svg,png"


def _parse_emit(ctx, param, value: str) -> tuple[str, ...]:
    items = tuple(dict.fromkeys(x.strip().lower() for x in value.split(",") if x.strip()))
    bad = [x for x in items if x not in EMIT_CHOICES]
    if bad or not items:
        raise click.BadParameter(
            f"{', '.join(repr(b) for b in bad) or 'nothing'} is not an output kind; "
            f"choose from {', '.join(EMIT_CHOICES)} (comma-separated)", ctx=ctx, param=param)
    return items


def format_ast(node, indent: int = 0) -> str:
    """An indented tree of an AST (``--dump-ast``): class names and fields, no spans."""
    pad = "  " * indent
    if is_dataclass(node):
        simple, nested = [], []
        for f in fields(node):
            if f.name == "span":
                continue
            value = getattr(node, f.name)
            if _is_tree(value):
                nested.append((f.name, value))
            else:
                simple.append(f"{f.name}={value!r}")
        head = f"{pad}{type(node).__name__}" + (f" {' '.join(simple)}" if simple else "")
        span = getattr(node, "span", None)
        if isinstance(span, Span) and span.line > 0:
            head += f"  @{span}"
        lines = [head]
        for name, value in nested:
            if isinstance(value, tuple):
                lines.append(f"{pad}  {name}:")
                lines.extend(format_ast(v, indent + 2) for v in value)
            else:
                lines.append(f"{pad}  {name}:")
                lines.append(format_ast(value, indent + 2))
        return "\n".join(lines)
    return f"{pad}{node!r}"


def _is_tree(value) -> bool:
    if is_dataclass(value):
        return True
    return isinstance(value, tuple) and any(is_dataclass(v) for v in value)


def _write_ir(ir, path: Path) -> Path:
    write_text_atomic(path, dump_json(ir))
    return path


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else (many or one + 's')}"


@click.command("compile")
@click.argument("file", type=click.Path(dir_okay=True, path_type=Path))
@click.option("-o", "--out-dir", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("build"), show_default=True, help="Directory for the outputs.")
@click.option("--emit", default=_DEFAULT_EMIT, show_default=True, callback=_parse_emit,
              help="Outputs to write, comma-separated: ir (STEM.ir.json), dot, svg, png.")
@click.option("--instance", "instance_index", type=click.IntRange(min=0), default=None,
              metavar="I", help="Label the drawing with instance I's concrete predicates.")
@click.option("--dump-ast", is_flag=True, help="Print the AST.")
@click.option("--dump-ir", is_flag=True, help="Print the IR as text.")
@traceback_option
def compile_command(file: Path, out_dir: Path, emit: tuple[str, ...], instance_index: int | None,
                    dump_ast: bool, dump_ir: bool) -> int:
    """Compile FILE to its abstract-graph IR (JSON) and a Graphviz drawing.

    A drawing of more than 1,000 edges is laid out faster, with Graphviz's
    nslimit=0 (a vertex may sit at one side of its rank instead of centred
    between its neighbours); STEM.dot is the same at every size.
    """
    name = str(file)
    source = read_source(file)
    module = check_module_source(source, name)
    if dump_ast:
        click.echo(format_ast(module))
    try:
        ir = build_ir(module, source=source, filename=name)
    except RecursionError:  # pragma: no cover - build_ir turns it into E006 itself
        raise SpecError([Diagnostic("E006", "specification nested too deeply to compile",
                                    Span.point(1, 1))], source, name) from None
    if dump_ir:
        click.echo(dump_text(ir), nl=False)
    validate_instances(ir, source, name)
    instance = instantiate(ir, instance_index) if instance_index is not None else None

    stem = file.name[:-5] if file.name.endswith(".spec") else file.stem
    written: list[Path] = []
    note = None
    try:
        if emit:
            out_dir.mkdir(parents=True, exist_ok=True)
        drawing = [f for f in emit if f in ("dot", "svg", "png")]
        with ThreadPoolExecutor(max_workers=1) as pool:
            # the IR JSON is written while Graphviz lays the drawing out (in its own process)
            ir_written = pool.submit(_write_ir, ir, out_dir / f"{stem}.ir.json") if "ir" in emit else None
            if drawing:
                paths, note = write_outputs(to_pydot(ir, instance=instance), out_dir, stem, drawing)
            if ir_written is not None:
                written.append(ir_written.result())
            if drawing:
                written.extend(paths)
    except OSError as err:
        raise UserError(f"cannot write to {out_dir}: {err.strerror or err}") from None

    # With --dump-ast/--dump-ir stdout is the dump alone (to pipe or diff): the summary
    # goes to stderr.
    def say(text: str) -> None:
        click.echo(text, err=dump_ast or dump_ir)

    env = ir.env.name + (f'("{ir.env.gym_id}")' if ir.env.gym_id else "")
    paths_n = ir.path_count()
    say(f"{name}: task {ir.name} on {env}: {_count(len(ir.vertices), 'vertex', 'vertices')}, "
        f"{_count(len(ir.edges), 'edge')}, {ir.path_count_text()} "
        f"path{'' if paths_n == 1 else 's'} "
        f"from {ir.initial} to {', '.join(ir.finals)}")
    params = ir.instance_parameters()
    if params:
        say("instance-dependent parameters:")
        width = min(max(len(label) for label, _ in params), 30)
        for label, text in params:
            say(f"  {label:<{width}} = {text}")
    else:
        say("no instance-dependent parameters")
    if instance is not None:
        say(f"drawing labelled with instance {instance.index}")
    if written:
        say("wrote " + ", ".join(str(p) for p in written))
    if note:
        say(f"note: {note}")
    return EXIT_OK
