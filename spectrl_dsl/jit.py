"""Compiled per-row kernels (numba) for work that numpy or torch runs as many small array
passes: the acrobot's, the pendulum's, car2d's and the arm's dynamics, the acrobot's,
the pendulum's and the arm's observations, a policy layer of fan-in 1-2, a
policy layer of up to 32 outputs (the chain layer), and genrl-ir's waypoint, goal frame
and car action.

The acrobot's RK4 step is about 150 numpy calls on arrays of a few hundred to a few
thousand rows: most of its time is the calls' own cost, not the arithmetic.  A kernel
here runs the same formulas one row at a time in one compiled loop, with the same
operations in the same order, so its results are the same bits as the numpy form it
replaces (``tests/test_jit.py`` compares them on random states):

* no ``fastmath``: LLVM may not reassociate, contract to FMA or use reciprocals (the
  chain layer calls ``llvm.fma`` itself where the product it replaces, MKL's, fuses, and
  runs only where a check on this machine finds that product's bits);
* ``math.cos``/``math.sin`` call the C library's ``cos``/``sin``, which numpy's float64
  loops call too on this platform; a kernel is used only where that holds (checked once,
  :func:`kernels`), and never with Intel's SVML (numba would use its vector functions);
  ``math.atan2`` likewise, checked on its own (:attr:`_Kernels.exact_atan2`: numpy has a
  SIMD ``arctan2`` on CPUs with AVX-512), for the one kernel that calls it.

Only a NaN's payload may differ (numpy and LLVM choose different NaNs for ``inf - inf``);
every NaN stays a NaN.

``kernels()`` is ``None`` where numba is missing, where the checks above fail, or with
``SPECTRL_JIT=0`` in the environment; the callers then run their numpy form, which stays
the reference.  A kernel is compiled for one signature, while a Ctrl-C waits
(:class:`_Kernels`); nothing is cached on disk, so no file is ever loaded as code.

A compile costs about half a second to a second and a half (and numba's import and start-up
as much again, once), more than many runs' numpy forms take in all: ``spectrl eval`` of
choice's ten instances spends about 0.1 s in its four kernels and would spend 4.5 s
compiling them.  So a caller asks :func:`kernel` for a kernel at every call and runs the
numpy form (through :func:`numpy_form`, which times it) while it gets ``None``; a kernel is
compiled once its numpy form has taken :data:`COMPILE_AFTER_S` in this process (ski
rental: a run never spends more than about twice what the better of the two choices
would have cost), or up front by :func:`compile_for`, which training calls before it forks
its workers (they inherit the kernels; a training is long), and which shares three or more
compiles with a forked helper that sends back the machine code (:func:`_compile_beside`).
The two forms give the same bits, so when a kernel starts to run changes no result.  The
module imports numpy only (numba only once a kernel is to be compiled), so the policy code
uses it without importing the environments, and a run that compiles nothing never imports
numba.
"""

from __future__ import annotations

import functools
import math
import os
import time

import numpy as np

from spectrl_dsl import interrupts

__all__ = ["kernels", "kernel", "numpy_form", "compile_for", "compile_ahead", "cancel_ahead",
           "row_values", "COMPILE_AFTER_S", "CHAIN_LAYER_COLUMNS"]

#: Seconds of a kernel's numpy form in one process after which the kernel is compiled
#: (about one compile's cost; see the module's docstring).
COMPILE_AFTER_S = 0.5

_state: dict = {}
_spent: dict[str, float] = {}   # seconds of each kernel's numpy form in this process
_UNLOADED = object()


def kernels():
    """The compiled kernels (:class:`_Kernels`, each compiled on its first use), or ``None``
    to use numpy."""
    if "kernels" not in _state:
        with interrupts.shielded():   # numba's import runs code a Ctrl-C must not cut
            _state["kernels"] = _load()
    return _state["kernels"]


def kernel(name: str):
    """The compiled kernel ``name``, or ``None``: the caller then runs its numpy form through
    :func:`numpy_form`. A kernel is compiled here once its numpy form has taken
    :data:`COMPILE_AFTER_S` in this process (or earlier, by :func:`compile_for`); never where
    :func:`kernels` is ``None`` or the kernel's own condition fails
    (:meth:`_Kernels.usable`). Called at every step of a rollout: a compiled kernel costs
    two dictionary lookups, one not yet due one more, and numba is not imported before."""
    loaded = _state.get("kernels", _UNLOADED)
    if loaded is None:
        return None
    if loaded is not _UNLOADED:
        found = vars(loaded).get(name)   # compiled kernels are the object's attributes
        if found is not None:
            return found
    if _spent.get(name, 0.0) < COMPILE_AFTER_S:
        return None
    return _compiled(name)


def numpy_form(name: str, form, *args):
    """``form(*args)``, the numpy form of kernel ``name``, timed towards its compile."""
    start = time.perf_counter()
    try:
        return form(*args)
    finally:
        _spent[name] = _spent.get(name, 0.0) + (time.perf_counter() - start)


def _compiled(name: str):
    compiled = kernels()
    if compiled is None or not compiled.usable(name):
        return None
    return getattr(compiled, name)


def compile_for(*users) -> None:
    """Compile now the kernels that ``users`` name (their ``compiled_kernels``: an
    environment, a policy shape; any other object names none), if they are not yet. A
    process about to fork workers for a training calls it: every worker inherits what is
    compiled here, where each would otherwise compile its own (choice: 0.7-0.9 s in each
    of four), and a training's rollouts are many (choice's edges call each kernel some
    6,000-12,000 times). A helper that :func:`compile_ahead` started is waited for here (it
    is told to skip what no user names; its kernels are installed), and the needed kernels
    it has not begun are compiled here meanwhile; else three or more are shared with a
    helper forked now (:func:`_compile_beside`)."""
    names = sorted({name for user in users for name in getattr(user, "compiled_kernels", ())})
    ahead = _state.pop("ahead", None)
    compiled = kernels() if names or ahead is not None else None
    if compiled is None:
        return
    todo = [name for name in names if name not in vars(compiled) and compiled.usable(name)]
    try:
        if ahead is not None:
            ahead.finish(compiled, todo)   # (with nothing to do, it ends the helper at once)
        elif len(todo) >= _BESIDE_FROM and hasattr(os, "fork"):
            theirs = _halves(todo)
            _compile_beside(compiled, theirs, [name for name in todo if name not in theirs])
    except Exception:  # noqa: BLE001 - numba's internals moved, or the helper failed
        pass   # whatever did not arrive is compiled here, below
    for name in names:
        _compiled(name)


