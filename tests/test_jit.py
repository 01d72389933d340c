"""The compiled kernels (``spectrl_dsl/jit.py``) give their numpy forms' bits."""

import os
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest
from bits import same_bits  # noqa: I001 - tests/ on sys.path (conftest)

from spectrl_dsl import jit
from spectrl_dsl.envs import make_env

pytest.importorskip("numba")
pytestmark = [pytest.mark.skipif(os.environ.get("SPECTRL_JIT", "1") == "0",
                                 reason="SPECTRL_JIT=0 turns the kernels off"),
              pytest.mark.usefixtures("kernels_now")]


def test_the_kernels_load_where_numba_is_installed():
    assert jit.kernels() is not None


@pytest.mark.parametrize("per_row", [False, True])
@pytest.mark.parametrize("observed", [False, True])
def test_acrobot_kernel_is_the_numpy_step_bit_for_bit(per_row, observed):
    """Far outside the physical range as well (several wraps, clipped velocities), with
    NaN rows, per-row or scalar parameters, the observation given or not."""
    rng = np.random.default_rng(3 + 2 * per_row + observed)
    env = make_env("acrobot", {"link_mass_1": 0.7, "link_com_pos_2": 0.4})
    scale = np.array([np.pi, np.pi, 4 * np.pi, 9 * np.pi])
    for trial in range(40):
        n = int(rng.integers(1, 700))
        states = rng.uniform(-1, 1, (n, 4)) * scale * rng.uniform(0.01, 4)
        actions = rng.uniform(-1.3, 1.3, (n, 1))
        if trial % 5 == 0:
            states[rng.integers(0, n, 3), rng.integers(0, 4, 3)] = np.nan
            actions[rng.integers(0, n, 2)] = np.nan
        params = None
        if per_row:
            m = rng.uniform(0.1, 2.0, n)
            m.flags.writeable = bool(trial % 2)
            params = {"link_mass_2": m, "link_length_1": rng.uniform(0.5, 1.5, n)}
        extra = {"observed": env.observe(states)} if observed else {}
        want = env.step_arrays(states, actions, None, params, **extra)
        got = env.step(states, actions, None, params, **extra)
        assert got.flags.c_contiguous and got.dtype == np.float64
        assert same_bits(got, want), trial


@pytest.mark.parametrize("per_row", [False, True])
@pytest.mark.parametrize("observed", [False, True])
def test_pendulum_kernels_are_the_numpy_step_and_observation_bit_for_bit(per_row, observed):
    """Clipped torques and speeds, NaN and infinite entries, per-row or scalar parameters
    (every one of them), the observation given or not; the observation of a batch by the
    kernel, of a trajectory ``(B, 1, 2)`` by the numpy formulas."""
    rng = np.random.default_rng(31 + 2 * per_row + observed)
    env = make_env("pendulum", {"g": 9.5, "l": 1.3})
    for trial in range(40):
        n = int(rng.integers(1, 700))
        states = rng.uniform(-1, 1, (n, 2)) * np.array([np.pi, 8.0]) * rng.uniform(0.01, 40)
        actions = rng.uniform(-1.3, 1.3, (n, 1))
        if trial % 5 == 0:
            states[rng.integers(0, n, 3), rng.integers(0, 2, 3)] = rng.choice(
                [np.nan, np.inf, -np.inf], 3)
            actions[rng.integers(0, n, 2)] = np.nan
        params = None
        if per_row:
            params = {name: rng.uniform(low, high, n) for name, low, high in (
                ("g", 5, 15), ("m", 0.5, 2), ("l", 0.5, 2), ("dt", 0.01, 0.1),
                ("max_torque", 0.5, 3), ("max_speed", 4, 12))}
        with np.errstate(invalid="ignore"):   # the cos and sin of an infinite angle
            obs = env.observe(states)
            assert same_bits(obs, env.observe_arrays(states[:, None, :])[:, 0]), trial
            extra = {"observed": obs} if observed else {}
            want = env.step_arrays(states, actions, None, params)
            got = env.step(states, actions, None, params, **extra)
        assert got.shape == (n, 2) and same_bits(got, want), trial
    assert {"pendulum_step", "pendulum_observe"} <= set(vars(jit.kernels()))
    with pytest.raises(IndexError):   # a state too narrow: numpy's error, no read past it
        env.step(np.zeros((3, 1)), np.zeros((3, 1)))
    with np.errstate(invalid="ignore"):
        wrong = env.step(states, actions, None, params, observed=obs[:, :2])   # ignored
        assert same_bits(wrong, env.step_arrays(states, actions, None, params))


