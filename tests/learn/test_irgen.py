"""The genrl-ir method: observations built from each instance's own predicates
(``learn/observation.py``), the edge learner (``learn/irgen.py``), and its artifact."""

from __future__ import annotations

import numpy as np
import pytest

from spectrl_dsl.envs import make_env
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.learn.observation import (ObservationLayout, ObservedEnv, avoided_boxes,
                                           edge_features, plan_layout, target_point)
from spectrl_dsl.pipeline import compile_source
from spectrl_dsl.values import Ball, Box

OBSTACLE = """
env car2d
region obs = box((1, 3), (5, 5))
pred goal = reach((4, 8), 1)
task t {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
}
train 0..2
test 3..4
"""


def _ir(text=OBSTACLE):
    return compile_source(text, "t.spec")


def test_target_point_and_avoided_boxes_read_the_instance_predicates():
    ir = _ir()
    edge = instantiate(ir, 4).edge("v0", "v1")
    assert target_point(edge.target) == (4 + 0.5 * 4, 8.0)
    assert avoided_boxes(edge.safety, edge.target) == (Box((1.0, 3.0), (5.0, 5.0)),)


def test_layout_is_relative_for_car2d_with_one_obstacle_slot():
    ir = _ir()
    env = make_env("car2d", {})
    inst = [instantiate(ir, i) for i in (0, 1, 2)]
    layout = plan_layout(env, inst, [("v0", "v1")], ())
    assert layout == ObservationLayout("relative", 1, ())
    assert ObservationLayout.from_dict(layout.to_dict()) == layout
    assert layout.obs_dim(env.obs_dim) == 6


def test_layout_is_env_without_a_position():
    env = make_env("cartpole", {})
    assert plan_layout(env, [], [], ("length",)).kind == "env"


def test_observation_is_the_goal_vector_clipped_and_the_obstacle_corners():
    ir = _ir()
    env = make_env("car2d", {})
    layout = ObservationLayout("relative", 1, ())
    observed = ObservedEnv(env, layout)
    states = np.array([[0.0, 0.0], [3.0, 6.0]])
    for i in (0, 3):
        edge = instantiate(ir, i).edge("v0", "v1")
        params = edge_features(layout, edge, clip=5.0)
        obs = observed.observe(states, params)
        goal = np.array([4 + 0.5 * i, 8.0])
        for row, p in enumerate(states):
            vector = goal - p
            length = np.linalg.norm(vector)
            expect = vector * min(1.0, 5.0 / length)
            assert np.allclose(obs[row, :2], expect)
            assert np.allclose(obs[row, 2:], [1 - p[0], 3 - p[1], 5 - p[0], 5 - p[1]])
    # trajectories (B, T, state_dim) with per-row parameters
    traj = np.zeros((2, 3, 2))
    rows = {k: np.array([v, v]) for k, v in params.items()}
    assert observed.observe(traj, rows).shape == (2, 3, 6)
    # the dynamics never see the layout's parameters
    rng = np.random.default_rng(0)
    assert np.allclose(observed.step(states, np.zeros((2, 2)), rng, params).shape, (2, 2))


def test_empty_obstacle_slots_read_zero_and_balls_become_boxes():
    layout = ObservationLayout("relative", 2, ())
    ir = _ir()
    edge = instantiate(ir, 0).edge("v0", "v1")
    params = edge_features(layout, edge, clip=float("inf"))
    obs = ObservedEnv(make_env("car2d", {}), layout).observe(np.zeros((1, 2)), params)
    assert np.allclose(obs[0, 6:], 0.0)
    from spectrl_dsl.values import Atom

    ball = Atom("avoid", (("region", Ball((1.0, 2.0), 0.5)),))
    assert avoided_boxes(ball) == (Box((0.5, 1.5), (1.5, 2.5)),)


TOWER_SMALL = """
env arm2link(l1 = 10, l2 = 10)
pred source[j] = inside(box((2, 2 * j), (4, 2 * j + 2)))
pred target[j] = inside(box((8, 2 * j), (10, 2 * j + 2)))
task tower {
    init normal(center(source[8]), 0.3)
    spec achieve target[0]; achieve source[7]
    update_pred source[j] -> source[j - 1]
    update_pred target[j] -> target[j + 1]
    update_init shift (0, -2)
}
learn { iterations = 60  kappa_iterations = 3  edge_rollouts = 50  rollouts = 50 }
train 0..1
test 2..3
"""


@pytest.fixture(scope="module")
def tower_training(tmp_path_factory):
    from spectrl_dsl.generator.generator import load_generator, train_to_artifact

    ir = compile_source(TOWER_SMALL, "tower_small.spec")
    path = tmp_path_factory.mktemp("irgen") / "t.genrl"
    training, written = train_to_artifact(ir, path, method="genrl-ir")
    return ir, training, load_generator(written)


def test_method_trains_odd_policies_on_the_relative_observation(tower_training):
    ir, training, generator = tower_training
    assert training.method == "genrl-ir"
    assert training.layout == ObservationLayout("relative", 0, ())
    assert training.shape.family == "odd" and training.shape.obs_dim == 2
    for result in training.edges.values():
        assert result.template == "off" and result.fit == "refine"
        assert not result.norm.centered
        assert np.allclose(result.kappa[1].numpy(), 1.0) and np.allclose(result.kappa[0].numpy(), 0.0)
    assert generator.method == "genrl-ir" and generator.layout == training.layout
    assert generator.manifest["observation"]["kind"] == "relative"