def compile_ahead(likely) -> None:
    """Start compiling kernels now in a forked helper, for a process that has other work on
    one CPU before its :func:`compile_for` (``spectrl train``: the imports of the learners
    and of torch, 1.2-2.2 s): ``likely()``, called in the helper, names them, likeliest and
    costliest first (it may import modules this process has not, and name a kernel no user
    will). The next :func:`compile_for` takes what the helper has compiled; call
    :func:`cancel_ahead` where none follows. Nothing where the kernels are off, without
    ``fork``, or while a helper runs."""
    compiled = kernels()   # numba's import, here before the fork: this process needs it too
    if compiled is None or "ahead" in _state or not hasattr(os, "fork"):
        return
    _state["ahead"] = _Ahead(compiled, likely)


def cancel_ahead() -> None:
    """End the helper :func:`compile_ahead` started, if no :func:`compile_for` took it."""
    ahead = _state.pop("ahead", None)
    if ahead is not None:
        ahead.kill()


#: The states of a kernel in :class:`_Ahead`'s shared table.
_OPEN, _HELPER, _HERE, _SKIPPED = 0, 1, 2, 3


class _Ahead:
    """A helper forked by :func:`compile_ahead`, and the table it shares with this process
    (one byte per kernel of ``_FACTORIES``, under a lock): each side claims a kernel
    before compiling it, the helper in its own order, this process (in
    :func:`compile_for`, cheapest first) only what the helper has not claimed, so none is
    compiled twice; kernels no user names are marked skipped. The helper sends its
    kernels' machine code, as :func:`_compile_beside`'s helper does, when it runs out."""

    def __init__(self, compiled: "_Kernels", likely) -> None:
        import mmap
        import multiprocessing

        self.names = sorted(_FACTORIES)
        self.table = mmap.mmap(-1, len(self.names))   # anonymous and shared with the child
        self.lock = multiprocessing.get_context("fork").Lock()
        read_end, write_end = os.pipe()
        with interrupts.forking():
            self.pid = os.fork()
        if self.pid == 0:
            os.close(read_end)
            _helper(compiled, lambda: (n for n in likely()
                                       if n not in vars(compiled) and self._claim(n, _HELPER)),
                    write_end)
        os.close(write_end)
        self.reader = os.fdopen(read_end, "rb")

    def _claim(self, name: str, side: int) -> bool:
        """Claim kernel ``name`` for ``side`` if nobody has (a name of no kernel: False)."""
        if name not in _FACTORIES:
            return False
        index = self.names.index(name)
        if not self.lock.acquire(timeout=10):   # the other side died holding it
            return False
        try:
            if self.table[index] != _OPEN:
                return False
            self.table[index] = side
            return True
        finally:
            self.lock.release()

    def finish(self, compiled: "_Kernels", todo: list[str]) -> None:
        """Skip what is not in ``todo``, compile here what of it the helper has not claimed,
        then install what the helper sends once it has run out (at most one kernel it was
        too early to know is not needed delays it); with nothing of ``todo`` claimed by
        it, end it at once."""
        waited, sent = False, []
        try:
            for name in self.names:
                if name not in todo:
                    self._claim(name, _SKIPPED)
            for name in sorted(todo, key=lambda n: _COMPILE_COST.get(n, 0.5)):
                if self._claim(name, _HERE):
                    getattr(compiled, name)
            if any(self.table[self.names.index(n)] == _HELPER for n in todo):
                waited = True
                sent = _received(self.reader, self.pid)
        finally:
            if not waited:
                self.kill()
        _install_sent(compiled, sent)

    def kill(self) -> None:
        import signal

        self.reader.close()
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:   # pragma: no cover - it had ended and been reaped
            pass
        os.waitpid(self.pid, 0)


#: Compile seconds of each kernel, roughly (the AMD EPYC of issue 14's eleventh to thirteenth
#: rounds): how :func:`compile_for` shares them out.
_COMPILE_COST = {"acrobot_rk4": 1.0, "detour_next": 1.2, "chain_layer": 0.9,
                 "elementwise_layer": 0.5, "pendulum_step": 0.5, "car2d_step": 0.4,
                 "goal_frame": 0.35, "car2d_frame_action": 0.3, "arm_step": 0.25,
                 "arm_observe": 0.25, "acrobot_observe": 0.2, "pendulum_observe": 0.15}
#: From this many kernels on, :func:`compile_for` compiles in two processes: each pays
#: numba's start-up (about half a second), so fewer gain nothing.
_BESIDE_FROM = 3


def _halves(names: list[str]) -> list[str]:
    """The helper's share of ``names``: the costliest first, each to the lighter side."""
    ours, theirs, load = [], [], [0.0, 0.0]
    for name in sorted(names, key=lambda n: -_COMPILE_COST.get(n, 0.5)):
        side = 0 if load[0] <= load[1] else 1
        (ours, theirs)[side].append(name)
        load[side] += _COMPILE_COST.get(name, 0.5)
    return theirs


