"""The compile pipeline: read -> parse -> check -> build IR.

Phases, each a function of its own:

1. ``read_source(path)``      file bytes -> text (missing file, directory, not UTF-8: E004/E005)
2. ``syntax.parser.parse``    text -> AST (syntax errors E001-E006)
3. ``check.check_module``     AST -> every semantic error at once (E1xx-E5xx)
4. ``ir.build.build_ir``      checked AST -> abstract-graph IR, symbolic in the instance index
5. ``validate_instances``     every training instance and every listed test instance
                              instantiates (E601-E603 name the instance and the rule)
6. ``probe_environment``      (``check_source`` only) the environment of the first training
                              instances steps without overflowing (E513), as ``spectrl
                              run`` checks before training

``compile_source`` runs 2-5 and ``check_source`` 2-6 (so ``spectrlc check``
reports every static error ``compile`` or training would meet: the checker's
own, then the builder's and the instances', then the environment probe's);
``check_module_source`` runs 2-3 only.  All raise ``SpecError`` carrying all diagnostics of the first
phase that failed.  The cyclic garbage collector is paused while they run
(``gc_pause``; it is restored after).  Pure: no global state, no torch (a ``gym("Id")``
environment is made once by the checker, ``check.gym_info``, to read its
spaces and parameters); the probe steps the environments of ``spectrl_dsl.envs``
(numpy), imported by the probe alone.
"""

from __future__ import annotations

import math
import re
from itertools import islice
from pathlib import Path

from .catalog import MAX_INSTANCE_INDEX
from .check import check_module
from .diagnostics import NO_SPAN, Diagnostic, Span, SpecError
from .gc_pause import paused
from .ir.build import build_ir
from .ir.instantiate import check_instance, instance_exprs, instantiate
from .syntax import ast
from .syntax.parser import parse