def test_acrobot_kernel_leaves_other_shapes_to_the_numpy_form():
    """The kernel reads without bounds checks: a state too narrow gets numpy's error, an
    observation too narrow that of the numpy step, never a read past either."""
    env = make_env("acrobot")
    env.step(np.zeros((3, 4)), np.zeros((3, 1)))
    assert "acrobot_rk4" in vars(jit.kernels())
    with pytest.raises(ValueError):
        env.step(np.zeros((3, 3)), np.zeros((3, 1)))
    with pytest.raises(IndexError):
        env.step(np.zeros((3, 4)), np.zeros((3, 1)), observed=np.zeros((3, 2)))


def test_acrobot_kernel_follows_a_whole_rollout():
    """500 closed-loop steps (the actions depend on the states): any difference would
    grow."""
    rng = np.random.default_rng(5)
    env = make_env("acrobot")
    m = np.repeat(np.linspace(0.2, 1.4, 7), 40)
    m.flags.writeable = False
    params = {"link_mass_1": m, "link_mass_2": m}
    a = b = env.reset(rng, n=m.size)
    for t in range(500):
        a = env.step(a, np.sin(3 * a[:, 2:3] + t), None, params, observed=env.observe(a))
        b = env.step_arrays(b, np.sin(3 * b[:, 2:3] + t), None, params)
    assert same_bits(a, b) and np.isfinite(a).all()


def test_acrobot_kernel_leaves_an_infinite_angle_instead_of_wrapping_forever():
    env = make_env("acrobot")
    states = np.array([[np.inf, 0.0, 0.0, 0.0], [0.0, -np.inf, 1.0, 1.0], [0.1, 0.2, 0.3, 0.4]])
    out = env.step(states, np.zeros((3, 1)))
    assert np.isnan(out[0, 0]) or np.isinf(out[0, 0])
    assert same_bits(out[2], env.step_arrays(states[2:], np.zeros((1, 1)))[0])


def test_spectrl_jit_0_runs_the_numpy_form():
    code = ("from spectrl_dsl import jit; import sys; "
            "sys.exit(0 if jit.kernels() is None else 1)")
    env = dict(os.environ, SPECTRL_JIT="0")
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0


@pytest.mark.parametrize("noise", ["zero", "scalar", "per_row", "generator"])
def test_car2d_kernel_is_the_numpy_step_bit_for_bit(noise):
    from spectrl_dsl.envs.base import PreDrawnNoise

    rng = np.random.default_rng(len(noise))
    env = make_env("car2d", {"noise": 0.0 if noise == "zero" else 0.05})
    for trial in range(30):
        n = int(rng.integers(1, 700))
        states = rng.normal(0, 5, (n, 2))
        actions = rng.uniform(-1.5, 1.5, (n, 2))
        actions[rng.integers(0, n, 2), rng.integers(0, 2, 2)] = (np.nan, -0.0)
        params = {"max_speed": rng.uniform(0.5, 2, n)} if trial % 2 else None
        if noise == "per_row":
            params = dict(params or {}, noise=np.where(rng.random(n) < 0.3, 0.0, 0.1))
        if noise == "generator":   # each draws the same numbers from its own generator
            want = env.step_arrays(states, actions, np.random.default_rng(trial), params)
            got = env.step(states, actions, np.random.default_rng(trial), params)
        else:
            z = PreDrawnNoise(rng.uniform(-1, 1, (n, 2)))
            want, got = env.step_arrays(states, actions, z, params), env.step(states, actions, z, params)
        assert same_bits(got, want), trial


