"""Batched dynamics against gymnasium's own classic-control envs and hand computations."""

import gymnasium as gym
import numpy as np
import pytest

from spectrl_dsl.envs import make_env
from spectrl_dsl.envs.arm2link import forward_kinematics, inverse_kinematics
from spectrl_dsl.envs.distributions import truncated_standard_normal
from spectrl_dsl.values import Normal, Uniform, Box

STEPS = 60


def _gym_env(gym_id, params):
    u = gym.make(gym_id).unwrapped
    u.reset(seed=0)
    for key, value in params.items():
        setattr(u, key if hasattr(u, key) else key.upper(), value)
    if gym_id == "CartPole-v1":
        u.total_mass = u.masspole + u.masscart
        u.polemass_length = u.masspole * u.length
    return u


def _gym_action(gym_id, a):
    if gym_id == "CartPole-v1":
        return int(a > 0)
    if gym_id == "Acrobot-v1":
        return int(np.round(1.5 * a) + 1)
    return np.array([2.0 * a], dtype=np.float32)


CASES = [("cartpole", "CartPole-v1", {"length": v}) for v in (0.4, 0.8, 1.2)] + \
        [("pendulum", "Pendulum-v1", {"m": v}) for v in (1.0, 1.2)] + \
        [("acrobot", "Acrobot-v1", {"link_mass_1": v, "link_mass_2": v}) for v in (0.2, 0.4)]


@pytest.mark.filterwarnings("ignore:.*already returned terminated")
@pytest.mark.parametrize("name,gym_id,params", CASES)
def test_batched_classic_equals_gymnasium(name, gym_id, params):
    """Per row: its own parameters in one batch, same states into gym, step both."""
    rng = np.random.default_rng(1)
    env = make_env(name)
    B = 4
    states = env.reset(rng, n=B)
    # parameters per row: row 0 the case's value, the others perturbed
    row_params = {k: np.array([v, v * 1.1, v * 0.9, v * 1.3]) for k, v in params.items()}
    refs = []
    for i in range(B):
        ref = _gym_env(gym_id, {k: float(a[i]) for k, a in row_params.items()})
        ref.state = states[i].copy()
        refs.append(ref)
    worst = 0.0
    for _ in range(STEPS):
        # float32-representable actions so Pendulum's float32 action space is exact
        actions = rng.uniform(-1, 1, (B, 1)).astype(np.float32).astype(np.float64)
        states = env.step(states, actions, rng, row_params)
        for i, ref in enumerate(refs):
            ref.step(_gym_action(gym_id, actions[i, 0]))
            worst = max(worst, float(np.abs(np.asarray(ref.state, float) - states[i]).max()))
    assert worst < 1e-6
    obs = env.observe(states)
    gym_obs = np.stack([ref._get_obs() if hasattr(ref, "_get_obs") else
                        (ref._get_ob() if hasattr(ref, "_get_ob") else np.asarray(ref.state))
                        for ref in refs])
    np.testing.assert_allclose(obs, gym_obs, atol=1e-5)


def test_per_row_parameters_change_the_dynamics():
    env = make_env("cartpole")
    s = np.zeros((2, 4)); s[:, 2] = 0.1
    out = env.step(s, np.ones((2, 1)), params={"length": np.array([0.4, 1.2])})
    assert out[0, 3] != out[1, 3]


def test_default_inits_match_gymnasium_ranges():
    rng = np.random.default_rng(0)
    cp = make_env("cartpole").reset(rng, n=1000)
    assert cp.shape == (1000, 4) and np.all(np.abs(cp) <= 0.05)
    pe = make_env("pendulum").reset(rng, n=1000)
    assert np.all(np.abs(pe[:, 0]) <= np.pi) and np.all(np.abs(pe[:, 1]) <= 1) and pe[:, 0].max() > 3
    ac = make_env("acrobot").reset(rng, n=1000)
    assert np.all(np.abs(ac) <= 0.1) and np.array_equal(ac, ac.astype(np.float32))


def test_acrobot_tip_height_and_cartpole_quantities():
    env = make_env("acrobot")
    s = np.array([[0.0, 0.0, 0, 0], [np.pi, 0.0, 0, 0], [np.pi / 2, -np.pi / 2, 0, 0]])
    np.testing.assert_allclose(env.quantities(s)["tip_height"], [-2.0, 2.0, -1.0], atol=1e-12)
    q = make_env("cartpole").quantities(np.array([[0, 0, 0.3, 0.0]]))
    assert q["pole_angle"][0] == 0.3 and q["obs"].shape == (1, 4)



