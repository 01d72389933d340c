"""The training methods: one registry, one module per method, one protocol.

Algorithm 1 (``learn/genrl.py``) is one loop: vertex order, start pools, edge
measurements, best paths and guards are the same for every method. What a method
changes is how an edge's policies are learned and how each instance's policy is
generated from them: an :class:`~spectrl_dsl.learn.methods.protocol.EdgeMethod`
(``learn/methods/protocol.py``). Each method is a module of this package with a
``create(name) -> EdgeMethod``:

* ``genrl`` (``genrl.py``): the paper's base policy and kappa coefficients per edge;
* ``genrl-ir`` (``genrl_ir.py``): one policy per edge that reads each instance's own
  predicates (goal and obstacle vectors from the IR);
* ``planner`` (``planner.py``): no learning; a fixed rule drives at each edge's waypoint
  (the zero-learning row beside every learned one);
* ``base1``, ``base2``, ``base3`` (``baselines.py``): the paper's baselines, one policy
  per edge for every instance.

A new method is a module here and one :class:`Method` line in :data:`REGISTRY`.

:data:`REGISTRY` is the one list of methods: the command line (``--method``, ``spectrl
bench --methods``), the suite (``spectrl_dsl.suite``), the public API
(``spectrl_dsl.api.METHODS``) and the artifact writer (``generator.train_to_artifact``)
read it. It imports nothing (``spectrl --help`` lists the methods without torch); a
method's module is imported by :func:`load`, only from this table's fixed module
names, never from a name read from a file or an artifact (an artifact's ``method`` is
recorded, never looked up as a module).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["Method", "REGISTRY", "DEFAULT_METHOD", "METHODS", "get", "load", "create",
           "help_text", "resume_problem"]


@dataclass(frozen=True)
class Method:
    """A training method: its name, module and properties (what the CLI, the suite, the
    API and the artifact writer need to know without importing it)."""

    name: str
    #: the module that implements it (in this package): ``create(name) -> EdgeMethod``
    module: str
    #: one line: what it learns (``--method``'s help)
    summary: str
    #: ``genrl``: Algorithm 1's kappa-polynomial generators (the run reports each edge's
    #: kappa template); ``baseline``: one policy per edge for every instance; ``planner``:
    #: no learned policy
    family: str
    #: an interrupted run writes a checkpoint and ``--resume`` continues it
    checkpoints: bool
    #: the paper's column ``spectrl bench`` sets beside it (None: none)
    paper: str | None
    #: learn settings the method fixes, whatever the spec says (the artifact records them)
    fixed_settings: tuple[tuple[str, object], ...] = ()
    #: how ``spectrl eval`` names its artifacts after ``method NAME, ``; ``{observation}``:
    #: what the edge policies observe (the artifact's observation layout)
    note: str | None = None


#: Every method, in the order ``spectrl bench`` lists them (the paper's first).
REGISTRY: dict[str, Method] = {m.name: m for m in (
    Method("genrl", "spectrl_dsl.learn.methods.genrl",
           "the paper's GenRL (kappa-polynomials)",
           family="genrl", checkpoints=True, paper="genrl",
           note="the paper's kappa-polynomials"),
    Method("genrl-ir", "spectrl_dsl.learn.methods.genrl_ir",
           "edge policies that observe each instance's own predicates (goal and obstacle "
           "vectors from the IR)",
           family="genrl", checkpoints=True, paper="genrl",
           note="policies observe {observation}"),
    Method("planner", "spectrl_dsl.learn.methods.planner",
           "zero learning: drive at each edge's target (around its avoided boxes) by a fixed "
           "rule of the environment's action (car2d, inertia_car, arm2link)",
           family="planner", checkpoints=False, paper=None, fixed_settings=(("degree", 0),),
           note="no learned parameter: a fixed rule on {observation}"),
    Method("base1", "spectrl_dsl.learn.methods.baselines",
           "a baseline of the paper: one policy per edge for all instances, updated per "
           "instance in turn",
           family="baseline", checkpoints=False, paper="base1", fixed_settings=(("degree", 0),)),
    Method("base2", "spectrl_dsl.learn.methods.baselines",
           "a baseline of the paper: one policy per edge for all instances, on the "
           "softmin over instances",
           family="baseline", checkpoints=False, paper="base2", fixed_settings=(("degree", 0),)),
    Method("base3", "spectrl_dsl.learn.methods.baselines",
           "base2 with the instance index as an input",
           family="baseline", checkpoints=False, paper="base3", fixed_settings=(("degree", 0),)),
)}

#: The default method of ``spectrl run``/``train`` and of ``spectrl_dsl.train``: the one
#: that generalised best over the whole suite (docs/results.md).
DEFAULT_METHOD = "genrl-ir"

#: The methods, the default first (``--method``'s choices, ``spectrl_dsl.api.METHODS``).
METHODS: tuple[str, ...] = (DEFAULT_METHOD, *(n for n in REGISTRY if n != DEFAULT_METHOD))


def get(name: str) -> Method:
    """The method called ``name``; ``ValueError`` for another name."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown training method {name!r} (methods: {', '.join(METHODS)})") \
            from None


def load(name: str):
    """The module of method ``name`` (imported now: torch and the learners)."""
    return importlib.import_module(get(name).module)


def create(name: str):
    """A fresh :class:`~spectrl_dsl.learn.methods.protocol.EdgeMethod` of method ``name``."""
    return load(name).create(name)


def help_text() -> str:
    """``--method``'s help: every method's summary, the default first."""
    return "; ".join(f"{name}: {REGISTRY[name].summary}" for name in METHODS) + "."


def resume_problem(name: str) -> str | None:
    """Why ``--resume`` cannot continue a training with method ``name`` (None: it can)."""
    method = get(name)
    if method.checkpoints:
        return None
    return (f"--resume continues a GenRL training; the {method.family} {name} keeps no "
            f"checkpoint (train it again without --resume)")
