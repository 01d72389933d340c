"""genrl-ir's geometric options (``learn/observation.py``): waypoints around the avoided
boxes (``ir_detour``) and the goal frame (``ir_frame``), with car2d's displacement actions."""

from __future__ import annotations

import numpy as np
import pytest
from bits import same_bits  # noqa: I001 - tests/ on sys.path (conftest)

from spectrl_dsl.envs import make_env
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.learn.observation import (DetourPlan, ObservationLayout, ObservedEnv,
                                           detour_graph, edge_features, plan_layout, waypoints)
from spectrl_dsl.pipeline import compile_source

BOX_LO = np.array([[1.0, 3.0]])
BOX_HI = np.array([[5.0, 5.0]])


def _one(pos, goal, lo=BOX_LO, hi=BOX_HI, margin=0.5):
    return waypoints(np.array(pos, float), np.array(goal, float), np.array(lo, float),
                     np.array(hi, float), margin)


def _hits_box(a, b, lo, hi, samples=2001):
    t = np.linspace(0.0, 1.0, samples)[:, None]
    points = a + t * (b - a)
    return bool(np.any(np.all((points > lo) & (points < hi), axis=-1)))


def test_a_clear_segment_goes_straight_to_the_goal():
    assert np.allclose(_one([0, 0], [0, -8]), [0, -8])
    assert np.allclose(_one([5.5, 2.5], [9, 8]), [9, 8])


def test_a_blocked_segment_turns_at_the_corner_of_the_shorter_detour():
    # From below-left to (4, 8): left around the box (via (0.5, 5.5)) is shorter.
    assert np.allclose(_one([0, 0], [4, 8]), [0.5, 5.5])
    # The goal moved right: now the detour on the right is shorter.
    assert np.allclose(_one([0, 0], [14, 8]), [5.5, 2.5])
    # Right under the box's right half: the right end is nearer.
    assert np.allclose(_one([3, 2.6], [4, 8]), [5.5, 2.5])


def test_an_absent_box_is_ignored():
    nan = np.full((1, 2), np.nan)
    assert np.allclose(_one([0, 0], [4, 8], nan, nan), [4, 8])
    empty = np.zeros((0, 2))
    assert np.allclose(_one([0, 0], [4, 8], empty, empty), [4, 8])


def test_following_the_waypoints_reaches_the_goal_without_entering_a_box():
    """Random scenes of two boxes: walking waypoint to waypoint never crosses a box and
    ends at the goal within 4K + 1 legs (the path is a shortest visibility path)."""
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        lo = rng.uniform(-5, 5, size=(2, 2))
        hi = lo + rng.uniform(0.5, 4, size=(2, 2))
        pos, goal = rng.uniform(-8, 8, size=(2, 2))
        grown_lo, grown_hi = lo - 0.25, hi + 0.25
        if any(np.all((p > grown_lo) & (p < grown_hi), axis=-1).any() for p in (pos, goal)):
            continue  # start or goal too close to a box: not this test's case
        p = pos
        for _leg in range(9):
            w = waypoints(p, goal, lo, hi, 0.5)
            for k in range(2):
                assert not _hits_box(p, w, lo[k], hi[k])
            if np.allclose(w, goal):
                break
            p = w
        else:
            continue  # boxes that overlap can leave no detour; then the goal is returned
        checked += 1
        assert np.allclose(w, goal)
    assert checked > 100


def test_waypoints_broadcast_over_rows_and_time():
    pos = np.zeros((3, 4, 2))
    goal = np.broadcast_to(np.array([4.0, 8.0]), (3, 4, 2))
    lo = np.broadcast_to(BOX_LO, (3, 4, 1, 2))
    hi = np.broadcast_to(BOX_HI, (3, 4, 1, 2))
    out = waypoints(pos, goal, lo, hi, 0.5)
    assert out.shape == (3, 4, 2) and np.allclose(out, [0.5, 5.5])