def _acrobot_reference_step(s, torque, m1, m2):
    """gymnasium's Acrobot-v1 ``_dsdt``/``rk4``/wrap/clip, per row, written plainly (the
    expressions as gymnasium's source has them; only ``a`` and the masses are arrays)."""
    l1, lc1, lc2, I1, I2, g, dt = 1.0, 0.5, 0.5, 1.0, 1.0, 9.8, 0.2

    def dsdt(y):
        theta1, theta2, dtheta1, dtheta2 = y[:, 0], y[:, 1], y[:, 2], y[:, 3]
        d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(theta2)) + I1 + I2
        d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(theta2)) + I2
        phi2 = m2 * lc2 * g * np.cos(theta1 + theta2 - np.pi / 2.0)
        phi1 = (-m2 * l1 * lc2 * dtheta2**2 * np.sin(theta2)
                - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * np.sin(theta2)
                + (m1 * lc1 + m2 * l1) * g * np.cos(theta1 - np.pi / 2) + phi2)
        ddtheta2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * np.sin(theta2)
                    - phi2) / (m2 * lc2**2 + I2 - d2**2 / d1)
        ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
        return np.stack([dtheta1, dtheta2, ddtheta1, ddtheta2], axis=1)

    k1 = dsdt(s)
    k2 = dsdt(s + dt / 2.0 * k1)
    k3 = dsdt(s + dt / 2.0 * k2)
    k4 = dsdt(s + dt * k3)
    ns = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    for j in (0, 1):
        while np.any(ns[:, j] > np.pi):
            ns[:, j] = np.where(ns[:, j] > np.pi, ns[:, j] - 2 * np.pi, ns[:, j])
        while np.any(ns[:, j] < -np.pi):
            ns[:, j] = np.where(ns[:, j] < -np.pi, ns[:, j] + 2 * np.pi, ns[:, j])
    ns[:, 2] = np.clip(ns[:, 2], -4 * np.pi, 4 * np.pi)
    ns[:, 3] = np.clip(ns[:, 3], -9 * np.pi, 9 * np.pi)
    return ns


def test_acrobot_is_gymnasiums_formulas_bit_for_bit():
    """The batched acrobot (parameter-only parts once per step, components as rows; the
    numpy forms) computes every value with gymnasium's
    operations in gymnasium's order: the same bits, per-row masses included; its
    quantities read ``cos t1`` off the observations."""
    rng = np.random.default_rng(7)
    env = make_env("acrobot")
    step = env.step
    n = 500
    m1, m2 = rng.uniform(0.2, 1.5, n), rng.uniform(0.2, 1.5, n)
    states = env.reset(rng, n=n)
    trajectory = [states]
    for _ in range(150):
        actions = rng.uniform(-1, 1, (n, 1))
        want = _acrobot_reference_step(states.copy(), np.round(1.5 * actions[:, 0]), m1, m2)
        params = {"link_mass_1": m1, "link_mass_2": m2}
        # a rollout hands the step the observation it made (cos t2, sin t2 read off it)
        observed = step(states, actions, rng, params, observed=env.observe(states))
        states = step(states, actions, rng, params)
        assert np.array_equal(np.asarray(states).view(np.int64), want.view(np.int64))
        assert np.array_equal(np.asarray(observed).view(np.int64), want.view(np.int64))
        trajectory.append(want)
    s = np.stack(trajectory, axis=1)          # (n, 151, 4)
    obs = env.observe(s)
    want = np.stack([np.cos(s[..., 0]), np.sin(s[..., 0]), np.cos(s[..., 1]),
                     np.sin(s[..., 1]), s[..., 2], s[..., 3]], axis=-1)
    assert np.array_equal(obs.view(np.int64), want.view(np.int64))
    tip = -np.cos(s[..., 0]) - np.cos(s[..., 1] + s[..., 0])
    for q in (env.quantities(s), env.quantities_from_obs(s, obs)):
        assert np.array_equal(q["tip_height"].view(np.int64), tip.view(np.int64))
        assert np.array_equal(q["obs"], want)
    # observed step by step (a rollout's layout), then judged at once
    steps = np.stack([env.observe(s[:, t]) for t in range(s.shape[1])], axis=1)
    assert np.array_equal(steps.view(np.int64), want.view(np.int64))