def _compile_beside(compiled: "_Kernels", theirs: list[str], ours: list[str]) -> None:
    """Compile ``ours`` here while a forked helper compiles ``theirs`` and sends back the
    machine code (numba's own serialised form, the one its disk cache would write: no file
    is involved, and the bytes come from this process's own child), installed here as if
    compiled here. The kernels are the same code either way."""
    read_end, write_end = os.pipe()
    with interrupts.forking():
        pid = os.fork()
    if pid == 0:
        os.close(read_end)
        _helper(compiled, lambda: theirs, write_end)
    os.close(write_end)
    reader = os.fdopen(read_end, "rb")
    try:
        for name in ours:
            getattr(compiled, name)
    except BaseException:   # e.g. a Ctrl-C held through the compile: it goes on, unmasked
        reader.close()   # a helper still writing gets a broken pipe, and ends
        os.waitpid(pid, 0)
        raise
    _install_sent(compiled, _received(reader, pid))


def _helper(compiled: "_Kernels", names, write_end: int) -> None:
    """A forked compile helper: compile the kernels ``names()`` yields, then send their
    machine code through ``write_end`` (all at once: the parent reads only once it has
    compiled its own, and the pipe holds 64 KiB, a kernel 20-100 KB), and leave without
    any cleanup of the parent's."""
    code = 1
    try:
        import pickle

        from numba.core.serialize import dumps

        interrupts.worker()
        sent = []
        for name in names():
            if not compiled.usable(name):
                continue
            dispatcher = getattr(compiled, name)
            result = dispatcher.overloads[dispatcher.signatures[0]]
            sent.append((name, dumps(result._reduce())))
        with os.fdopen(write_end, "wb") as pipe:
            pipe.write(pickle.dumps(sent, protocol=pickle.HIGHEST_PROTOCOL))
        code = 0
    finally:
        os._exit(code)


def _received(reader, pid: int) -> list[tuple[str, bytes]]:
    """What helper ``pid`` sends through ``reader``, once it has ended (then reaped)."""
    import pickle

    try:
        data = reader.read()
    finally:
        reader.close()   # a helper still writing gets a broken pipe, and ends
        _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError("the compile helper failed")
    return pickle.loads(data)   # from this process's own child


def _install_sent(compiled: "_Kernels", sent: list[tuple[str, bytes]]) -> None:
    """Install the kernels a helper sent (not one compiled here meanwhile)."""
    for name, payload in sent:
        if name not in vars(compiled):
            with interrupts.shielded():
                setattr(compiled, name, _installed(compiled._numba, name, payload))


def _installed(numba, name: str, payload: bytes):
    """Kernel ``name`` as its factory makes it, but not compiled: the compiled code
    ``payload`` (``CompileResult._reduce``, as numba's cache stores it) is its one overload."""
    import pickle

    from numba.core.compiler import CompileResult

    dispatcher = _FACTORIES[name](_Uncompiled(numba))
    result = CompileResult._rebuild(dispatcher.targetctx, *pickle.loads(payload))
    dispatcher.targetctx.insert_user_function(result.entry_point, result.fndesc,
                                              [result.library])
    dispatcher.add_overload(result)
    dispatcher.disable_compile()
    return dispatcher


class _Uncompiled:
    """numba, but ``njit(signature, ...)`` makes a dispatcher without compiling it."""

    def __init__(self, numba):
        self._numba = numba

    def __getattr__(self, name):
        return getattr(self._numba, name)

    def njit(self, *args, **options):
        if args and not callable(args[0]):
            args = args[1:]   # the signature: compiled elsewhere
        return self._numba.njit(*args, **options)


class _Kernels:
    """The kernels as attributes. A kernel is compiled when its attribute is first read, for
    its one signature (C-contiguous arrays; the inputs may be read-only), so a run compiles
    only the kernels it uses and nothing is compiled later, at a call. The compile runs
    inside :func:`interrupts.shielded`: llvmlite calls back into Python from C there, and a
    ``KeyboardInterrupt`` raised in such a callback is dropped, so a Ctrl-C during the
    compile is held and raised once it is done (about a second)."""

    def __init__(self, numba):
        self._numba = numba

    @functools.cached_property
    def exact_atan2(self) -> bool:
        """Whether numpy's float64 ``arctan2`` gives the C library's bits here, as it does
        where numpy has no SIMD form of it (with AVX-512 numpy has one): the condition for
        a kernel that calls ``math.atan2`` (``car2d_frame_action``)."""
        return _atan2_matches_numpy()

    def usable(self, name: str) -> bool:
        """Whether kernel ``name`` gives its numpy form's bits here (only
        ``car2d_frame_action`` has a condition of its own: :attr:`exact_atan2`)."""
        return name != "car2d_frame_action" or self.exact_atan2

    def __getattr__(self, name):
        factory = _FACTORIES.get(name)
        if factory is None or name.startswith("_"):
            raise AttributeError(name)
        with interrupts.shielded():
            kernel = factory(self._numba)
            setattr(self, name, kernel)   # kept, even if the section ends with an interrupt
        return kernel


def _inputs(numba, dtype, *ndims):
    """Read-only C-contiguous array types (a writable array converts to one)."""
    return tuple(numba.types.Array(dtype, ndim, "C", readonly=True) for ndim in ndims)


def _output(numba, dtype, ndim):
    return numba.types.Array(dtype, ndim, "C")


def _float64_rows(numba, *input_ndims):
    """The signature of a float64 kernel over rows: read-only inputs of ``input_ndims``
    dimensions, then the ``(N, k)`` output it writes."""
    f64 = numba.float64
    return numba.void(*_inputs(numba, f64, *input_ndims), _output(numba, f64, 2))


def _unit_clip(numba):
    @numba.njit(inline="always", nogil=True)
    def clip(a):
        """``np.clip(a, -1, 1)``: its maximum, then its minimum (a NaN stays NaN, -0 -0)."""
        if a < -1.0:
            a = -1.0
        if a > 1.0:
            a = 1.0
        return a

    return clip


def row_values(value) -> np.ndarray:
    """A parameter as a kernel reads it: a new float64 array ``(B,)``, or ``(1,)`` for a
    scalar (always a writable copy, so that every call has the same numba types)."""
    return np.array(value, dtype=np.float64).reshape(-1)


