"""The abstract graph as a Graphviz drawing (pydot), optionally with learned guards and paths.

``to_pydot(ir, overlay=None, instance=None)`` builds the drawing by hand (not
networkx's ``nx_pydot``, which stringifies every attribute): node ids ``n0``,
``n1``, ... (a ``:`` in an id would be read as a port), all text in labels.

* the initial vertex is drawn bold with a grey fill and the initial
  distribution in its label; final vertices get a double border
  (``peripheries=2``) and the safety they must keep;
* each vertex is labelled with its region predicate, each edge with its
  target and safety (``true`` safety is left out);
* labels are symbolic (``source[7 - i]``) by default; with ``instance`` (an
  ``ir.instantiate.Instance``) they show that instance's concrete predicates;
* an :class:`Overlay` adds what the GenRL backend learns: a guard per vertex
  (text) and, per instance, the chosen path (coloured, thicker edges; a legend
  in the graph label), plus optional notes per edge (e.g. success rates).

``write_outputs(dot, out_dir, stem, formats)`` writes ``STEM.dot`` and, when
Graphviz's ``dot`` program is installed, ``STEM.svg`` / ``STEM.png``;
otherwise it returns a one-line note on how to get them.  A drawing of more
than ``LARGE_GRAPH_EDGES`` edges is laid out with ``nslimit=0`` (see
:func:`layout_flags`); ``STEM.dot`` itself is the same at every size.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import pydot

from . import values
from .ir.graph import TaskIR, vertex_index
from .ir.terms import dist_str, pred_str

__all__ = ["Overlay", "to_pydot", "write_outputs", "concrete_pred_str", "concrete_dist_str",
           "PATH_COLORS", "TRAIN_COLORS", "UNSEEN_COLORS", "WRAP", "LARGE_GRAPH_EDGES",
           "layout_flags"]

#: Colours of the chosen paths, in the order of ``Overlay.paths``.
PATH_COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
               "#17becf")
#: ``(colour, name)`` of the paths of training instances: blues, as ``spectrl plot`` draws
#: training instances (``plots.TRAIN_COLOR`` first); unseen instances in reds.
TRAIN_COLORS = (("#1f4fd1", "blue"), ("#6baed6", "light blue"), ("#08306b", "dark blue"),
                ("#17becf", "cyan"))
UNSEEN_COLORS = (("#d62728", "red"), ("#ff9896", "light red"), ("#67000d", "dark red"),
                 ("#ff7f0e", "orange"))
#: Label lines are wrapped at this many characters.
WRAP = 44
_FONT = "Helvetica"
#: Above this many edges the images are laid out with Graphviz's ``nslimit=0``
#: (:func:`layout_flags`).
LARGE_GRAPH_EDGES = 1000


@dataclass(frozen=True)
class Overlay:
    """What to draw on top of the abstract graph.

    ``guards``: ``(vertex id, text)`` pairs, e.g. ``("v0", "i <= 4 -> v1 else v2")``;
    ``paths``: ``(label, vertex ids)`` pairs, e.g. ``("instance 2", ("v0", "v1", "v3"))``;
    ``edge_notes``: ``((source, dest), text)`` pairs, e.g. success probabilities;
    ``title``: a line above the legend;
    ``path_colors``: ``(colour, name)`` of each path (default: ``PATH_COLORS`` in turn).
    """

    guards: tuple[tuple[str, str], ...] = ()
    paths: tuple[tuple[str, tuple[str, ...]], ...] = ()
    edge_notes: tuple[tuple[tuple[str, str], str], ...] = ()
    title: str | None = None
    path_colors: tuple[tuple[str, str], ...] = ()

    def color(self, k: int) -> tuple[str, str]:
        if k < len(self.path_colors):
            return self.path_colors[k]
        return PATH_COLORS[k % len(PATH_COLORS)], _color_name(k)

    def guard(self, vid: str) -> str | None:
        return next((t for v, t in self.guards if v == vid), None)


# --------------------------------------------------------------------------- concrete text


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:.6g}"


def _concrete_value(v) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(_num(x) for x in v) + ")"
    if isinstance(v, values.Box):
        return f"box({_concrete_value(v.lo)}, {_concrete_value(v.hi)})"
    if isinstance(v, values.Ball):
        return f"ball({_concrete_value(v.center)}, {_num(v.radius)})"
    return _num(v)


def concrete_pred_str(p: values.Pred) -> str:
    """Text of a concrete predicate: ``reach((5.5, 8), 1) and avoid(box((1, 3), (5, 5)))``."""
    if isinstance(p, values.TrueP):
        return "true"
    if isinstance(p, values.Atom):
        args = ", ".join(_concrete_value(v) for _, v in p.args if v is not None)
        return f"{p.kind}({args})"
    op = "and" if isinstance(p, values.AndP) else "or"
    parts = []
    for side in (p.left, p.right):
        text = concrete_pred_str(side)
        if isinstance(side, (values.AndP, values.OrP)) and type(side) is not type(p):
            text = f"({text})"
        parts.append(text)
    return f" {op} ".join(parts)


def concrete_dist_str(d: values.Dist) -> str:
    if isinstance(d, values.Uniform):
        return f"uniform({_concrete_value(d.box)})"
    if isinstance(d, values.Normal):
        return f"normal({_concrete_value(d.mean)}, {_num(d.std)}, trunc = {_num(d.trunc)})"
    return "the environment's default"


# --------------------------------------------------------------------------- labels


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\")


def _lines(text: str, prefix: str = "") -> list[str]:
    wrapped = textwrap.wrap(prefix + text, WRAP, subsequent_indent="  ",
                            break_long_words=True, break_on_hyphens=False) or [prefix]
    return wrapped


def _label(lines: Iterable[str]) -> str:
    return "\\n".join(_escape(line) for line in lines)


def _node_id(vid: str) -> str:
    return f"n{vertex_index(vid)}"


def to_pydot(ir: TaskIR, overlay: Overlay | None = None, instance=None) -> pydot.Dot:
    """The drawing of ``ir`` (see the module docstring); ``instance`` gives concrete labels."""
    overlay = overlay or Overlay()
    graph = pydot.Dot(graph_name=_safe_name(ir.name), graph_type="digraph", rankdir="LR",
                      fontname=_FONT, fontsize="12", nodesep="0.4", ranksep="0.7",
                      labelloc="t")
    graph.set_node_defaults(fontname=_FONT, fontsize="10", shape="box", style="rounded")
    graph.set_edge_defaults(fontname=_FONT, fontsize="9", color="#444444")
    concrete = instance is not None
    memo: dict = {}  # terms.Memo: each shared expression printed once

    def region(vid):
        if concrete:
            return concrete_pred_str(instance.vertex(vid).region)
        return pred_str(ir.vertex(vid).region, memo=memo)

    def keeps(vid):
        if concrete:
            return concrete_pred_str(instance.vertex(vid).final_safety)
        return pred_str(ir.vertex(vid).final_safety, memo=memo)

    for v in ir.vertices:
        attrs: dict[str, str] = {}
        head = v.id
        lines: list[str] = []
        if v.id == ir.initial:
            head += " (initial)"
            init = concrete_dist_str(instance.init) if concrete else dist_str(ir.init, memo)
            lines += _lines(init, "init ")
            attrs.update(style="rounded,filled,bold", fillcolor="#eeeeee", penwidth="2")
        else:
            lines += _lines(region(v.id))
        if v.final:
            head += " (final)"
            attrs["peripheries"] = "2"
            safety = keeps(v.id)
            if safety != "true":
                lines += _lines(safety, "keep ")
        guard = overlay.guard(v.id)
        if guard is not None:
            lines += _lines(guard, "guard ")
            attrs["color"] = "#8c564b"
        graph.add_node(pydot.Node(_node_id(v.id), label=_label([head] + lines), **attrs))

    on_path: dict[tuple[str, str], list[int]] = {}
    for k, (_, path) in enumerate(overlay.paths):
        for u, w in zip(path, path[1:]):
            on_path.setdefault((u, w), []).append(k)
    notes = dict(overlay.edge_notes)
    for e in ir.edges:
        if concrete:
            ie = instance.edge(e.source, e.dest)
            target, safety = concrete_pred_str(ie.target), concrete_pred_str(ie.safety)
        else:
            target, safety = pred_str(e.target, memo=memo), pred_str(e.safety, memo=memo)
        lines = _lines(target, "reach ")
        if safety != "true":
            lines += _lines(safety, "safe ")
        if e.key in notes:
            lines += _lines(notes[e.key])
        attrs = {"label": _label(lines)}
        paths = on_path.get(e.key)
        if paths:
            attrs["color"] = ":".join(overlay.color(k)[0] for k in paths)
            attrs["penwidth"] = "2.5"
        graph.add_edge(pydot.Edge(_node_id(e.source), _node_id(e.dest), **attrs))

    title = [f"task {ir.name}" + (f", instance {instance.index}" if concrete else "")]
    if overlay.title:
        title.append(overlay.title)
    for k, (label, path) in enumerate(overlay.paths):
        title.append(f"{label}: {' -> '.join(path)} ({overlay.color(k)[1]})")
    graph.set_label(_label(title))
    return graph


_COLOR_NAMES = ("red", "blue", "green", "purple", "orange", "brown", "pink", "cyan")


def _color_name(k: int) -> str:
    return _COLOR_NAMES[k % len(_COLOR_NAMES)]


def _safe_name(name: str) -> str:
    return name if name.isidentifier() else "task"


# --------------------------------------------------------------------------- files


def layout_flags(dot: pydot.Dot) -> list[str]:
    """Extra ``dot`` command-line flags for laying ``dot`` out: none up to ``LARGE_GRAPH_EDGES``.

    Above it, ``-Gnslimit=0``: Graphviz's network simplex for the x coordinates
    (across the ranks, as ``rankdir=LR`` draws them) then stops at its first
    feasible solution and skips the balancing pass that centres a node between
    its neighbours, which Graphviz 2.43 runs in time quadratic in the size of a
    long chain (8 of the 9 CPU seconds of a 4,000-edge drawing; 1 s without it).
    The ranks, the order within a rank and the edges are laid out as before; a
    node may sit at one side of its rank rather than centred.  The flag goes on
    the command line only: ``STEM.dot`` is the same drawing at every size
    (``dot -Tsvg STEM.dot`` lays it out balanced, taking the time).
    """
    if len(dot.get_edge_list()) > LARGE_GRAPH_EDGES:
        return ["-Gnslimit=0"]
    return []


def write_outputs(dot: pydot.Dot, out_dir: str | os.PathLike, stem: str,
                  formats: Sequence[str] = ("dot", "svg")) -> tuple[list[Path], str | None]:
    """Write ``STEM.dot`` (always) and the other ``formats`` (svg, png) with Graphviz.

    Returns the paths written and a one-line note when Graphviz's ``dot`` is
    not installed (the images are then skipped) or failed, else None.  A
    drawing of more than ``LARGE_GRAPH_EDGES`` edges is laid out with
    :func:`layout_flags` (``-Gnslimit=0``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dot_path = out / f"{stem}.dot"
    dot_path.write_text(dot.to_string(), encoding="utf-8")
    written = [dot_path]
    images = [f for f in formats if f in ("svg", "png")]
    if not images:
        return written, None
    exe = shutil.which("dot")
    if exe is None:
        return written, (f"Graphviz is not installed, so no {'/'.join(images)} was written: "
                         f"`apt-get install graphviz`, then `dot -T{images[0]} {dot_path} "
                         f"-o {out / (stem + '.' + images[0])}`")
    # One dot process lays the graph out once and renders every format from that layout
    # (``dot -Tsvg -o a.svg -Tpng -o a.png``: the same files as one process per format, at
    # the cost of one layout, which is nearly all of it for a large graph).
    targets = [out / f"{stem}.{fmt}" for fmt in images]
    command = [exe] + layout_flags(dot)
    for fmt, target in zip(images, targets):
        command += [f"-T{fmt}", "-o", str(target)]
    proc = subprocess.run(command + [str(dot_path)], capture_output=True, text=True,
                          timeout=120 * len(images))
    if proc.returncode != 0:
        msg = (proc.stderr.strip().splitlines() or ["unknown error"])[0]
        return written, f"Graphviz failed on {dot_path} ({msg}); the .dot file is written"
    written.extend(targets)
    return written, None