def test_acrobot_keeps_its_constants_only_for_read_only_parameters():
    """The parameter-only parts are kept for the last mapping of read-only arrays (a
    training rollout's ``RowParams.rows``); a writable array changed in place, or another
    mapping, gives the dynamics of the new values, as a fresh environment computes them."""
    rng = np.random.default_rng(11)
    n = 64
    states, actions = make_env("acrobot").reset(rng, n=n), rng.uniform(-1, 1, (n, 1))

    def fresh(m):
        return make_env("acrobot").step(states, actions, None, {"link_mass_1": m.copy(),
                                                                "link_mass_2": m.copy()})

    env = make_env("acrobot")
    light, heavy = np.full(n, 0.3), np.full(n, 1.2)
    for m in (light, heavy):
        m.flags.writeable = False
    for m in (light, light, heavy, light):
        assert np.array_equal(env.step(states, actions, None, {"link_mass_1": m,
                                                               "link_mass_2": m}), fresh(m))
    writable = light.copy()
    mapping = {"link_mass_1": writable, "link_mass_2": writable}
    assert np.array_equal(env.step(states, actions, None, mapping), fresh(light))
    writable[:] = 1.2
    assert np.array_equal(env.step(states, actions, None, mapping), fresh(heavy))
    base = np.full(n, 0.3)                      # a read-only view of an array that changes
    view = base[:]
    view.flags.writeable = False
    mapping = {"link_mass_1": view, "link_mass_2": view}
    assert np.array_equal(env.step(states, actions, None, mapping), fresh(light))
    base[:] = 1.2
    assert np.array_equal(env.step(states, actions, None, mapping), fresh(heavy))


def test_pendulum_is_gymnasiums_formulas_bit_for_bit():
    rng = np.random.default_rng(3)
    env = make_env("pendulum")
    n = 500
    for params in (None, {"m": rng.uniform(0.5, 2.0, n), "l": rng.uniform(0.5, 2.0, n)}):
        states = env.reset(rng, n=n)
        p = env.resolve(params, n)
        g, m, l, dt = p["g"], p["m"], p["l"], p["dt"]
        for _ in range(100):
            actions = rng.uniform(-1.5, 1.5, (n, 1))     # beyond [-1, 1]: clipped
            u = np.clip(p["max_torque"] * np.clip(actions[:, 0], -1, 1), -p["max_torque"],
                        p["max_torque"])
            th, thdot = states[:, 0], states[:, 1]
            newthdot = np.clip(thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt,
                               -p["max_speed"], p["max_speed"])
            want = np.stack([th + newthdot * dt, newthdot], axis=1)
            states = env.step(states, actions, rng, params)
            assert np.array_equal(np.asarray(states).view(np.int64), want.view(np.int64))

def test_arm_kinematics_hand_poses():
    l1, l2 = 10.0, 5.0
    cases = {(0.0, 0.0): (l1 + l2, 0.0), (np.pi / 2, 0.0): (0.0, l1 + l2),
             (0.0, np.pi / 2): (l1, l2), (np.pi, 0.0): (-(l1 + l2), 0.0)}
    for (t1, t2), (x, y) in cases.items():
        np.testing.assert_allclose(forward_kinematics(t1, t2, l1, l2), (x, y), atol=1e-12)
    env = make_env("arm2link", {"l1": l1, "l2": l2})
    obs = env.observe(np.array([[0.0, np.pi / 2]]))
    np.testing.assert_allclose(obs, [[l1, l2, 0.0, np.pi / 2]], atol=1e-12)


def test_arm_observation_is_forward_kinematics_bit_for_bit():
    # observe and quantities write forward_kinematics' operations into one array; the
    # rollouts read the quantities off the observations they made (quantities_from_obs)
    rng = np.random.default_rng(5)
    s = rng.uniform(-7.0, 7.0, (64, 9, 2))
    l1 = rng.uniform(1.0, 10.0, 64)
    env = make_env("arm2link", {"l1": 10.0, "l2": 6.0})
    for params, (a, b) in (({}, (10.0, 6.0)), ({"l1": l1}, (l1[:, None], 6.0))):
        x, y = forward_kinematics(s[..., 0], s[..., 1], a, b)
        want = np.concatenate([np.stack([x, y], axis=-1), s], axis=-1)
        obs = env.observe(s, params or None)
        assert np.array_equal(obs.view(np.int64), want.view(np.int64))
        q = env.quantities(s, params or None)
        assert np.array_equal(q["position"], want[..., :2]) and np.array_equal(q["obs"], want)
        steps = np.stack([env.observe(s[:, t], {"l1": l1} if params else None)
                          for t in range(s.shape[1])], axis=1)
        assert np.array_equal(steps.view(np.int64), want.view(np.int64))