def _segment_hits_box(a, b, lo, hi):
    """The slab test of one segment and one open box, in Python floats."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        x1, x2 = np.float64(lo[0] - a[0]) / dx, np.float64(hi[0] - a[0]) / dx
        y1, y2 = np.float64(lo[1] - a[1]) / dy, np.float64(hi[1] - a[1]) / dy
    near = np.maximum(np.minimum(x1, x2), np.minimum(y1, y2))
    far = np.minimum(np.maximum(x1, x2), np.maximum(y1, y2))
    return bool(near < far and far > 0 and near < 1)


def _reference_waypoint(pos, goal, lo, hi, margin):
    """waypoints() for one row, written out plainly (the detour graph given)."""
    corners, dist = detour_graph(goal, lo, hi, margin)
    boxes = []
    for k in range(len(lo)):
        if np.isnan(lo[k]).any():
            continue   # an absent box is never hit
        half_lo, half_hi = lo[k] - margin / 2, hi[k] + margin / 2
        inside = all(half_lo[d] < pos[d] < half_hi[d] for d in range(2))
        boxes.append((lo[k], hi[k]) if inside else (half_lo, half_hi))
    if not any(_segment_hits_box(pos, goal, *box) for box in boxes):
        return goal
    best, best_via = None, np.inf
    for m, corner in enumerate(corners):
        if np.isnan(corner).any() or any(_segment_hits_box(pos, corner, *box) for box in boxes):
            continue
        ex, ey = corner[0] - pos[0], corner[1] - pos[1]
        via = np.sqrt(ex * ex + ey * ey) + dist[m]
        if via < best_via:
            best, best_via = corner, via
    return goal if best is None else best


def test_a_kept_plan_gives_each_row_the_bits_of_a_plain_one_row_reference():
    """DetourPlan (what a rollout keeps for its rows) against the algorithm written out for
    one row at a time, bit for bit: rows with and without detours, an absent box, a start inside a grown box, repeated
    steps."""
    rng = np.random.default_rng(3)
    rows = 64
    lo = rng.uniform(-4, 4, size=(rows, 2, 2))
    hi = lo + rng.uniform(0.5, 3, size=(rows, 2, 2))
    lo[::5, 1] = hi[::5, 1] = np.nan
    goal = rng.uniform(-8, 8, size=(rows, 2))
    plan = DetourPlan((rows,), goal, lo, hi, 0.5, detour_graph(goal, lo, hi, 0.5))
    detoured = 0
    for step in range(3):
        pos = rng.uniform(-8, 8, size=(rows, 2))
        if step == 2:
            pos[:8] = hi[:8, 0] + 0.1   # inside box 0 grown by the half margin
        out = plan.next(pos)
        assert out.shape == (rows, 2)
        for r in range(rows):
            alone = _reference_waypoint(pos[r], goal[r], lo[r], hi[r], 0.5)
            assert out[r].tobytes() == np.asarray(alone, dtype=np.float64).tobytes(), (step, r)
            detoured += not np.array_equal(alone, goal[r])
    assert detoured > 20   # the corners' part was exercised, not only the straight one
    # waypoints() of the whole batch is the plan's result
    assert waypoints(pos, goal, lo, hi, 0.5).tobytes() == out.tobytes()


def test_observed_env_reuses_its_constants_for_the_same_row_mapping():
    """A rollout passes one row mapping at every step (RowParams.rows gives the same one
    for the same rows): the kept constants then give the observations of a fresh env."""
    from spectrl_dsl.learn.rollout import RowParams

    ir, env, layout, observed = _observed()
    insts = [instantiate(ir, i) for i in range(3)]
    table = [edge_features(layout, inst.edge("v0", "v1"), clip=float("inf")) for inst in insts]
    names = tuple(table[0])
    row_params = RowParams(names, np.array([[row[n] for n in names] for row in table]))
    layout_rows = np.repeat(np.arange(3), 4)
    mapping = row_params.rows(layout_rows)
    assert row_params.rows(layout_rows.copy()) is mapping
    assert row_params.rows(layout_rows[::-1].copy()) is not mapping
    assert not any(v.flags.writeable for v in mapping.values())
    rng = np.random.default_rng(0)
    for _step in range(3):
        states = rng.uniform(-2, 8, size=(12, 2))
        kept = observed.observe_frame(states, mapping)
        fresh = ObservedEnv(env, layout).observe_frame(states, dict(mapping))
        assert kept[0].tobytes() == fresh[0].tobytes()
        assert all(a.tobytes() == b.tobytes() for a, b in zip(kept[1], fresh[1]))


def test_car2d_position_action_moves_by_the_displacement():
    env = make_env("car2d", {"noise": 0.0})
    start = np.zeros((3, 2))
    d = np.array([[0.0, 0.5], [-0.3, 0.0], [3.0, 4.0]])
    moved = env.step(start, env.position_action(d), None)
    assert np.allclose(moved, [[0.0, 0.5], [-0.3, 0.0], [0.6, 0.8]])


SCENE = """
env car2d(noise = 0)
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


