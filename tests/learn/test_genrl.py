"""Algorithm 1 over the IR: stacked predicates, edge reward, path switching, failures, settings."""

import numpy as np
import pytest
import torch

from spectrl_dsl.envs import make_env
from spectrl_dsl.envs.monitor import PathEdge, monitor_path
from spectrl_dsl.envs.predicates import robustness
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.learn.genrl import (SettingError, TrainingError, derive_seed, effective_settings,
                                     parse_override, train)
from spectrl_dsl.learn.policy import PolicyShape
from spectrl_dsl.learn.rollout import StackedPred, StartPool, edge_reward, rollout_path
from spectrl_dsl.pipeline import compile_file, compile_source

TINY = {"iterations": 5, "kappa_iterations": 5, "edge_rollouts": 20, "train_rollouts": 2,
        "directions": 4, "top_directions": 2, "hidden": (8,)}


def _fake_base(problem, config, theta0, rollouts, rng, gen, callback):
    """A stand-in for ``train_base_policy``: theta0 itself, an empty normaliser."""
    from types import SimpleNamespace

    from spectrl_dsl.learn.policy import ObsNormalizer

    return SimpleNamespace(best_params=theta0, best_reward=0.0, history=[]), ObsNormalizer(2)


def _kappa_recorder(fitted, what=lambda template, instances: template.structure):
    """A stand-in for ``train_kappa`` that records ``what`` of every fit and returns the identity."""
    from types import SimpleNamespace

    def fake_kappa(problem, template, base, norm, instances, config, rollouts, temperature, rng,
                   gen, kappa0=None, callback=None, regularization=0.0):
        fitted.append(what(template, instances))
        return SimpleNamespace(best_params=template.flatten(template.identity()), best_reward=-1.0,
                               history=[SimpleNamespace(reward=-1.0)])
    return fake_kappa


@pytest.mark.parametrize("example", ["choice", "tower", "nreach_obs", "pick_drop_opposite"])
def test_stacked_predicates_equal_per_instance_robustness(example):
    ir = compile_file(f"examples/{example}.spec")
    instances = [instantiate(ir, i) for i in range(4)]
    env = make_env(ir.env.name, instances[0].params)
    rng = np.random.default_rng(0)
    states = rng.normal(0, 5, size=(40, 7, env.state_dim))
    q = env.quantities(states)
    rows = rng.integers(0, 4, size=40)
    for edge in ir.edges:
        for which in ("target", "safety"):
            preds = [getattr(inst.edge(*edge.key), which) for inst in instances]
            got = StackedPred(preds).robustness(q, rows)
            for b in range(40):
                sub = {k: v[b:b + 1] for k, v in q.items()}
                want = robustness(preds[rows[b]], sub)[0]
                np.testing.assert_allclose(got[b], want, rtol=1e-12, atol=1e-12)


def test_edge_rollouts_read_the_arms_quantities_off_their_observations():
    """Issue 14: rollout_edge takes the arm's quantities from the observations it made
    (Arm2Link.quantities_from_obs); the rollouts are the same bits as with env.quantities."""
    from spectrl_dsl.envs.arm2link import Arm2Link, forward_kinematics
    from spectrl_dsl.learn.rollout import RowParams, rollout_edge

    class Recomputed(Arm2Link):   # the same arm, quantities recomputed from the states
        quantities_from_obs = None

        def quantities(self, states, params=None):   # the formulas before issue 14
            x, y = forward_kinematics(states[..., 0], states[..., 1], self.params["l1"],
                                      self.params["l2"])
            pos = np.stack([x, y], axis=-1)
            return {"position": pos, "obs": np.concatenate([pos, states], axis=-1)}

    ir = compile_file("examples/tower.spec")
    instances = [instantiate(ir, i) for i in range(3)]
    edges = [inst.edge(*ir.edges[0].key) for inst in instances]
    shape = PolicyShape(4, 2, (8,))
    params = shape.init_params(torch.Generator().manual_seed(1)).repeat(6, 1)
    params += 0.1 * torch.randn(params.shape, generator=torch.Generator().manual_seed(2))
    rows = np.repeat(np.tile(np.arange(3), 2), 4)
    outs = []
    for cls in (Arm2Link, Recomputed):
        env = cls(instances[0].params)
        starts = env.reset(np.random.default_rng(0), instances[0].init, n=24).reshape(6, 4, 2)
        outs.append(rollout_edge(env, shape, params, starts, rows,
                                 StackedPred([e.target for e in edges]),
                                 StackedPred([e.safety for e in edges]),
                                 RowParams.from_instances([i.params for i in instances]), 15,
                                 np.random.default_rng(1), np.zeros(4), np.ones(4), True, 3.0))
    for name in ("reward", "success", "reached", "hit_time", "observations"):
        assert np.array_equal(getattr(outs[0], name), getattr(outs[1], name)), name