__all__ = ["read_source", "decode_source", "check_source", "check_module_source",
           "compile_source", "compile_file", "validate_instances", "environment_problem",
           "probe_environment", "MAX_SOURCE_BYTES"]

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
    """Bytes -> text: UTF-8 (a BOM is allowed); NUL bytes and other encodings are E005.
    A lone CR ends a line like LF does (CR-only files read as lines)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise SpecError([Diagnostic("E005", "the file is not UTF-8 text "
                                    f"(invalid byte 0x{data[err.start]:02x})",
                                    Span.point(line, col),
                                    help="save the file as UTF-8")], "", filename) from None
    if "\r" in text:
        # Old-Mac line endings (a CR alone) end lines too; CRLF is left to the parser.
        text = re.sub(r"\r(?!\n)", "\n", text)
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        col = nul - (text.rfind("\n", 0, nul) + 1) + 1
        raise SpecError([Diagnostic("E005", "the file contains a NUL byte: not a text file",
                                    Span.point(line, col))], text, filename)
    return text


def check_source(source: str, filename: str = "<input>", probe: bool = True) -> ast.Module:
    """Every static error of .spec text: parse, check, build the IR, validate its
    instances and (``probe``) probe its environment as ``spectrl run`` does before
    training; return the checked AST or raise ``SpecError``.

    The probe steps the environment ``horizon`` times (milliseconds for the examples);
    ``probe=False`` leaves it out (the front end's fuzz tests, which mutate settings).
    """
    with paused():
        module = check_module_source(source, filename)
        ir = _build_and_validate(module, source, filename)
    if probe:
        probe_environment(ir, source, filename)
    return module


def check_module_source(source: str, filename: str = "<input>") -> ast.Module:
    """Parse and check only (phases 2-3); the checked AST or ``SpecError`` with every error."""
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
    with paused():
        return _build_and_validate(check_module_source(source, filename), source, filename)


def _build_and_validate(module: ast.Module, source: str, filename: str):
    try:
        ir = build_ir(module, source=source, filename=filename)
    except RecursionError:
        raise SpecError([Diagnostic("E006", "specification nested too deeply to compile",
                                    Span.point(1, 1))], source, filename) from None
    validate_instances(ir, source, filename)
    return ir


#: At most this many instances of a set are instantiated by ``validate_instances``.
MAX_VALIDATED = 2000


def _sample_instances(indices: list[int]) -> list[int]:
    """All indices of a small set; of a huge one, the first half of the budget and an even
    spread over the rest that includes the last index."""
    if len(indices) <= MAX_VALIDATED:
        return indices
    half = MAX_VALIDATED // 2
    rest = indices[half:]
    step = (len(rest) - 1) / (half - 1)
    return indices[:half] + [rest[round(k * step)] for k in range(half)]


def _listed_note(i: int, label: str, instances) -> str:
    keyword = "train" if label == "training" else "test"
    default = " (the default)" if instances.span == NO_SPAN else ""
    return f"instance {i} is in `{keyword} {instances}`{default}"


def validate_instances(ir, source: str | None = None, filename: str = "<input>") -> None:
    """Check every training instance and every listed (finite) test instance.

    Each is checked as ``instantiate`` would (``ir.instantiate.check_instance``:
    the instance checks, then each distinct expression evaluated once), without
    building the instance.

    An instance the update rules take out of range (a family index below 0, a
    mass no longer > 0) is an error here, at compile time, rather than at
    training time.  Open test ranges (``test 8..``) end where the rules stop
    being valid: their instances are not checked; a closed set of more than
    ``MAX_VALIDATED`` instances is checked on a sample that includes its last
    index.  Reports the first failing
    instance of each set, with the note that says which set it belongs to.
    """
    diagnostics: list[Diagnostic] = []
    for label, instances in (("training", ir.train), ("test", ir.test)):
        top = max((max(a, a if b is None else b) for a, b in instances.ranges), default=0)
        if top > MAX_INSTANCE_INDEX:
            diagnostics.append(Diagnostic(
                "E601", f"{label} instance {top} is beyond the largest instance index, "
                        f"{MAX_INSTANCE_INDEX}", instances.span,
                help="instance indices are bounded so that every listed instance can be "
                     "built and checked"))
    if diagnostics:
        raise SpecError(diagnostics, source if source is not None else ir.source or "", filename)
    exprs = instance_exprs(ir)
    for label, instances in (("training", ir.train), ("test", ir.test)):
        closed = [i for i in instances.indices()
                  if any(start <= i and stop is not None and i <= stop
                         for start, stop in instances.ranges)]
        for i in _sample_instances(closed):
            try:
                check_instance(ir, i, exprs)
            except SpecError as err:
                for d in err.diagnostics:
                    diagnostics.append(Diagnostic(
                        d.code, d.message.replace(f"instance {i} ", f"{label} instance {i} ", 1),
                        d.span, d.help, d.severity,
                        d.notes + (_listed_note(i, label, instances),)))
                break
    if diagnostics:
        raise SpecError(diagnostics, source if source is not None else ir.source or "", filename)


def compile_file(path: str | Path):
    """``compile_source`` of a file's text."""
    return compile_source(read_source(path), str(path))


# --------------------------------------------------------------------------- environment probe


#: Larger observations overflow the policies' float32 inputs (3.4e38) or their squares
#: in the normaliser; no physical quantity of the environments comes near.
_MAX_OBSERVATION = 1e30


def environment_problem(ir, instances, steps: int, rows: int = 8, seed: int = 0) -> str | None:
    """Why the environment cannot be trained or evaluated on ``instances``, or None.

    A quick probe before training: each instance's parameters must be finite,
    and ``rows`` states from its initial distribution, stepped ``steps`` times
    under random actions in [-1, 1], must stay finite. ``env cartpole(length =
    1e300)`` passes the checker (the length is positive) but overflows in the
    first steps: without the probe, inf reaches the observation normaliser.
    Observations beyond ``1e30`` count as overflowed.
    """
    # The backend, numpy and the environments (which register themselves in gymnasium),
    # is imported by the probe alone: parsing, formatting, explaining and compiling a spec
    # never need it (at the top, it doubled the CPU time of ``spectrlc fmt``).
    import numpy as np

    from .envs import EnvError, make_env

    rng = np.random.default_rng(seed)
    env = None
    for i in instances:
        inst = instantiate(ir, int(i))
        bad = sorted(k for k, v in inst.params.items() if not math.isfinite(float(v)))
        if bad:
            return f"instance {i}: the environment parameter {bad[0]} is not finite"
        shown = ", ".join(f"{k} = {v:g}" for k, v in sorted(inst.params.items()))
        if env is None:
            try:
                env = make_env(ir.env.name, inst.params, ir.env.gym_id)
            except EnvError:
                return None  # training reports it, with its own message
        with np.errstate(all="ignore"):
            try:  # a gym environment validates an instance's reset parameters here
                states = env.reset(rng, inst.init, n=rows, params=inst.params)
            except EnvError as err:
                return f"instance {i}: {err}"
            for t in range(steps + 1):
                obs = env.observe(states, inst.params)
                if not (np.isfinite(states).all() and np.isfinite(obs).all()
                        and np.abs(obs).max(initial=0.0) <= _MAX_OBSERVATION):
                    return (f"instance {i}: the environment's observations overflow after "
                            f"{t} step(s) (inf, nan or beyond {_MAX_OBSERVATION:g}; "
                            f"{ir.env.name} with {shown}); are the parameters physically "
                            f"sensible?")
                if t < steps:
                    actions = rng.uniform(-1, 1, size=(rows, env.action_dim))
                    states = env.step(states, actions, rng, inst.params)
    return None


#: How many training instances (the first ones) the probe steps.
PROBED_INSTANCES = 8


def probe_environment(ir, source: str | None = None, filename: str = "<input>",
                      steps: int | None = None) -> None:
    """Phase 6: :func:`environment_problem` on the first training instances for ``steps``
    (default: the ``horizon`` learn setting); a problem is ``SpecError`` E513 at the
    ``env`` line. ``spectrl run`` makes the same probe (with its ``--set`` overrides)."""
    steps = int(ir.learn.get("horizon", 0)) if steps is None else steps
    problem = environment_problem(ir, tuple(islice(iter(ir.train), PROBED_INSTANCES)), steps)
    if problem:
        raise SpecError([Diagnostic("E513", f"the environment cannot be trained: {problem}",
                                    ir.env.span,
                                    help="change the environment's parameters (or the "
                                         "update_env rules) to physically sensible values")],
                        source if source is not None else ir.source or "", filename)