def test_generated_policy_observes_its_own_instance(tower_training):
    """Instance i's policy on edge v1->v2 reads the vector to source[7 - i]'s centre."""
    ir, training, generator = tower_training
    for i in (0, 3):
        policy = generator.policy(i)
        state = np.array([[0.3, 0.4]])
        obs = policy.observe(state, edge=1)
        inst = instantiate(ir, i)
        centre = np.array(target_point(inst.edge("v1", "v2").target))
        pos = make_env("arm2link", {"l1": 10, "l2": 10}).quantities(state)["position"]
        vector = centre - pos[0]
        clip = generator.edges[("v1", "v2")].clip
        assert np.allclose(obs[0], vector * min(1.0, clip / np.linalg.norm(vector)))
    assert centre[1] == pytest.approx(2 * (7 - 3) + 1)


def test_generator_reproduces_the_training_measurement(tower_training):
    ir, training, generator = tower_training
    from spectrl_dsl.generator.generator import PolicyGenerator
    from spectrl_dsl.generator.artifact import read_artifact

    manifest, tensors = read_artifact(generator.artifact_path)
    again = PolicyGenerator(manifest, tensors)
    for i in training.train_instances:
        a = generator.evaluate(i, rollouts=50, seed=3)
        b = again.evaluate(i, rollouts=50, seed=3)
        assert a == b


def test_loader_refuses_a_forged_observation_layout(tower_training):
    """The observation section is validated at load like every other field."""
    from spectrl_dsl.generator.artifact import ArtifactError, read_artifact
    from spectrl_dsl.generator.generator import PolicyGenerator

    ir, training, generator = tower_training
    manifest, tensors = read_artifact(generator.artifact_path)
    for bad, message in (({"kind": "telepathy"}, "observation 'kind'"),
                         ({"kind": "relative", "env_params": ["nope"]}, "not a parameter"),
                         ({"kind": "relative", "obstacles": 3}, "inputs")):
        forged = {**manifest, "observation": bad}
        with pytest.raises(ArtifactError, match=message):
            PolicyGenerator(forged, tensors)
    edges = [dict(e) for e in manifest["edges"]]
    edges[0]["observation"] = {"clip": -1}
    with pytest.raises(ArtifactError, match="clip"):
        PolicyGenerator({**manifest, "edges": edges}, tensors)


def test_without_a_position_the_method_is_genrl_with_the_env_kappa_settings():
    """On classic control the layout is ``env``: the env's own observation, an ``mlp``,
    GenRL's kappa under ``kappa_template`` and ``kappa_noise`` (docs/algorithm.md)."""
    from spectrl_dsl.learn.genrl import effective_settings
    from spectrl_dsl.learn.irgen import IRInformed
    from spectrl_dsl.pipeline import compile_file

    ir = compile_file("examples/cartpole.spec")
    settings = effective_settings(ir)
    method = IRInformed()
    env = make_env("cartpole", instantiate(ir, 0).params)
    method.setup(ir, settings, {i: instantiate(ir, i) for i in (0, 1)}, env)
    assert method.layout == ObservationLayout("env", 0, ())
    assert method.shape.family == "mlp" and method.shape.obs_dim == env.obs_dim
    assert method.structure == "full" and not method.kappa_off
    assert method.settings["kappa_noise"] == 1.0
    low = effective_settings(ir, {"kappa_noise": 0.5})
    method.setup(ir, low, {i: instantiate(ir, i) for i in (0, 1)}, env)
    assert method.settings["kappa_noise"] == 0.5
    on = effective_settings(ir, {"ir_env_inputs": "on", "kappa_template": "biases"})
    method.setup(ir, on, {i: instantiate(ir, i) for i in (0, 1)}, env)
    assert method.layout.env_params == ("length",) and method.structure == "biases"
    assert method.shape.obs_dim == env.obs_dim + 1


@pytest.mark.slow
def test_plateau_stops_only_cut_the_runs_short():
    """``ir_stop`` ends an ARS run once its rate is at its floor and its reward has not
    improved for ``patience`` iterations: ``softmin`` the run over every training instance
    (the same iterations as a full run up to there, then none), ``all`` the base policy's on
    instance 0 as well (likewise against a full base run)."""
    from spectrl_dsl.learn import genrl
    from spectrl_dsl.learn.ars import StepDecay

    ir = compile_source(TOWER_SMALL, "tower_small.spec")
    budget = 90
    runs = {stop: genrl.train(ir, {"iterations": budget, "kappa_iterations": budget,
                                   "ir_stop": stop}, 0, method="genrl-ir", workers=1).edges
            for stop in ("all", "softmin", "off")}

    def cut_short(curve, full) -> bool:
        """Whether ``curve`` is ``full`` stopped at a plateau (False: it is all of it)."""
        n = len(curve)
        assert len(full) == budget and curve == full[:n]
        if n == budget:
            return False
        best = max(curve[:n - StepDecay.patience])
        assert all(r <= best + StepDecay.min_delta * max(1.0, abs(best))
                   for r in curve[-StepDecay.patience:])
        return True

    cut = {"base": 0, "softmin": 0}
    for key, full in runs["off"].items():
        softmin, both = runs["softmin"][key], runs["all"][key]
        assert softmin.base_curve == full.base_curve
        cut["softmin"] += cut_short(softmin.kappa_curve, full.kappa_curve)
        cut["base"] += cut_short(both.base_curve, full.base_curve)
    assert cut["softmin"] >= 1 and cut["base"] >= 1