def test_edge_rollouts_draw_the_horizons_noise_in_one_call():
    """Issue 14: car2d's noise for a whole edge rollout is ``env.step_noise(rng, B,
    horizon)``, drawn before the first step (one rejection sampler over every step); step
    ``t`` adds row ``t`` of it. A rollout that drew per step (the stream before) differs."""
    from spectrl_dsl.envs.base import PreDrawnNoise
    from spectrl_dsl.learn.rollout import RowParams, _act, rollout_edge

    ir = compile_file("examples/choice.spec")
    instances = [instantiate(ir, i) for i in range(2)]
    edges = [inst.edge(*ir.edges[0].key) for inst in instances]
    env = make_env(ir.env.name, instances[0].params)
    assert float(env.params["noise"]) > 0
    shape = PolicyShape(env.obs_dim, env.action_dim, (8,))
    params = shape.init_params(torch.Generator().manual_seed(1)).repeat(4, 1)
    params += 0.1 * torch.randn(params.shape, generator=torch.Generator().manual_seed(2))
    rows = np.repeat(np.tile(np.arange(2), 2), 3)
    starts = env.reset(np.random.default_rng(0), instances[0].init, n=12).reshape(4, 3, -1)
    row_params = RowParams.from_instances([i.params for i in instances])
    horizon, mean, std = 7, np.zeros(env.obs_dim), np.ones(env.obs_dim)
    out = rollout_edge(env, shape, params, starts, rows, StackedPred([e.target for e in edges]),
                       StackedPred([e.safety for e in edges]), row_params, horizon,
                       np.random.default_rng(5), mean, std, True, 3.0)
    env_params = row_params.rows(rows) or None
    noise = env.step_noise(np.random.default_rng(5), 12, horizon, env_params)
    policy = shape.prepare(params)
    by_row, per_step = starts.reshape(12, -1).copy(), starts.reshape(12, -1).copy()
    step_rng = np.random.default_rng(5)
    for t in range(horizon):
        for s, draw in ((by_row, PreDrawnNoise(noise[t])), (per_step, step_rng)):
            a = _act(policy, env.observe(s, env_params).reshape(4, 3, -1), mean, std)
            s[...] = env.step(s, a.reshape(12, -1), draw, env_params)
        assert np.array_equal(out.observations[:, t + 1], env.observe(by_row, env_params))
    assert not np.array_equal(by_row, per_step)


def test_wrappers_forward_step_noise_only_where_the_environment_has_it():
    """An ``InputEnv`` strips its own parameters before the wrapped ``step_noise``, and has
    no ``step_noise`` where the wrapped environment has none (its rollouts then draw step
    by step from the generator, as before)."""
    from spectrl_dsl.envs.base import InputEnv

    car = make_env("car2d", {"noise": 0.2})
    wrapped = InputEnv(car, ["index"], car.obs_dim + 1)
    per_row = {"index": np.arange(3.0), "noise": np.array([0.1, 0.2, 0.3])}
    got = wrapped.step_noise(np.random.default_rng(3), 3, 4, per_row)
    want = car.step_noise(np.random.default_rng(3), 3, 4, {"noise": per_row["noise"]})
    assert got.shape == (4, 3, 2) and np.array_equal(got, want)
    assert wrapped.step_noise(np.random.default_rng(3), 3, 4, {"index": np.arange(3.0),
                                                              "noise": np.zeros(3)}) is None

    class NoNoise:
        obs_dim = 2

    assert not hasattr(InputEnv(NoNoise(), ["index"], 3), "step_noise")