def _observed(frame="goal", detour=0.5):
    ir = compile_source(SCENE, "t.spec")
    env = make_env("car2d", {"noise": 0.0})
    insts = [instantiate(ir, i) for i in range(3)]
    layout = plan_layout(env, insts, [("v0", "v1")], (), frame=frame, detour=detour)
    return ir, env, layout, ObservedEnv(env, layout)


def test_auto_frame_is_the_goal_frame_where_the_env_moves_by_displacements():
    ir = compile_source(SCENE, "t.spec")
    insts = [instantiate(ir, i) for i in range(3)]
    car = plan_layout(make_env("car2d", {}), insts, [("v0", "v1")], (), frame="auto", detour=0.5)
    assert car == ObservationLayout("relative", 1, (), "goal", 0.5)
    assert car.obs_dim(2) == 2 and "waypoint" in car.describe()
    assert ObservationLayout.from_dict(car.to_dict()) == car
    # Without avoided boxes the margin is moot and recorded as 0.
    clear = compile_source(SCENE.replace(" ensuring avoid(obs)", ""), "t.spec")
    plain = plan_layout(make_env("car2d", {}), [instantiate(clear, 0)], [("v0", "v1")], (),
                        frame="auto", detour=0.5)
    assert plain.detour == 0.0


def test_the_goal_frame_needs_displacement_actions():
    arm = make_env("arm2link", {})
    with pytest.raises(ValueError, match="displacement"):
        ObservedEnv(arm, ObservationLayout("relative", 0, (), "goal"))
    with pytest.raises(ValueError, match="frame"):
        ObservationLayout("relative", 0, (), "sideways")
    with pytest.raises(ValueError, match="neither"):
        ObservationLayout("env", 0, (), "goal")
    with pytest.raises(ValueError, match="margin"):
        ObservationLayout("relative", 1, (), "world", -1.0)


def test_goal_frame_observation_reads_the_distance_to_the_waypoint():
    ir, env, layout, observed = _observed()
    params = edge_features(layout, instantiate(ir, 0).edge("v0", "v1"), clip=float("inf"))
    states = np.array([[0.0, 0.0], [0.5, 6.0]])
    obs = observed.observe(states, params)
    # Row 0 heads for the corner (0.5, 5.5); row 1 is past the box and sees the goal.
    assert np.allclose(obs, [[np.hypot(0.5, 5.5), 0.0], [np.hypot(3.5, 2.0), 0.0]])


def test_goal_frame_actions_are_displacements_along_the_frame():
    """Action (s, 0) moves s * max_speed towards the waypoint, (0, s) a quarter turn left."""
    ir, env, layout, observed = _observed()
    params = edge_features(layout, instantiate(ir, 0).edge("v0", "v1"), clip=float("inf"))
    start = np.array([[0.5, 6.0], [0.5, 6.0]])
    moved = observed.step(start, np.array([[0.5, 0.0], [0.0, 0.5]]), None, params)
    u = np.array([3.5, 2.0]) / np.hypot(3.5, 2.0)
    assert np.allclose(moved[0], start[0] + 0.5 * u)
    assert np.allclose(moved[1], start[1] + 0.5 * np.array([-u[1], u[0]]))