def test_car2d_kernel_still_asks_for_a_generator_when_there_is_noise():
    env = make_env("car2d", {"noise": 0.1})
    with pytest.raises(ValueError, match="random generator"):
        env.step(np.zeros((3, 2)), np.zeros((3, 2)))


@pytest.mark.parametrize("per_row", [False, True])
def test_arm_observation_kernel_is_the_numpy_formula_bit_for_bit(per_row):
    """A batch ``(B, 2)`` takes the kernel; the same states as a trajectory ``(B, 1, 2)``
    take the numpy formulas."""
    rng = np.random.default_rng(9 + per_row)
    env = make_env("arm2link")
    for trial in range(30):
        n = int(rng.integers(1, 700))
        states = rng.uniform(-1, 1, (n, 2)) * rng.uniform(0.1, 30)
        states[rng.integers(0, n, 2), 0] = np.nan
        params = {"l1": rng.uniform(5, 15, n), "l2": rng.uniform(5, 15, n)} if per_row else None
        got = env.observe(states, params)
        want = env.observe(states[:, None, :], params)[:, 0]
        assert got.shape == (n, 4) and same_bits(got, want), trial


def test_acrobot_observation_kernel_is_the_numpy_formula_bit_for_bit():
    """A batch ``(B, 4)`` takes the kernel (its angles' cos and sin by one ``sincos`` each);
    the same states as a trajectory ``(B, 1, 4)`` take the numpy formulas."""
    rng = np.random.default_rng(17)
    env = make_env("acrobot")
    env.observe(np.zeros((1, 4)))
    assert "acrobot_observe" in vars(jit.kernels())   # the batch took the kernel
    for trial in range(30):
        n = int(rng.integers(1, 700))
        states = rng.uniform(-1, 1, (n, 4)) * rng.choice([1.0, 40.0, 1e6, 1e300], (n, 4))
        states[rng.integers(0, n, 3), rng.integers(0, 4, 3)] = rng.choice(
            [np.nan, np.inf, -np.inf, 0.0, -0.0, np.pi], 3)
        with np.errstate(invalid="ignore"):   # the cos and sin of an infinite angle
            got = env.observe(states)
            want = env.observe_arrays(states[:, None, :])[:, 0]
        assert got.shape == (n, 6) and same_bits(got, want), trial
    odd = states[:, :3]   # not a state's width: the numpy formulas, whatever they make of it
    with np.errstate(invalid="ignore"):
        assert same_bits(env.observe(odd), env.observe_arrays(odd))


def test_arm_step_kernel_is_the_numpy_step_bit_for_bit():
    rng = np.random.default_rng(13)
    env = make_env("arm2link")
    for trial in range(30):
        n = int(rng.integers(1, 700))
        states = rng.uniform(-7, 7, (n, 2))
        actions = rng.uniform(-1.5, 1.5, (n, 2))
        actions[rng.integers(0, n, 2), rng.integers(0, 2, 2)] = (np.nan, -0.0)
        params = {"max_step": rng.uniform(0.05, 0.5, n)} if trial % 2 else None
        assert same_bits(env.step(states, actions, None, params),
                     env.step_arrays(states, actions, None, params)), trial


@pytest.mark.parametrize("name", ["car2d", "arm2link", "acrobot", "pendulum"])
def test_read_only_inputs_take_the_kernel_too(name):
    """One signature per kernel, compiled ahead of the call: read-only arrays (a frozen
    batch, a memory-mapped file) are accepted as inputs, with the same bits."""
    env = make_env(name)
    rng = np.random.default_rng(5)
    states = env.reset(rng, n=40)
    actions = rng.uniform(-1, 1, (40, env.action_dim))
    for array in (states, actions):
        array.flags.writeable = False
    assert same_bits(env.step(states, actions, np.random.default_rng(0)),
                 env.step_arrays(states, actions, np.random.default_rng(0)))
    assert same_bits(env.observe(states), env.observe(np.array(states)))