def test_edge_reward_freezes_on_success_and_penalises_unsafe_steps():
    r = np.array([[-3.0, -2.0, 0.5, 2.0],     # reached at t = 2, then frozen at 0.5
                  [-3.0, -2.0, -1.5, -0.5],   # never reached, safe
                  [-3.0, 1.0, 2.0, 3.0],      # unsafe from t = 1 on: never counts as reached
                  [0.5, -1.0, -1.0, -1.0]])   # in the target at s_0
    safe = np.array([[True] * 4, [True] * 4, [True, False, True, True], [True] * 4])
    reward, success, first = edge_reward(r, safe, allow_start=False)
    np.testing.assert_allclose(reward, [(-2 + 0.5 + 0.5) / 3, (-2 - 1.5 - 0.5) / 3, (-1 - 1 - 1) / 3,
                                        -1.0])
    assert success.tolist() == [True, False, False, False]
    assert first.tolist() == [2, -1, -1, -1]
    reward, success, first = edge_reward(r, safe, allow_start=True)
    assert success.tolist() == [True, False, False, True] and first[3] == 0
    assert reward[3] == pytest.approx(0.5)


def _edge_reward_reference(target_r, safe, allow_start, safety_penalty=0.0):
    """The definition written out with nested ``np.where`` (every branch at every step)."""
    B, N = target_r.shape
    safe_so_far = np.logical_and.accumulate(safe, axis=1)
    hit = (target_r > 0) & safe_so_far
    if not allow_start:
        hit[:, 0] = False
    success = hit.any(axis=1)
    first = np.where(success, hit.argmax(axis=1), -1)
    frozen = target_r[np.arange(B), np.maximum(first, 0)][:, None]
    after = success[:, None] & (np.arange(N)[None, :] >= first[:, None])
    values = np.where(after, frozen,
                      np.where(safe_so_far, target_r, np.minimum(target_r, -1.0) - safety_penalty))
    return (values[:, 1:].mean(axis=1) if N > 1 else values[:, 0]), success, first


def test_edge_reward_is_its_definition_bit_for_bit():
    """Random robustness (NaN, zeros, float32, Fortran order) and safety tables, every case
    of ``allow_start`` and the penalty: the same rewards, successes and hit times, bits and
    dtypes, as the nested-where definition, including all-safe tables (the fast path)."""
    rng = np.random.default_rng(3)
    for trial in range(400):
        B, N = int(rng.integers(1, 30)), int(rng.integers(1, 25))
        r = rng.normal(rng.normal(), 1.0, (B, N))
        if trial % 3 == 0:
            r[rng.random((B, N)) < 0.1] = np.nan
        if trial % 4 == 0:
            r[rng.random((B, N)) < 0.2] = 0.0
        if trial % 5 == 0:
            r = np.asfortranarray(r)
        if trial % 7 == 0:
            r = r.astype(np.float32)
        safe = np.ones((B, N), bool) if trial % 2 else rng.random((B, N)) > 0.2 * rng.random()
        allow, penalty = bool(trial % 4 < 2), float(trial % 3)
        got = edge_reward(r, safe, allow, penalty)
        want = _edge_reward_reference(r, safe, allow, penalty)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape and g.tobytes() == w.tobytes(), trial


def test_time_major_arrays_are_swapped_as_a_plain_transpose_copy():
    from spectrl_dsl.learn.rollout import _swap_leading

    rng = np.random.default_rng(0)
    for shape in ((3, 4, 2), (1, 5, 1), (7, 1, 3), (16, 30, 6), (0, 3, 2), (3, 0, 2)):
        a = rng.normal(size=shape)
        for x in (a, a[:, 1:], a[:, ::2], a.astype(np.float32), a[..., ::2]):
            got, want = _swap_leading(x), x.transpose(1, 0, 2).copy()
            assert got.flags.c_contiguous and got.dtype == want.dtype
            assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_safety_penalty_is_charged_on_every_step_after_a_violation_only():
    r = np.array([[-3.0, 1.0, 2.0, 3.0],     # unsafe from t = 1 on
                  [-3.0, -2.0, 0.5, 2.0],    # safe and reached: the penalty never applies
                  [-3.0, -2.0, -0.5, -0.2]])  # unsafe only from t = 3 on
    safe = np.array([[True, False, True, True], [True] * 4, [True, True, True, False]])
    plain, _, _ = edge_reward(r, safe, allow_start=False)
    charged, success, _ = edge_reward(r, safe, allow_start=False, safety_penalty=3.0)
    np.testing.assert_allclose(charged - plain, [-3.0, 0.0, -1.0])  # 3 per unsafe step, over 3 steps
    assert success.tolist() == [False, True, False]
    # A crash that ends near the target no longer beats a safe detour that stops short:
    crash = np.array([[-3.0, -2.0, -1.0, -0.5]]), np.array([[True, False, False, False]])
    detour = np.array([[-3.0, -2.5, -2.0, -1.5]]), np.array([[True] * 4])
    assert edge_reward(*crash, False)[0] > edge_reward(*detour, False)[0]
    assert edge_reward(*crash, False, 3.0)[0] < edge_reward(*detour, False, 3.0)[0]