def test_arm_inverse_kinematics_round_trip_and_clipping():
    rng = np.random.default_rng(3)
    l1, l2 = 10.0, 6.0
    r = rng.uniform(l1 - l2 + 1e-6, l1 + l2, 500)
    phi = rng.uniform(-np.pi, np.pi, 500)
    x, y = r * np.cos(phi), r * np.sin(phi)
    t1, t2 = inverse_kinematics(x, y, l1, l2)
    assert np.all((t2 >= 0) & (t2 <= np.pi))
    np.testing.assert_allclose(np.stack(forward_kinematics(t1, t2, l1, l2)), np.stack([x, y]),
                               atol=1e-9)
    # unreachable points go radially onto the annulus
    t1, t2 = inverse_kinematics(np.array([100.0, 1.0]), np.array([0.0, 0.0]), l1, l2)
    np.testing.assert_allclose(np.stack(forward_kinematics(t1, t2, l1, l2)),
                               [[16.0, 4.0], [0.0, 0.0]], atol=1e-9)
    # init distributions are written in end-effector coordinates
    env = make_env("arm2link", {"l1": l1, "l2": l2})
    s = env.reset(rng, Uniform(Box((5.0, 5.0), (5.0, 5.0))), n=3)
    np.testing.assert_allclose(env.quantities(s)["position"], np.full((3, 2), 5.0), atol=1e-9)
    s2 = env.step(s, np.array([[1.0, -1.0]] * 3))
    np.testing.assert_allclose(s2 - s, [[0.2, -0.2]] * 3)


def test_car2d_without_noise_follows_its_equations():
    env = make_env("car2d", {"noise": 0.0, "max_speed": 2.0})
    s = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, -1.0]])
    a = np.array([[1.0, 0.0], [-1.0, 0.3], [0.0, 0.5]])
    speed = 2.0 * (0.5 * a[:, 0] + 0.5)
    expected = s + speed[:, None] * np.stack([np.cos(np.pi * a[:, 1]), np.sin(np.pi * a[:, 1])], 1)
    np.testing.assert_allclose(env.step(s, a), expected, atol=1e-12)
    np.testing.assert_allclose(env.step(s, a)[0], [2.0, 0.0])


def test_car2d_seeded_noise_is_truncated_normal_and_reproducible():
    env = make_env("car2d", {"noise": 0.05})
    s = np.zeros((2000, 2))
    a = np.tile([0.0, 0.0], (2000, 1))  # speed 0.5 along +x
    out1 = env.step(s, a, np.random.default_rng(7))
    out2 = env.step(s, a, np.random.default_rng(7))
    np.testing.assert_array_equal(out1, out2)
    z = (out1 - np.array([0.5, 0.0])) / 0.05
    assert np.all(np.abs(z) <= 1.0 + 1e-9) and z.std() > 0.4
    # the same as drawing the documented noise directly
    expected = np.array([0.5, 0.0]) + 0.05 * truncated_standard_normal((2000, 2), 1.0,
                                                                       np.random.default_rng(7))
    np.testing.assert_allclose(out1, expected, atol=1e-12)
    with pytest.raises(ValueError):
        env.step(s, a)


def test_mixed_init_parts_and_trajectory_quantities():
    rng = np.random.default_rng(0)
    env = make_env("car2d")
    s = env.reset(rng, [(Normal((5.0, 0.0), 0.3), 3), (Uniform(Box((0, 0), (1, 1))), 2)])
    assert s.shape == (5, 2)
    assert np.all(np.abs(s[:3] - [5.0, 0.0]) <= 0.3) and np.all((s[3:] >= 0) & (s[3:] <= 1))
    arm = make_env("arm2link")
    traj = np.zeros((3, 7, 2))
    q = arm.quantities(traj, params={"l1": np.array([1.0, 2.0, 3.0])})
    assert q["position"].shape == (3, 7, 2)
    np.testing.assert_allclose(q["position"][:, 0, 0], [11.0, 12.0, 13.0])