def test_a_kernel_has_its_one_signature_and_compiles_nothing_at_a_call():
    kernel = jit.kernels().arm_step
    assert len(kernel.signatures) == 1
    with pytest.raises(TypeError):   # float32 states: no second compile behind the caller's back
        kernel(np.zeros((3, 2), np.float32), np.zeros((3, 2)), np.ones(1), np.empty((3, 2)))


def _detour_case(rng, lead, boxes):
    """A goal and ``boxes`` boxes per row of ``lead``, some rows' boxes shared, some absent."""
    goal = rng.uniform(-3, 3, lead + (2,))
    centre = rng.uniform(-2, 2, lead + (boxes, 2))
    width = rng.uniform(0.1, 1.5, centre.shape)
    lo, hi = centre - width, centre + width
    if rng.random() < 0.3:   # an empty slot is a NaN box
        lo[..., 0, :] = hi[..., 0, :] = np.nan
    return goal, lo, hi, float(rng.uniform(0, 0.8))


@pytest.mark.parametrize("lead", [(), (1,), (57,), (400,), (3, 7)])
def test_detour_kernel_is_the_numpy_waypoint_bit_for_bit(lead):
    """``DetourPlan.next`` (the kernel) against ``next_arrays``: positions everywhere, on the
    goal, inside a box and NaN; the detoured rows are most of them."""
    from spectrl_dsl.learn.observation import DetourPlan

    rng = np.random.default_rng(len(lead) + sum(lead))
    detoured = 0
    for trial in range(max(60, 2000 // int(np.prod(lead)))):
        goal, lo, hi, margin = _detour_case(rng, lead, int(rng.integers(1, 4)))
        pos = rng.uniform(-4, 4, lead + (2,))
        flat = pos.reshape(-1, 2)
        if flat.shape[0] > 1:   # a vertical segment along the grown box's side: 0 / 0 = NaN
            edge = lo.reshape(-1, lo.shape[-2], 2)[-1, -1, 0] - margin / 2
            goal.reshape(-1, 2)[-1, 0] = flat[-1, 0] = edge
        plan = DetourPlan(lead, goal, lo, hi, margin)
        special = trial % 4 == 0 if flat.shape[0] == 1 else True
        if special and trial % 3 == 0:
            flat[rng.integers(0, flat.shape[0])] = goal.reshape(-1, 2)[0]
        elif special and trial % 3 == 1:   # inside a box
            middle = (lo.reshape(-1, 2)[-1] + hi.reshape(-1, 2)[-1]) / 2
            flat[rng.integers(0, flat.shape[0])] = middle
        elif special:
            flat[rng.integers(0, flat.shape[0]), trial % 2] = np.nan
        want = plan.next_arrays(pos)
        assert same_bits(plan.next(pos), want), trial
        detoured += int(np.any(want != goal, axis=-1).sum())
    assert detoured > 50


def test_detour_kernel_takes_a_position_broadcast_to_the_rows():
    from spectrl_dsl.learn.observation import DetourPlan

    rng = np.random.default_rng(2)
    goal, lo, hi, margin = _detour_case(rng, (50,), 2)
    plan = DetourPlan((50,), goal, lo, hi, margin)
    for pos in (np.array([0.3, -0.2]), np.zeros((1, 2))):
        assert same_bits(plan.next(pos), plan.next_arrays(pos))


class _Logged(jit._Kernels):
    """Kernels that note each compile (the first read of a kernel's attribute)."""

    def __init__(self, numba):
        super().__init__(numba)
        self.compiled: list[str] = []

    def __getattr__(self, name):
        if not name.startswith("_") and name in jit._FACTORIES:
            vars(self)["compiled"].append(name)
        return super().__getattr__(name)


def test_a_kernel_is_compiled_once_its_numpy_form_has_cost_a_compile(monkeypatch):
    """Ski rental (``jit.kernel``): ``None`` (the numpy form) and no compile until the numpy
    form has taken ``COMPILE_AFTER_S`` in this process, then the compiled kernel, compiled
    once; a kernel's own condition (numpy's ``arctan2`` being the C library's) still holds it
    back; ``compile_for`` compiles at once; ``SPECTRL_JIT=0`` (no kernels) never compiles."""
    import time

    numba = pytest.importorskip("numba")
    logged = _Logged(numba)
    monkeypatch.setitem(jit._state, "kernels", logged)
    monkeypatch.setattr(jit, "_spent", {})
    monkeypatch.setattr(jit, "COMPILE_AFTER_S", 0.05)
    assert jit.kernel("arm_step") is None
    assert jit.numpy_form("arm_step", time.sleep, 0.02) is None
    assert jit.kernel("arm_step") is None and logged.compiled == []
    jit.numpy_form("arm_step", time.sleep, 0.04)
    assert jit._spent["arm_step"] >= 0.05
    compiled = jit.kernel("arm_step")
    assert compiled is not None and jit.kernel("arm_step") is compiled
    assert logged.compiled == ["arm_step"]
    out = np.empty((3, 2))
    compiled(np.zeros((3, 2)), np.full((3, 2), 2.0), np.array([0.25]), out)
    assert np.array_equal(out, np.full((3, 2), 0.25))   # the action clipped to 1
    # a failed condition: never compiled, however long the numpy form ran
    vars(logged)["exact_atan2"] = False
    jit._spent["car2d_frame_action"] = 10.0
    assert jit.kernel("car2d_frame_action") is None
    jit.compile_for(make_env("car2d"))
    assert logged.compiled == ["arm_step", "car2d_step"]
    monkeypatch.setitem(jit._state, "kernels", None)   # SPECTRL_JIT=0 or no numba
    assert jit.kernel("arm_step") is None and jit.kernel("car2d_step") is None


_SHORT_RUN = """
import sys
import numpy as np
import torch
from spectrl_dsl.envs import make_env
from spectrl_dsl.learn.policy import PolicyShape

env, shape = make_env("car2d"), PolicyShape(2, 2, (30, 30))
rng = np.random.default_rng(0)
states = env.reset(rng, n=50)
policy = shape.prepare(shape.init_params(torch.Generator().manual_seed(0)).repeat(4, 1))
for _ in range(30):
    obs = torch.from_numpy(np.repeat(states[None], 4, axis=0).astype(np.float32))
    states = env.step(states, policy(obs).numpy()[0].astype(np.float64), rng)
print("numba" in sys.modules, np.isfinite(states).all())
"""


def test_a_short_run_neither_compiles_nor_imports_numba():
    """A few dozen small steps of car2d and of its policy (whose first layer is the
    elementwise kernel's) stay numpy's and torch's: numba's import (half a second) and the
    compiles (0.5-1.5 s each) are never paid for."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", _SHORT_RUN], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0 and done.stdout.split() == ["False", "True"], done


_BESIDE = """
import numpy as np
from spectrl_dsl import jit
from spectrl_dsl.envs import make_env

installed = []
real = jit._installed
jit._installed = lambda numba, name, payload: installed.append(name) or real(numba, name, payload)
arm, car = make_env("arm2link", {"max_step": 0.3}), make_env("car2d", {"noise": 0.0})
jit.compile_for(arm, car)   # arm_observe, arm_step, car2d_step: three, so two processes
kernels = jit.kernels()
ready = sorted(n for n in ("arm_observe", "arm_step", "car2d_step") if n in vars(kernels))
rng = np.random.default_rng(5)
same = []
for trial in range(20):
    s = rng.uniform(-9, 9, (int(rng.integers(1, 400)), 2))
    a = rng.uniform(-1.5, 1.5, s.shape)
    s[0] = np.nan
    same.append(np.array_equal(arm.observe(s), arm._observation_arrays(s, arm.resolve(None, len(s))), equal_nan=True))
    same.append(np.array_equal(arm.step(s, a), arm.step_arrays(s, a), equal_nan=True))
    same.append(np.array_equal(car.step(s, a), car.step_arrays(s, a), equal_nan=True))
print(len(installed), ",".join(ready), all(same), jit.kernel("arm_step") is vars(kernels)["arm_step"])
"""


def test_compile_for_shares_the_compiles_with_a_helper_whose_code_gives_the_same_bits():
    """``compile_for`` of three or more kernels compiles some in a forked helper, which sends
    back their machine code (numba's serialised form, over a pipe); installed here, they are
    the kernels (nothing compiles at a call) and give the numpy forms' bits."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", _BESIDE], capture_output=True, text=True,
                          env=env, timeout=180)
    assert done.returncode == 0, done
    count, ready, same, used = done.stdout.split()
    assert int(count) >= 1 and ready == "arm_observe,arm_step,car2d_step", done
    assert same == "True" and used == "True", done


def _fused(x: np.float32, w: np.float32, acc: np.float32) -> np.float32:
    """``fma(x, w, acc)`` in float32, exactly: the exact sum rounded once, to nearest (ties to
    an even significand), a zero's sign by IEEE 754's rule for sums."""
    exact = Fraction(float(x)) * Fraction(float(w)) + Fraction(float(acc))
    if exact == 0:
        product_negative = bool(np.signbit(x) ^ np.signbit(w))
        both_zero = (x == 0 or w == 0) and acc == 0
        negative = both_zero and product_negative and bool(np.signbit(acc))
        return np.float32(-0.0 if negative else 0.0)
    near = np.float32(float(exact))   # the nearest double, then float32: one of three
    candidates = [np.nextafter(near, np.float32(-np.inf)), near,
                  np.nextafter(near, np.float32(np.inf))]
    return min(candidates, key=lambda c: (abs(Fraction(float(c)) - exact),
                                          int(np.array(c).view(np.int32)) & 1))


def _chains(h, w, b, fused: bool):
    """The chain layer's definition, one output at a time: from +0, ``fma(h_j, w_j, acc)`` (or
    ``acc + h_j * w_j`` in float32) over the inputs in order, then ``+ b``."""
    k, fan_in, fan_out = w.shape
    rows = h.shape[0] // k
    out = []
    for n, row in enumerate(h):
        policy = n // rows
        values = []
        for o in range(fan_out):
            acc = np.float32(0.0)
            for j in range(fan_in):
                acc = _fused(row[j], w[policy, j, o], acc) if fused else \
                    np.float32(acc + np.float32(row[j] * w[policy, j, o]))
            values.append(acc if not b.size else np.float32(acc + b[policy, o]))
        out.append(values)
    return np.array(out, dtype=np.float32)


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("fan_out", [1, 2, 8, 9, 13, 32])
@pytest.mark.parametrize("bias", [True, False])
@pytest.mark.parametrize("rows", [3, 9])
def test_chain_layer_is_its_definition_bit_for_bit(fused, fan_out, bias, rows):
    """Issue 14 (twelfth round): the chain layer's outputs, against its definition computed
    exactly (fractions): every row of a tile (two rows, four up to 8 outputs) and those one
    by one after the tiles, whole and partial vectors of outputs, zeros of both signs,
    subnormal and large products; it writes nothing past its output."""
    rng = np.random.default_rng(fan_out + 2 * fused + bias + 7 * rows)
    k, fan_in = 2, 5
    h = rng.standard_normal((k * rows, fan_in)).astype(np.float32)
    w = np.zeros((k, fan_in, jit.CHAIN_LAYER_COLUMNS), dtype=np.float32)
    w[:, :, :fan_out] = rng.standard_normal((k, fan_in, fan_out)) * 10.0 ** rng.integers(
        -3, 4, (k, fan_in, fan_out))
    h[h > 1.2], h[h < -1.2] = 0.0, -0.0
    w[:, 0, :3], h[0, 1], h[1, 2] = -0.0, 1e-30, 3e20
    b = np.zeros((k, jit.CHAIN_LAYER_COLUMNS), dtype=np.float32)
    b[:, :fan_out] = rng.standard_normal((k, fan_out))
    b[0, 0] = -0.0
    b = b if bias else np.zeros((0, 0), dtype=np.float32)
    buffer = np.full((k * rows + 1, fan_out), 7.0, dtype=np.float32)
    out = buffer[:-1]
    jit.kernels().chain_layer(h, w, b, out, rows, fused)
    want = _chains(h, w[:, :, :fan_out], b[:, :fan_out] if bias else b, fused)
    assert same_bits(out, want)
    assert np.all(buffer[-1] == 7.0)


def test_chain_layer_refuses_sizes_that_do_not_fit():
    """The IR has no bounds checks: sizes that do not match are refused before it runs."""
    layer = jit.kernels().chain_layer
    f32 = np.float32
    w, none, h = np.zeros((2, 4, 32), f32), np.zeros((0, 0), f32), np.zeros((6, 4), f32)
    layer(h, w, none, np.zeros((6, 30), f32), 3, True)
    for h, w_, b, out, rows in ((h, w, none, np.zeros((6, 30), f32), 2),
                                (np.zeros((6, 3), f32), w, none, np.zeros((6, 30), f32), 3),
                                (h, w, none, np.zeros((6, 33), f32), 3),
                                (h, w, none, np.zeros((5, 30), f32), 3),
                                (h, w, np.zeros((2, 30), f32), np.zeros((6, 30), f32), 3),
                                (h, w, none, np.zeros((6, 30), f32), -3),
                                (h, np.zeros((2, 4, 16), f32), none, np.zeros((6, 8), f32), 3)):
        with pytest.raises(ValueError, match="sizes do not match"):
            layer(h, w_, b, out, rows, True)


_CHAIN_BESIDE = """
import numpy as np
from spectrl_dsl import jit

installed = []
real = jit._installed
jit._installed = lambda numba, name, payload: installed.append(name) or real(numba, name, payload)
jit._halves = lambda names: ["chain_layer"]   # the helper compiles the chain layer
class User:
    compiled_kernels = ("chain_layer", "arm_step", "arm_observe")
jit.compile_for(User())
here = jit._FACTORIES["chain_layer"](jit.kernels()._numba)   # compiled in this process
rng = np.random.default_rng(3)
same = []
for fused in (True, False):
    h = rng.standard_normal((10, 7)).astype(np.float32)
    w = rng.standard_normal((2, 7, 32)).astype(np.float32)
    b = rng.standard_normal((2, 32)).astype(np.float32)
    a, c = np.empty((10, 30), np.float32), np.empty((10, 30), np.float32)
    jit.kernels().chain_layer(h, w, b, a, 5, fused)
    here(h, w, b, c, 5, fused)
    same.append(np.array_equal(a.view(np.int32), c.view(np.int32)))
print(",".join(installed), all(same))
"""


def test_the_chain_layer_compiled_by_the_helper_is_the_same_code():
    """The chain layer's LLVM IR comes back from ``compile_for``'s helper as machine code that
    gives the bits of the same kernel compiled here."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", _CHAIN_BESIDE], capture_output=True, text=True,
                          env=env, timeout=180)
    assert done.returncode == 0 and done.stdout.split() == ["chain_layer", "True"], done


_AHEAD = """
import os, sys, time
import numpy as np
from spectrl_dsl import jit

log, scenario = sys.argv[1], sys.argv[2]
compile_here = jit._Kernels.__getattr__
def logged(self, name):
    if name in jit._FACTORIES:
        with open(log, "a") as handle:
            handle.write(f"{os.getpid()} {name}\\n")
    return compile_here(self, name)
jit._Kernels.__getattr__ = logged

class User:
    compiled_kernels = ("arm_step", "acrobot_rk4", "pendulum_step")

def no_children():
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return True
    return False

if scenario == "share":
    # arm_step, then the costly acrobot_rk4; chain_layer is never needed, nope is no kernel
    jit.compile_ahead(lambda: ["arm_step", "nope", "acrobot_rk4", "chain_layer"])
    ahead = jit._state["ahead"]
    while sum(ahead.table[:]) < 2:   # the helper is on acrobot_rk4 (about a second)
        time.sleep(0.01)
    jit.compile_for(User())
    compiled = jit.kernels()
    fresh = jit._FACTORIES["arm_step"](compiled._numba)   # compiled here, for the bits
    rng = np.random.default_rng(0)
    states, actions = rng.standard_normal((50, 2)), 3 * rng.standard_normal((50, 2))
    a, b = np.empty((50, 2)), np.empty((50, 2))
    compiled.arm_step(states, actions, np.array([0.3]), a)
    fresh(states, actions, np.array([0.3]), b)
    print(os.getpid(), np.array_equal(a, b), all(n in vars(compiled) for n in User.compiled_kernels),
          "chain_layer" in vars(compiled), no_children())
elif scenario == "cancel":
    jit.compile_ahead(lambda: ["acrobot_rk4"])
    jit.cancel_ahead()
    print(os.getpid(), "ahead" not in jit._state, no_children())
elif scenario == "fails":
    jit.compile_ahead(lambda: 1 / 0)
    jit.compile_for(User())
    print(os.getpid(), all(n in vars(jit.kernels()) for n in User.compiled_kernels), no_children())
else:   # nothing to compile: the helper is ended at once
    jit.compile_ahead(lambda: ["acrobot_rk4"])
    jit.compile_for()
    print(os.getpid(), "ahead" not in jit._state, no_children())
"""


def _ahead(tmp_path, scenario: str) -> tuple[list[str], list[tuple[str, str]]]:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    log = tmp_path / f"{scenario}.log"
    done = subprocess.run([sys.executable, "-c", _AHEAD, str(log), scenario], capture_output=True,
                          text=True, env=env, timeout=180)
    assert done.returncode == 0, done
    compiles = [tuple(line.split()) for line in log.read_text().splitlines()] \
        if log.exists() else []
    return done.stdout.split(), compiles


@pytest.mark.skipif(jit.kernels() is None or not hasattr(os, "fork"), reason="no kernels here")
def test_compile_ahead_shares_the_kernels_with_compile_for(tmp_path):
    """The helper started ahead compiles what it claims first (arm_step, then acrobot_rk4
    while compile_for arrives), compile_for compiles the rest here (pendulum_step) and skips
    what no user names (chain_layer); no kernel is compiled twice, the helper's give the
    bits of the same kernel compiled here, and the helper is reaped."""
    out, compiles = _ahead(tmp_path, "share")
    main = out[0]
    assert out[1:] == ["True", "True", "False", "True"]
    by_name = {}
    for pid, name in compiles:
        by_name.setdefault(name, []).append(pid)
    helper = set(by_name["arm_step"] + by_name["acrobot_rk4"])
    assert len(helper) == 1 and main not in helper
    assert by_name == {"arm_step": list(helper), "acrobot_rk4": list(helper),
                       "pendulum_step": [main]}


@pytest.mark.skipif(jit.kernels() is None or not hasattr(os, "fork"), reason="no kernels here")
@pytest.mark.parametrize("scenario", ["cancel", "fails", "nothing"])
def test_compile_ahead_ends_its_helper(tmp_path, scenario):
    """A cancelled helper, a helper whose list fails, and one compile_for has nothing for:
    each is ended and reaped, and compile_for compiles here whatever it needs."""
    out, compiles = _ahead(tmp_path, scenario)
    assert out[1:] == ["True", "True"]
    if scenario == "fails":
        assert sorted(compiles) == sorted((out[0], n) for n in ("arm_step", "acrobot_rk4",
                                                                "pendulum_step"))
    if scenario == "nothing":
        assert all(pid != out[0] for pid, _ in compiles)   # none compiled here