def test_start_pool_samples_only_from_each_rows_instance():
    pool = StartPool.from_list([np.zeros((3, 2)), np.ones((5, 2)), np.full((1, 2), 7.0)], 2)
    rows = np.array([0, 1, 2, 1, 0, 2] * 50)
    starts = pool.sample(rows, np.random.default_rng(1))
    np.testing.assert_array_equal(starts[:, 0], np.array([0.0, 1.0, 7.0])[rows])
    with pytest.raises(ValueError):
        StartPool.from_list([np.zeros((0, 2))], 2)


def test_path_rollout_switches_where_the_path_monitor_does():
    ir = compile_source("env car2d(noise = 0)\npred a = reach((3, 0), 1)\npred b = reach((3, 4), 1)\n"
                        "task t { spec achieve a; achieve b }\n")
    inst = instantiate(ir, 0)
    env = make_env("car2d", inst.params)
    shape = PolicyShape(2, 2, (4,))
    # Policy 0 drives right (a = (1, 0)), policy 1 drives up (heading pi/2): zero weights,
    # output biases atanh of the wanted action.
    params = torch.zeros(2, shape.num_params)
    offset, out, fan_in = shape.layers[-1]
    bias = slice(offset + out * fan_in, offset + out * fan_in + out)
    params[0, bias] = torch.atanh(torch.tensor([0.999, 0.0]))
    params[1, bias] = torch.atanh(torch.tensor([0.999, 0.5]))
    targets = [inst.edge("v0", "v1").target, inst.edge("v1", "v2").target]
    out = rollout_path(env, shape, params, targets, np.zeros((3, 2)), inst.params, 10,
                       np.random.default_rng(0), np.zeros((2, 2)), np.ones((2, 2)))
    q = env.quantities(out.states)
    result = monitor_path(q, [PathEdge(t) for t in targets])
    assert result.success.all()
    k1 = result.switch_times[0, 0]  # column z: where edge z ends
    assert (out.edge_index[:, :k1] == 0).all() and (out.edge_index[:, k1:] == 1).all()


def test_instance_zero_that_reaches_nothing_fails_loudly_naming_the_edge():
    ir = compile_source("env car2d\npred far = reach((400, 400), 1)\npred b = reach((0, 3), 1)\n"
                        "task t { spec achieve far; achieve b }\ntrain 0..1\n", "far.spec")
    with pytest.raises(TrainingError) as info:
        train(ir, TINY)
    message = str(info.value)
    assert "instance 0 never reaches vertex v1" in message
    assert "v0->v1" in message and "far.spec:" in message


def test_overrides_are_checked_like_learn_settings():
    assert parse_override("iterations=50") == ("iterations", 50)
    assert parse_override("hidden=(16, 16)") == ("hidden", (16, 16))
    assert parse_override("guard_features=inputs") == ("guard_features", "inputs")
    for bad, why in (("iteration=5", "did you mean 'iterations'"), ("iterations=-1", "must be >= 1"),
                     ("iterations=2.5", "must be an integer"), ("threshold=2", r"must be in \[0, 1\]"),
                     ("guard_features=env", "must be one of"), ("iterations", "KEY=VALUE")):
        with pytest.raises(SettingError, match=why):
            parse_override(bad)
    ir = compile_source("env car2d\npred g = reach((1, 1), 1)\ntask t { spec achieve g }\n")
    with pytest.raises(SettingError, match="exceeds directions"):
        effective_settings(ir, {"top_directions": 9, "directions": 4})
    assert effective_settings(ir, seed=3)["seed"] == 3


def test_derived_seeds_are_stable_and_distinct():
    assert derive_seed(0, "base:v0->v1") == derive_seed(0, "base:v0->v1")
    assert len({derive_seed(s, n) for s in (0, 1) for n in ("base:v0->v1", "base:v0->v2")}) == 4
    assert 0 <= derive_seed(5, "x") < 2 ** 63