def _libm_matches_numpy() -> bool:
    """numpy's float64 ``cos``/``sin`` give the C library's bits (``math.cos`` is that
    library's): the condition for a kernel's trigonometry to be numpy's."""
    x = np.random.default_rng(0).uniform(-40.0, 40.0, 4096)
    x[:8] = (0.0, -0.0, np.pi, -np.pi / 2, 1e-300, 1e6, 1e300, np.nan)
    for np_fn, c_fn in ((np.cos, math.cos), (np.sin, math.sin)):
        want = np_fn(x)
        got = np.array([c_fn(v) for v in x])
        if not np.array_equal(want, got, equal_nan=True):
            return False
    return True


def _atan2_matches_numpy() -> bool:
    rng = np.random.default_rng(1)
    y = rng.standard_normal(4096) * 10.0 ** rng.uniform(-8, 8, 4096)
    x = rng.standard_normal(4096) * 10.0 ** rng.uniform(-8, 8, 4096)
    special = (0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 1e-310)
    pairs = [(a, b) for a in special for b in special]
    y[:len(pairs)], x[:len(pairs)] = zip(*pairs)
    want = np.arctan2(y, x)
    got = np.array([math.atan2(a, b) for a, b in zip(y, x)])
    return bool(np.array_equal(want, got, equal_nan=True)
                and np.array_equal(np.signbit(want), np.signbit(got)))