def test_goal_frame_is_rotation_equivariant():
    """Turning the whole scene a quarter turn leaves the observation as it is and turns
    the motion with it: one policy for every direction."""
    ir, env, layout, observed = _observed(detour=0.0)
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])
    params = {"__goal_x": 4.0, "__goal_y": 8.0, "__goal_clip": np.inf,
              "__obstacle0_lo_x": 1.0, "__obstacle0_lo_y": 3.0,
              "__obstacle0_hi_x": 5.0, "__obstacle0_hi_y": 5.0}
    g = turn @ np.array([4.0, 8.0])
    corners = np.array([turn @ np.array([1.0, 3.0]), turn @ np.array([5.0, 5.0])])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    turned = {"__goal_x": g[0], "__goal_y": g[1], "__goal_clip": np.inf,
              "__obstacle0_lo_x": lo[0], "__obstacle0_lo_y": lo[1],
              "__obstacle0_hi_x": hi[0], "__obstacle0_hi_y": hi[1]}
    state = np.array([[0.3, -0.7]])
    a = observed.observe(state, params)
    b = observed.observe(state @ turn.T, turned)
    assert np.allclose(a, b)   # goal vector, nearest point and centre of the box
    near = np.clip(state[0], [1.0, 3.0], [5.0, 5.0]) - state[0]
    assert np.linalg.norm(a[0, 2:4]) == pytest.approx(np.linalg.norm(near))
    action = np.array([[0.4, 0.2]])
    step_a = observed.step(state, action, None, params) - state
    step_b = observed.step(state @ turn.T, action, None, turned) - state @ turn.T
    assert np.allclose(step_a @ turn.T, step_b)


def test_artifact_records_the_frame_and_the_detour_and_refuses_forged_ones(tmp_path):
    """And the controller and the TorchScript export act as the generator does: waypoints
    around the box, displacement actions turned into car2d's speed and heading."""
    import torch

    from spectrl_dsl.generator.export import export_instance

    from spectrl_dsl.generator.artifact import ArtifactError, read_artifact
    from spectrl_dsl.generator.generator import PolicyGenerator, load_generator, train_to_artifact

    text = SCENE.replace("train 0..2", "learn { iterations = 8  kappa_iterations = 2  "
                         "edge_rollouts = 20  rollouts = 20  ir_detour = 0.5 }\ntrain 0..1")
    ir = compile_source(text, "t.spec")
    training, written = train_to_artifact(ir, tmp_path / "t.genrl", method="genrl-ir")
    assert training.layout == ObservationLayout("relative", 1, (), "goal", 0.5)
    generator = load_generator(written)
    assert generator.layout == training.layout
    manifest, tensors = read_artifact(written)
    again = PolicyGenerator(manifest, tensors)
    assert generator.evaluate(3, rollouts=20, seed=1) == again.evaluate(3, rollouts=20, seed=1)
    policy = generator.policy(3)
    states = np.random.default_rng(0).uniform([-2, -2], [9, 10], (500, 2))
    want = policy.act(states)
    raw = policy(policy.observe(states))       # displacements in the goal frame
    assert not np.allclose(raw, want)          # the turn into car2d's actions matters
    model_file, _ = export_instance(generator, 3, tmp_path / "t3.pt")
    got = torch.jit.load(str(model_file))(torch.from_numpy(states)).numpy()
    assert np.abs(got[0] - want).max() <= 1e-6
    controller = generator.controller(3)
    controller.reset(states[:1])
    assert np.allclose(controller.act(states[:1]), want[:1])
    layout = manifest["observation"]
    for bad, message in (({**layout, "frame": "sideways"}, "frame"),
                         ({**layout, "detour": -1.0}, "detour"),
                         ({**layout, "detour": float("nan")}, "detour")):
        with pytest.raises(ArtifactError, match=message):
            PolicyGenerator({**manifest, "observation": bad}, tensors)


def test_kept_constants_follow_a_mapping_changed_in_place():
    """The per-mapping cache (goal, boxes, detour graph) is keyed by the mapping and its
    values: a value replaced in the same dict is read afresh."""
    ir, env, layout, observed = _observed()
    params = dict(edge_features(layout, instantiate(ir, 0).edge("v0", "v1"), clip=float("inf")))
    state = np.array([[0.0, 0.0]])
    first = observed.observe(state, params)
    params["__goal_x"] = 14.0                       # same dict, the goal moved right
    second = observed.observe(state, params)
    assert np.allclose(first[0], [np.hypot(0.5, 5.5), 0.0])   # round the box on the left
    assert np.allclose(second[0], [np.hypot(5.5, 2.5), 0.0])  # now on the right