@pytest.mark.parametrize("success, calls, dropped", [
    ({1: 1.0, 2: 0.95}, [(1, 2)], ()),                 # every instance passes: one kappa run
    ({1: 1.0, 2: 0.5}, [(1, 2), (1, 2)], ()),          # feasible but weak: once more, same instances
    ({1: 0.05, 2: 1.0}, [(1, 2), (2,)], (1,)),         # infeasible: dropped, once more on the rest
])
def test_kappa_is_trained_again_for_weak_or_infeasible_instances(monkeypatch, success, calls, dropped):
    """The second kappa run of an edge (docs/algorithm.md, "Kappa"): without the
    infeasible instances, or on the same instances from the kappa found when one
    of them is feasible but at most the pass threshold; never a third run. The
    penalty weight is passed to every run."""
    from types import SimpleNamespace

    from spectrl_dsl.learn.methods import genrl   # the module whose learners _train_edge calls
    from spectrl_dsl.learn.kappa import KappaTemplate

    shape = PolicyShape(2, 2, (4,))
    template = KappaTemplate(1, shape.num_params)
    problem = SimpleNamespace(instances=(0, 1, 2), shape=shape, safety_penalty=0.0)
    seen = []


    def fake_kappa(problem, template, base, norm, instances, config, rollouts, temperature, rng, gen,
                   kappa0=None, callback=None, regularization=0.0):
        seen.append((tuple(instances), kappa0 is None, regularization))
        step = template.identity().reshape(-1) + 0.01 * len(seen)
        return SimpleNamespace(best_params=step, best_reward=-1.0,
                               history=[SimpleNamespace(reward=-1.0)])

    monkeypatch.setattr(genrl, "train_base_policy", _fake_base)
    monkeypatch.setattr(genrl, "train_kappa", fake_kappa)
    monkeypatch.setattr(genrl, "estimate_success",
                        lambda problem, params, norm, rollouts, rng: SimpleNamespace(success=success))
    settings = effective_settings(compile_file("examples/tower.spec"), TINY)
    result = genrl._train_edge(problem, ("v0", "v1"), "full", template.degree, settings, 0,
                               lambda event: None)
    assert [s[0] for s in seen] == calls
    assert [s[1] for s in seen] == [True] + [False] * (len(calls) - 1)  # the rerun starts from kappa found
    assert all(s[2] == genrl.KAPPA_REGULARIZATION > 0 for s in seen)
    assert result.dropped == dropped
    assert result.kappa_instances == calls[-1]
    assert len(result.kappa_curve) == len(calls)
    assert result.safety_fallback is None  # no penalty, no second base run


@pytest.mark.parametrize("first, second, kept", [(0.95, None, None), (0.2, 0.9, "dirl"),
                                                 (0.5, 0.3, "penalty")])
def test_base_policy_is_trained_again_under_dirls_reward_when_the_penalty_fails(
        monkeypatch, first, second, kept):
    """docs/algorithm.md, "Safety penalty": a base policy trained with the penalty that
    does not pass on instance 0 is trained once more with ``safety_penalty = 0``; the
    more successful of the two is kept, and the artifact records both."""
    from types import SimpleNamespace

    from spectrl_dsl.learn.methods import genrl
    from spectrl_dsl.learn.kappa import KappaTemplate
    from spectrl_dsl.learn.policy import ObsNormalizer

    shape = PolicyShape(2, 2, (4,))
    template = KappaTemplate(1, shape.num_params)
    problem = genrl.EdgeProblem(env=None, shape=shape, instances=(0,), target=None, safety=None,
                                row_params=None, pool=None, horizon=5, allow_start=True,
                                safety_penalty=3.0)
    penalties = []

    def fake_base(problem, config, theta0, rollouts, rng, gen, callback):
        penalties.append(problem.safety_penalty)
        value = float(len(penalties))  # tells the two base policies apart
        return (SimpleNamespace(best_params=torch.full_like(theta0, value), best_reward=0.0, history=[]),
                ObsNormalizer(2))

    def fake_success(problem, params, norm, rollouts, rng):
        assert problem.safety_penalty == 3.0  # measured on the task's own reward settings
        p = first if float(params[0][0]) == 1.0 else second
        return SimpleNamespace(success={0: p})

    monkeypatch.setattr(genrl, "train_base_policy", fake_base)
    monkeypatch.setattr(genrl, "estimate_success", fake_success)
    settings = effective_settings(compile_file("examples/tower.spec"), TINY)
    result = genrl._train_edge(problem, ("v0", "v1"), "full", template.degree, settings, 0,
                               lambda event: None)
    assert penalties == ([3.0] if kept is None else [3.0, 0.0])
    if kept is None:
        assert result.safety_fallback is None and float(result.base[0]) == 1.0
    else:
        assert result.safety_fallback == {"penalty_success": first, "dirl_success": second, "kept": kept}
        assert float(result.base[0]) == (2.0 if kept == "dirl" else 1.0)