def _load():
    if os.environ.get("SPECTRL_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    # SVML's vector cos/sin are not the C library's: never let numba use them.
    os.environ["NUMBA_DISABLE_INTEL_SVML"] = "1"
    try:
        import numba
    except Exception:  # noqa: BLE001 - numba missing or broken: numpy runs instead
        return None
    if getattr(numba.config, "USING_SVML", False) or not _libm_matches_numpy():
        return None
    return _Kernels(numba)


def _elementwise_layer_kernel(numba):
    f32 = numba.float32
    signature = numba.void(*_inputs(numba, f32, 3, 3, 2), numba.boolean, _output(numba, f32, 3))

    @numba.njit(signature, nogil=True)
    def elementwise_layer(h, w, b, plus_zero, out):
        """A policy layer of fan-in 1 or 2 as ``PreparedPolicy``'s elementwise product computes
        it in float32: ``acc = h_0 w_0; acc += h_1 w_1; (acc += 0); acc + b``. ``h (K, R, in)``,
        ``w (in, K, out)`` (the rows of ``W^T``), ``b (K, out)`` or ``(0, 0)`` for none."""
        zero = np.float32(0.0)
        has_bias, two = b.shape[0] > 0, h.shape[2] == 2
        n = w.shape[2]
        for k in range(h.shape[0]):
            for r in range(h.shape[1]):
                # one branch per row, loops without branches over the outputs (vectorised)
                x0 = h[k, r, 0]
                if two:
                    x1 = h[k, r, 1]
                    for j in range(n):
                        out[k, r, j] = x0 * w[0, k, j] + x1 * w[1, k, j]
                else:
                    for j in range(n):
                        out[k, r, j] = x0 * w[0, k, j]
                if plus_zero:
                    for j in range(n):
                        out[k, r, j] = out[k, r, j] + zero
                if has_bias:
                    for j in range(n):
                        out[k, r, j] = out[k, r, j] + b[k, j]

    return elementwise_layer


def _arm_step_kernel(numba):
    signature = _float64_rows(numba, 2, 2, 1)
    clip = _unit_clip(numba)

    @numba.njit(signature, nogil=True)
    def arm_step(states, actions, max_step, out):
        """``Arm2Link.step`` per row: each joint moves by ``max_step * clip(a, -1, 1)``;
        ``max_step`` ``(B,)`` or ``(1,)``."""
        per_row = max_step.shape[0] > 1
        for i in range(states.shape[0]):
            step = max_step[i if per_row else 0]
            for k in range(2):
                out[i, k] = states[i, k] + step * clip(actions[i, k])

    return arm_step


def _car2d_kernel(numba):
    pi = np.pi
    signature = _float64_rows(numba, 2, 2, 1, 1, 2)
    clip = _unit_clip(numba)

    @numba.njit(signature, nogil=True)
    def car2d_step(states, actions, max_speed, noise, z, out):
        """``Car2D.step`` per row: ``max_speed``, ``noise`` ``(B,)`` or ``(1,)``; ``z (B, 2)``
        the truncated normals, or ``(0, 2)`` where no noise is added."""
        speed_per_row, noise_per_row, noisy = max_speed.shape[0] > 1, noise.shape[0] > 1, \
            z.shape[0] > 0
        for i in range(states.shape[0]):
            a0, a1 = clip(actions[i, 0]), clip(actions[i, 1])
            speed = max_speed[i if speed_per_row else 0] * (0.5 * a0 + 0.5)
            heading = pi * a1
            x = states[i, 0] + speed * math.cos(heading)
            y = states[i, 1] + speed * math.sin(heading)
            if noisy:
                w = noise[i if noise_per_row else 0]
                x = x + w * z[i, 0]
                y = y + w * z[i, 1]
            out[i, 0], out[i, 1] = x, y

    return car2d_step


def _larger(numba):
    @numba.njit(inline="always", nogil=True)
    def larger(a, b):   # np.maximum: a NaN in either gives NaN
        return a if (a > b or a != a) else b

    return larger


def _smaller(numba):
    @numba.njit(inline="always", nogil=True)
    def smaller(a, b):   # np.minimum: a NaN in either gives NaN
        return a if (a < b or a != a) else b

    return smaller


def _goal_frame_kernel(numba):
    signature = numba.void(*_inputs(numba, numba.float64, 2, 2, 1),
                           *(_output(numba, numba.float64, 2),) * 4)
    larger = _larger(numba)

    @numba.njit(signature, nogil=True)
    def goal_frame(pos, goal, clip, vector, u, v, turned):
        """``ObservedEnv``'s goal frame per row (``learn/observation.py``, ``_vector`` and
        ``_axes``): the vector from ``pos`` to ``goal`` scaled down to length ``clip`` (``(N,)``
        or ``(1,)``) where longer, the frame's unit axes ``u`` along it (``(1, 0)`` where it is
        shorter than 1e-9) and ``v = (-u_y, u_x)``, and the vector in that frame, ``turned``."""
        per_row = clip.shape[0] > 1
        for i in range(pos.shape[0]):
            x, y = goal[i, 0] - pos[i, 0], goal[i, 1] - pos[i, 1]
            length = math.sqrt(x * x + y * y)
            c = clip[i if per_row else 0]
            if length > c:   # np.where(length > clip, clip / max(length, 1e-12), 1.0)
                scale = c / larger(length, 1e-12)
            else:
                scale = 1.0
            x, y = x * scale, y * scale
            norm = math.sqrt(x * x + y * y)
            divisor = larger(norm, 1e-12)
            if norm > 1e-9:
                u0, u1 = x / divisor, y / divisor
            else:
                u0, u1 = 1.0, 0.0
            v0 = -1.0 * u1   # np.negative: -0.0 for 0.0 (as a product, whatever LLVM's fneg)
            vector[i, 0], vector[i, 1] = x, y
            u[i, 0], u[i, 1] = u0, u1
            v[i, 0], v[i, 1] = v0, u0
            turned[i, 0] = x * u0 + y * u1
            turned[i, 1] = x * v0 + y * u0

    return goal_frame


def _car2d_frame_action_kernel(numba):
    signature = _float64_rows(numba, 2, 2, 2)
    clip, smaller = _unit_clip(numba), _smaller(numba)
    pi = np.pi

    @numba.njit(signature, nogil=True)
    def car2d_frame_action(actions, u, v, out):
        """``Car2D.frame_action_arrays`` per row: the policy's displacement ``actions``
        (clipped to [-1, 1]) along the axes ``u``, ``v``, as the car's own action (speed
        ``min(|d|, 1)`` as ``2 speed - 1``, heading ``atan2(d_y, d_x) / pi``)."""
        for i in range(actions.shape[0]):
            d0, d1 = clip(actions[i, 0]), clip(actions[i, 1])
            dx = d0 * u[i, 0] + d1 * v[i, 0]
            dy = d0 * u[i, 1] + d1 * v[i, 1]
            speed = smaller(math.sqrt(dx * dx + dy * dy), 1.0)
            out[i, 0] = 2.0 * speed - 1.0
            out[i, 1] = math.atan2(dy, dx) / pi

    return car2d_frame_action


def _arm_kernel(numba):
    signature = _float64_rows(numba, 2, 1, 1)

    @numba.njit(signature, nogil=True)
    def arm_observe(states, l1, l2, out):
        """``Arm2Link._observation`` of states ``(B, 2)``: ``(x, y, t1, t2)`` per row;
        ``l1``, ``l2`` ``(B,)`` or ``(1,)``."""
        per_row_1, per_row_2 = l1.shape[0] > 1, l2.shape[0] > 1
        for i in range(states.shape[0]):
            t1, t2 = states[i, 0], states[i, 1]
            t12 = t1 + t2
            a, b = l1[i if per_row_1 else 0], l2[i if per_row_2 else 0]
            out[i, 0] = a * math.cos(t1) + b * math.cos(t12)
            out[i, 1] = a * math.sin(t1) + b * math.sin(t12)
            out[i, 2], out[i, 3] = t1, t2

    return arm_observe


def _pendulum_step_kernel(numba):
    signature = _float64_rows(numba, 2, 2, 1, 1, 1, 1, 1, 2)
    larger, smaller = _larger(numba), _smaller(numba)

    @numba.njit(signature, nogil=True)
    def pendulum_step(states, actions, c1, c2, dt, max_torque, max_speed, observed, out):
        """``Pendulum.step_arrays`` per row: ``c1 = 3 g / (2 l)``, ``c2 = 3 / (m l^2)``, ``dt``,
        ``max_torque``, ``max_speed`` ``(B,)`` or ``(1,)``; ``observed (B, 3)``: the rows'
        observations (their ``sin th``), or ``(0, 3)`` to compute it."""
        given = observed.shape[0] > 0
        for i in range(states.shape[0]):
            a, b = c1[i if c1.shape[0] > 1 else 0], c2[i if c2.shape[0] > 1 else 0]
            step = dt[i if dt.shape[0] > 1 else 0]
            torque = max_torque[i if max_torque.shape[0] > 1 else 0]
            speed = max_speed[i if max_speed.shape[0] > 1 else 0]
            u = torque * smaller(larger(actions[i, 0], -1.0), 1.0)
            u = smaller(larger(u, -torque), torque)
            th = states[i, 0]
            sin_th = observed[i, 1] if given else math.sin(th)
            thdot = states[i, 1] + (a * sin_th + b * u) * step
            thdot = smaller(larger(thdot, -speed), speed)
            out[i, 0], out[i, 1] = thdot * step + th, thdot

    return pendulum_step


def _pendulum_observe_kernel(numba):
    @numba.njit(_float64_rows(numba, 2), nogil=True)
    def pendulum_observe(states, out):
        """``Pendulum.observe_arrays`` of states ``(B, 2)``: ``(cos th, sin th, th_dot)`` (one
        ``sincos``, as :func:`_acrobot_observe_kernel`'s)."""
        for i in range(states.shape[0]):
            th = states[i, 0]
            out[i, 0], out[i, 1], out[i, 2] = math.cos(th), math.sin(th), states[i, 1]

    return pendulum_observe


def _acrobot_observe_kernel(numba):
    signature = _float64_rows(numba, 2)

    @numba.njit(signature, nogil=True)
    def acrobot_observe(states, out):
        """``Acrobot.observe_arrays`` of states ``(B, 4)``: ``(cos t1, sin t1, cos t2, sin t2,
        dt1, dt2)`` per row (LLVM calls the C library's ``sincos`` for each angle's pair:
        its ``cos`` and ``sin`` bits, at about the cost of one of them)."""
        for i in range(states.shape[0]):
            t1, t2 = states[i, 0], states[i, 1]
            out[i, 0], out[i, 1] = math.cos(t1), math.sin(t1)
            out[i, 2], out[i, 3] = math.cos(t2), math.sin(t2)
            out[i, 4], out[i, 5] = states[i, 2], states[i, 3]

    return acrobot_observe


def _acrobot_kernel(numba):
    half_pi = np.pi / 2.0
    lo, hi = -np.pi, np.pi
    diff = hi - lo
    max_vel_1, max_vel_2 = 4 * np.pi, 9 * np.pi
    dt = 0.2
    dt2 = dt / 2.0
    sixth = dt / 6.0

    @numba.njit(inline="always", nogil=True)
    def dsdt(t1, t2, w1, w2, a, c, j, cos_t2, sin_t2):
        # Acrobot._dsdt's operations in its order, on one row (c[k, j]: its constants)
        d1 = cos_t2 * c[2, j]
        d1 = d1 + c[1, j]
        d1 = d1 * c[3, j]
        d1 = d1 + c[0, j]
        d1 = d1 + c[4, j]
        d1 = d1 + c[5, j]
        d2 = cos_t2 * c[7, j]
        d2 = d2 + c[6, j]
        d2 = d2 * c[3, j]
        d2 = d2 + c[5, j]
        phi2 = math.cos((t1 + t2) - half_pi) * c[8, j]
        phi1 = (w2 * w2) * c[9, j]
        phi1 = phi1 * sin_t2
        tmp = ((w2 * c[10, j]) * w1) * sin_t2
        phi1 = phi1 - tmp
        phi1 = phi1 + math.cos(t1 - half_pi) * c[11, j]
        phi1 = phi1 + phi2
        dd2 = (d2 / d1) * phi1
        dd2 = dd2 + a
        dd2 = dd2 - ((w1 * w1) * c[12, j]) * sin_t2
        dd2 = dd2 - phi2
        dd2 = dd2 / (c[13, j] - (d2 * d2) / d1)
        dd1 = -((d2 * dd2) + phi1) / d1
        return w1, w2, dd1, dd2

    signature = _float64_rows(numba, 2, 1, 2, 2)

    @numba.njit(signature, nogil=True)
    def acrobot_rk4(states, torque, c, observed, out):
        """``out[i]``: one RK4 step of row ``i`` (``Acrobot.step``); ``c (14, B)`` or
        ``(14, 1)``; ``observed (B, 6)``: the rows' observations (their ``cos t2``, ``sin t2``
        for the first stage), or ``(0, 6)`` to compute them."""
        per_row = c.shape[1] > 1
        given = observed.shape[0] > 0
        for i in range(states.shape[0]):
            j = i if per_row else 0
            a = torque[i]
            y0, y1, y2, y3 = states[i, 0], states[i, 1], states[i, 2], states[i, 3]
            if given:
                cos_t2, sin_t2 = observed[i, 2], observed[i, 3]
            else:
                cos_t2, sin_t2 = math.cos(y1), math.sin(y1)
            k10, k11, k12, k13 = dsdt(y0, y1, y2, y3, a, c, j, cos_t2, sin_t2)
            z0, z1, z2, z3 = k10 * dt2 + y0, k11 * dt2 + y1, k12 * dt2 + y2, k13 * dt2 + y3
            k20, k21, k22, k23 = dsdt(z0, z1, z2, z3, a, c, j, math.cos(z1), math.sin(z1))
            z0, z1, z2, z3 = k20 * dt2 + y0, k21 * dt2 + y1, k22 * dt2 + y2, k23 * dt2 + y3
            k30, k31, k32, k33 = dsdt(z0, z1, z2, z3, a, c, j, math.cos(z1), math.sin(z1))
            z0, z1, z2, z3 = k30 * dt + y0, k31 * dt + y1, k32 * dt + y2, k33 * dt + y3
            k40, k41, k42, k43 = dsdt(z0, z1, z2, z3, a, c, j, math.cos(z1), math.sin(z1))
            # y0 + dt/6 (k1 + 2 k2 + 2 k3 + k4), summed as Acrobot.step sums it
            n0 = ((((k20 * 2.0) + k10) + k30 * 2.0) + k40) * sixth + y0
            n1 = ((((k21 * 2.0) + k11) + k31 * 2.0) + k41) * sixth + y1
            n2 = ((((k22 * 2.0) + k12) + k32 * 2.0) + k42) * sixth + y2
            n3 = ((((k23 * 2.0) + k13) + k33 * 2.0) + k43) * sixth + y3
            # gymnasium's wrap: shifted down while above, then up while below (an infinite
            # angle, which no step makes from finite states, is left as it is: its shifts
            # would never end)
            if not math.isinf(n0):
                while n0 > hi:
                    n0 = n0 - diff
                while n0 < lo:
                    n0 = n0 + diff
            if not math.isinf(n1):
                while n1 > hi:
                    n1 = n1 - diff
                while n1 < lo:
                    n1 = n1 + diff
            # np.maximum then np.minimum (a NaN stays NaN)
            if n2 < -max_vel_1:
                n2 = -max_vel_1
            if n2 > max_vel_1:
                n2 = max_vel_1
            if n3 < -max_vel_2:
                n3 = -max_vel_2
            if n3 > max_vel_2:
                n3 = max_vel_2
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = n0, n1, n2, n3

    return acrobot_rk4


def _detour_kernel(numba):
    inf = math.inf
    smaller, larger = _smaller(numba), _larger(numba)

    # error_model="numpy": a division by zero gives inf or NaN, as numpy's (a parallel
    # segment's slab), instead of raising ZeroDivisionError
    @numba.njit(inline="always", nogil=True, error_model="numpy")
    def hits(ax, ay, bx, by, lx, ly, hx, hy):
        # observation._segment_hits on one segment and one box, its operations in order
        dx, dy = bx - ax, by - ay
        x1, x2 = (lx - ax) / dx, (hx - ax) / dx
        y1, y2 = (ly - ay) / dy, (hy - ay) / dy
        near = larger(smaller(x1, x2), smaller(y1, y2))
        far = smaller(larger(x1, x2), larger(y1, y2))
        return near < far and far > 0.0 and near < 1.0

    signature = _float64_rows(numba, 2, 1, 1, 3, 2, 2, 2)

    @numba.njit(signature, nogil=True, error_model="numpy")
    def detour_next(pos, gx, gy, boxes, cx, cy, dist, out):
        """``DetourPlan.next`` per row: ``pos (N, 2)``; the goal ``gx``, ``gy`` ``(N,)``;
        ``boxes (K, 8, N)``: each box's ``lx, ly, hx, hy`` and the same grown by half the
        margin; the corners ``cx``, ``cy`` and their distances ``dist`` ``(N, M)``."""
        n_boxes, n_corners = boxes.shape[0], cx.shape[1]
        kept = np.empty((n_boxes, 4))
        for i in range(pos.shape[0]):
            px, py = pos[i, 0], pos[i, 1]
            direct = True
            for j in range(n_boxes):
                inside = (px > boxes[j, 4, i]) and (px < boxes[j, 6, i]) \
                    and (py > boxes[j, 5, i]) and (py < boxes[j, 7, i])
                first = 0 if inside else 4   # inside the grown box: only the box itself
                for c in range(4):
                    kept[j, c] = boxes[j, first + c, i]
                if hits(px, py, gx[i], gy[i], kept[j, 0], kept[j, 1], kept[j, 2], kept[j, 3]):
                    direct = False
            out[i, 0], out[i, 1] = gx[i], gy[i]
            if direct:
                continue
            best, best_via = -1, inf
            for k in range(n_corners):
                seen = True
                for j in range(n_boxes):
                    if hits(px, py, cx[i, k], cy[i, k], kept[j, 0], kept[j, 1], kept[j, 2],
                            kept[j, 3]):
                        seen = False
                        break
                via = inf
                if seen:
                    ex, ey = cx[i, k] - px, cy[i, k] - py
                    via = math.sqrt(ex * ex + ey * ey) + dist[i, k]
                    if via != via:
                        via = inf
                if best < 0 or via < best_via:   # np.argmin: the first smallest
                    best, best_via = k, via
            if best >= 0 and best_via < inf:
                out[i, 0], out[i, 1] = cx[i, best], cy[i, best]

    return detour_next


#: Output columns of :func:`_chain_layer_kernel`: four vectors of eight float32 (AVX2's
#: width); a layer of up to this many outputs is laid out padded to it.
CHAIN_LAYER_COLUMNS = 32
_CHAIN_VECTORS, _CHAIN_LANES, _CHAIN_ROWS, _CHAIN_NARROW_ROWS = 4, 8, 2, 4


def _chain_layer_kernel(numba):
    """A policy layer ``h @ W^T (+ b)`` with each output a chain over the inputs in order,
    from +0, then ``+ b`` (none without biases): of fused multiply-adds (``fused``), as MKL's
    float32 GEMM computes the policies' BLAS layers on the CPUs measured (issue 14, twelfth
    round), or of products then sums, as torch's own loop for small products does. Written
    in LLVM IR (``llvm.fma.v8f32``; numba has no vector types, and its plain loops neither
    fuse nor keep the sums in registers): two rows at a time, 4 x 8 outputs each, the
    weights' row loaded once for both. ``PreparedPolicy`` runs it only where it gives the
    bits of the product it replaces, checked on this machine
    (:func:`spectrl_dsl.learn.policy._chain_agrees`); 2-5x faster than ``torch.baddbmm``
    for a rollout's 61 policies x 5-30 rows of the 30 x 30 layer."""
    from llvmlite import ir
    from numba.core import cgutils
    from numba.extending import intrinsic

    f32, i32, i64 = ir.FloatType(), ir.IntType(32), ir.IntType(64)
    vec = ir.VectorType(f32, _CHAIN_LANES)
    f32_2d, f32_3d = _inputs(numba, numba.float32, 2, 3)

    @intrinsic
    def chains(typingctx, h, w, b, out, rows, fused):
        signature = numba.types.void(h, w, b, out, rows, fused)

        def codegen(context, builder, sig, args):
            h_a, w_a, b_a, out_a = (context.make_array(t)(context, builder, v)
                                    for t, v in zip(sig.args[:4], args[:4]))
            rows_per_policy = args[4]
            fan_in = cgutils.unpack_tuple(builder, h_a.shape, 2)[1]
            n_policies = cgutils.unpack_tuple(builder, w_a.shape, 3)[0]
            has_bias = builder.icmp_signed(">", cgutils.unpack_tuple(builder, b_a.shape, 2)[0],
                                           ir.Constant(i64, 0))
            fan_out = cgutils.unpack_tuple(builder, out_a.shape, 2)[1]
            fma = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(vec, [vec, vec, vec]), "llvm.fma.v8f32")
            width = ir.Constant(i64, CHAIN_LAYER_COLUMNS)

            def const(n):
                return ir.Constant(i64, n)

            def at(array, index):
                return cgutils.gep_inbounds(builder, array.data, index)

            def load_vector(array, index):
                return builder.load(builder.bitcast(at(array, index), vec.as_pointer()), align=4)

            def splat(x):
                one = builder.insert_element(ir.Constant(vec, ir.Undefined), x, ir.Constant(i32, 0))
                return builder.shuffle_vector(one, ir.Constant(vec, ir.Undefined),
                                              ir.Constant(ir.VectorType(i32, _CHAIN_LANES), None))

            def fused_step(x, w, a):
                return builder.call(fma, [x, w, a])

            def plain_step(x, w, a):
                return builder.fadd(a, builder.fmul(x, w))

            def tile(step, policy, first_row, n_rows, n_vectors):
                """Rows ``first_row .. + n_rows`` of ``policy``, the outputs of ``n_vectors``
                vectors: the chains, then the store."""
                acc = [[cgutils.alloca_once(builder, vec) for _ in range(n_vectors)]
                       for _ in range(n_rows)]   # registers, once LLVM promotes them
                for t in range(n_rows):
                    for v in range(n_vectors):
                        builder.store(ir.Constant(vec, None), acc[t][v])
                w_policy = builder.mul(policy, builder.mul(fan_in, width))
                with cgutils.for_range(builder, fan_in) as loop:
                    w_row = builder.add(w_policy, builder.mul(loop.index, width))
                    weights = [load_vector(w_a, builder.add(w_row, const(_CHAIN_LANES * v)))
                               for v in range(n_vectors)]
                    for t in range(n_rows):
                        row = builder.add(first_row, const(t))
                        x = splat(builder.load(at(h_a, builder.add(builder.mul(row, fan_in),
                                                                    loop.index))))
                        for v in range(n_vectors):
                            builder.store(step(x, weights[v], builder.load(acc[t][v])), acc[t][v])
                b_policy = builder.mul(policy, width)
                for t in range(n_rows):
                    out_row = builder.mul(builder.add(first_row, const(t)), fan_out)
                    for v in range(n_vectors):
                        with builder.if_then(has_bias):
                            bias = load_vector(b_a, builder.add(b_policy, const(_CHAIN_LANES * v)))
                            builder.store(builder.fadd(builder.load(acc[t][v]), bias), acc[t][v])
                        value = builder.load(acc[t][v])
                        start = const(_CHAIN_LANES * v)
                        whole = builder.icmp_signed("<=", const(_CHAIN_LANES * (v + 1)), fan_out)
                        with builder.if_else(whole, likely=True) as (full, part):
                            with full:
                                target = at(out_a, builder.add(out_row, start))
                                builder.store(value, builder.bitcast(target, vec.as_pointer()),
                                              align=4)
                            with part:
                                for lane in range(_CHAIN_LANES):
                                    column = const(_CHAIN_LANES * v + lane)
                                    with builder.if_then(builder.icmp_signed("<", column, fan_out)):
                                        builder.store(
                                            builder.extract_element(value, ir.Constant(i32, lane)),
                                            at(out_a, builder.add(out_row, column)))

            def policies(step, tile_rows, n_vectors):
                """Each policy's rows, ``tile_rows`` at a time, then one by one."""
                with cgutils.for_range(builder, n_policies) as loop:
                    first = builder.mul(loop.index, rows_per_policy)
                    tiles = builder.sdiv(rows_per_policy, const(tile_rows))
                    with cgutils.for_range(builder, tiles) as whole:
                        tile_first = builder.add(first, builder.mul(whole.index, const(tile_rows)))
                        tile(step, loop.index, tile_first, tile_rows, n_vectors)
                    done = builder.mul(tiles, const(tile_rows))
                    with cgutils.for_range(builder, builder.sub(rows_per_policy, done)) as rest:
                        tile(step, loop.index, builder.add(builder.add(first, done), rest.index), 1,
                             n_vectors)

            # Up to 8 outputs (a policy's output layer): one vector per row, four rows at a
            # time (four independent chains, where two rows of one vector would wait on the
            # multiply-adds' latency); more: all four vectors, two rows at a time.
            narrow = builder.icmp_signed("<=", fan_out, const(_CHAIN_LANES))
            with builder.if_else(args[5]) as (with_fma, without):
                for branch, step in ((with_fma, fused_step), (without, plain_step)):
                    with branch:
                        with builder.if_else(narrow) as (few, many):
                            with few:
                                policies(step, _CHAIN_NARROW_ROWS, 1)
                            with many:
                                policies(step, _CHAIN_ROWS, _CHAIN_VECTORS)
            return context.get_dummy_value()

        return signature, codegen

    signature = numba.void(f32_2d, f32_3d, f32_2d, _output(numba, numba.float32, 2), numba.int64,
                           numba.boolean)

    @numba.njit(signature, nogil=True)
    def chain_layer(h, w, b, out, rows, fused):
        """``out (N, out) = h (N, in) @ W^T`` (``+ b``) for ``N = K * rows`` rows, ``rows``
        per policy: ``w (K, in, 32)`` is each policy's ``W^T`` padded with columns to 32,
        ``b (K, 32)`` likewise, or ``(0, 0)`` for none; ``fused``: multiply-adds, else
        products then sums. The sizes are checked here: the IR reads and writes without
        bounds checks."""
        k = w.shape[0]
        if rows < 0 or h.shape[0] != k * rows or out.shape[0] != h.shape[0] \
                or h.shape[1] != w.shape[1] or w.shape[2] != CHAIN_LAYER_COLUMNS \
                or out.shape[1] > CHAIN_LAYER_COLUMNS \
                or not (b.shape[0] == 0 or (b.shape[0] == k and b.shape[1] == CHAIN_LAYER_COLUMNS)):
            raise ValueError("chain_layer: sizes do not match")
        chains(h, w, b, out, rows, fused)

    return chain_layer

_FACTORIES = {"acrobot_rk4": _acrobot_kernel, "acrobot_observe": _acrobot_observe_kernel,
              "car2d_step": _car2d_kernel,
              "pendulum_step": _pendulum_step_kernel, "pendulum_observe": _pendulum_observe_kernel,
              "arm_observe": _arm_kernel, "arm_step": _arm_step_kernel,
              "elementwise_layer": _elementwise_layer_kernel, "detour_next": _detour_kernel,
              "goal_frame": _goal_frame_kernel, "car2d_frame_action": _car2d_frame_action_kernel,
              "chain_layer": _chain_layer_kernel}