@pytest.mark.parametrize("restricted_worst, full_worst, kept", [(0.95, None, None), (0.5, 0.95, "full"),
                                                               (0.5, 0.4, "io_biases")])
def test_restricted_template_falls_back_to_the_full_one(monkeypatch, restricted_worst, full_worst, kept):
    """docs/algorithm.md, "Kappa templates": a restricted template that leaves a training
    instance at or below ``threshold`` is followed by the full template; the template with
    the better worst training success is kept and the artifact records both."""
    from types import SimpleNamespace

    from spectrl_dsl.learn.methods import genrl

    shape = PolicyShape(2, 2, (4,))
    problem = SimpleNamespace(instances=(0, 1, 2), shape=shape, safety_penalty=0.0)
    fitted = []


    fake_kappa = _kappa_recorder(fitted)

    def fake_worst(problem, key, template, base, norm, fit, instances, settings, seed):
        assert instances == (1, 2)   # every reachable instance but 0, dropped or not
        return restricted_worst if template.structure == "io_biases" else full_worst

    monkeypatch.setattr(genrl, "train_base_policy", _fake_base)
    monkeypatch.setattr(genrl, "train_kappa", fake_kappa)
    monkeypatch.setattr(genrl, "_worst_success", fake_worst)
    monkeypatch.setattr(genrl, "estimate_success",
                        lambda problem, params, norm, rollouts, rng: SimpleNamespace(success={1: 1.0, 2: 1.0}))
    settings = effective_settings(compile_file("examples/tower.spec"), TINY)
    result = genrl._train_edge(problem, ("v0", "v1"), "io_biases", 1, settings, 0, lambda event: None)
    if kept is None:
        assert fitted == ["io_biases"] and result.template == "io_biases"
        assert result.template_fallback is None
    else:
        assert fitted == ["io_biases", "full"]
        assert result.template == kept
        assert result.template_fallback == {"requested": "io_biases", "requested_worst": restricted_worst,
                                            "full_worst": full_worst, "kept": kept}
    assert result.metrics()["template"] == result.template


def test_instances_the_restricted_template_drops_count_as_lost(monkeypatch):
    """A restricted template whose pre-processing drops every other instance has lost them:
    the full template is tried (measured on acrobot: io_biases dropped instances 1-4)."""
    from types import SimpleNamespace

    from spectrl_dsl.learn.methods import genrl

    shape = PolicyShape(2, 2, (4,))
    problem = SimpleNamespace(instances=(0, 1, 2), shape=shape, safety_penalty=0.0)
    fitted = []


    fake_kappa = _kappa_recorder(fitted, lambda template, instances: (template.structure, tuple(instances)))

    def fake_success(problem, params, norm, rollouts, rng):
        restricted = fitted[-1][0] == "io_biases"
        return SimpleNamespace(success={1: 0.0 if restricted else 0.95, 2: 0.0 if restricted else 0.97})

    monkeypatch.setattr(genrl, "train_base_policy", _fake_base)
    monkeypatch.setattr(genrl, "train_kappa", fake_kappa)
    monkeypatch.setattr(genrl, "estimate_success", fake_success)
    settings = effective_settings(compile_file("examples/tower.spec"), TINY)
    result = genrl._train_edge(problem, ("v0", "v1"), "io_biases", 1, settings, 0, lambda event: None)
    assert fitted == [("io_biases", (1, 2)), ("full", (1, 2))]
    assert result.template == "full" and result.dropped == ()
    assert result.template_fallback["requested_worst"] == 0.0
    assert result.template_fallback["full_worst"] == 0.95
