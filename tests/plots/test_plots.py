"""Figures from synthetic rollouts: files written, and the drawn artists counted."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from spectrl_dsl import compile_source  # noqa: E402
from spectrl_dsl.ir.instantiate import instantiate  # noqa: E402
from spectrl_dsl.plots import (TRAIN_COLOR, UNSEEN_COLOR, CurvePoint, PlotError,  # noqa: E402
                               Trajectories, curves_from_manifest, plot_success,
                               plot_training_curves, plot_trajectories, scene_atoms)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

CHOICE = """
env car2d
region wall = box((1.5, 5), (7.5, 7))
pred g1 = reach((0, 6), 1)
pred g2 = reach((9, 6), 1)
pred goal = reach((4.5, 12), 1)
task choice {
    init normal((0, 0), 0.3)
    spec (achieve g1 or achieve g2); achieve goal ensuring avoid(wall)
    update_init shift (1, 0)
}
train 0..2
test 3..
"""

CARTPOLE = """
env cartpole(length = 0.4)
pred upright = hold_angle(0, 0.05, 10)
task balance {
    spec achieve upright
    update_env length += 0.4
}
train 0..1
test 2..
"""


def _lines(ax):
    return [ln for ln in ax.get_lines()]


def _rollouts(n_inst, R=3, T=10, ok=(True, False, True), seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for i in range(n_inst):
        start = np.array([float(i), 0.0])
        steps = rng.normal(0, 0.1, (R, T, 2)) + np.array([0.0, 1.0])
        values = np.concatenate([np.tile(start, (R, 1, 1)), start + np.cumsum(steps, axis=1)], axis=1)
        out[i] = Trajectories(values, np.array(ok[:R]))
    return out


def test_scene_atoms_lists_targets_and_obstacles_once():
    ir = compile_source(CHOICE, "choice.spec")
    roles = scene_atoms(instantiate(ir, 0))
    kinds = [(role, atom.kind) for role, atom in roles]
    assert ("safety", "avoid") in kinds
    reach_targets = {atom.arg("target") for role, atom in roles if atom.kind == "reach"}
    assert reach_targets == {(0.0, 6.0), (9.0, 6.0), (4.5, 12.0)}
    assert len(roles) == len(set(roles))


def test_trajectories_in_the_plane(tmp_path):
    ir = compile_source(CHOICE, "choice.spec")
    insts = [instantiate(ir, i) for i in range(5)]
    rollouts = _rollouts(5)
    out = tmp_path / "traj.png"
    fig = plot_trajectories(insts, rollouts, train={0, 1, 2}, out_path=out)
    assert out.exists() and out.stat().st_size > 10_000
    (ax,) = fig.axes
    lines = _lines(ax)
    paths = [ln for ln in lines if len(ln.get_xdata()) == 11]
    assert len(paths) == 5 * 3
    solid = [ln for ln in paths if ln.get_linestyle() == "-"]
    dotted = [ln for ln in paths if ln.get_linestyle() == ":"]
    assert len(solid) == 5 * 2 and len(dotted) == 5
    assert {ln.get_marker() for ln in solid} == {"o"} and {ln.get_marker() for ln in dotted} == {"x"}
    blue = [ln for ln in paths if ln.get_color() == TRAIN_COLOR]
    red = [ln for ln in paths if ln.get_color() == UNSEEN_COLOR]
    assert len(blue) == 3 * 3 and len(red) == 2 * 3
    # regions: 3 reach discs + 1 wall + 5 initial distributions
    assert len(ax.patches) == 3 + 1 + 5
    assert "0..4" in ax.get_title()


def test_arm_geometry_has_annulus_base_and_blocks(tmp_path):
    ir = compile_source((EXAMPLES / "tower.spec").read_text(), "tower.spec")
    insts = [instantiate(ir, i) for i in range(8)]
    fig = plot_trajectories(insts, {}, train=range(4), out_path=tmp_path / "tower.png")
    (ax,) = fig.axes
    from matplotlib.patches import Rectangle, Wedge
    wedges = [p for p in ax.patches if isinstance(p, Wedge)]
    assert len(wedges) == 1 and wedges[0].r == 20.0 and wedges[0].width == 20.0
    blocks = [p for p in ax.patches if isinstance(p, Rectangle)]
    # source blocks 0..8 used by some instance, target blocks 0..7
    assert len(blocks) >= 16
    assert any(ln.get_marker() == "s" for ln in _lines(ax))  # the base


def test_classic_control_is_drawn_over_time(tmp_path):
    ir = compile_source(CARTPOLE, "cartpole.spec")
    insts = [instantiate(ir, i) for i in range(5)]
    rng = np.random.default_rng(1)
    rollouts = {i: Trajectories(rng.normal(0, 0.03, (4, 61)), np.array([1, 1, 0, 1], bool),
                                "pole_angle") for i in range(5)}
    fig = plot_trajectories(insts, rollouts, train={0, 1}, out_path=tmp_path / "cp.png")
    panels = [ax for ax in fig.axes]
    assert len(panels) == 5
    for ax in panels:
        curves = [ln for ln in _lines(ax) if len(ln.get_xdata()) == 61]
        assert len(curves) == 4
        assert sum(ln.get_linestyle() == ":" for ln in curves) == 1
        lo, hi = ax.get_ylim()
        assert lo <= -0.05 and hi >= 0.05  # the tolerance band is in view
    assert "(train)" in panels[1].get_title() and "(unseen)" in panels[2].get_title()
    assert "length=1.2" in panels[2].get_title()


def test_bad_rollouts_are_clear_errors():
    ir = compile_source(CHOICE, "choice.spec")
    insts = [instantiate(ir, 0)]
    with pytest.raises(PlotError, match="3 rollouts but 2 success flags"):
        plot_trajectories(insts, {0: (np.zeros((3, 5, 2)), [True, False])}, train={0})
    with pytest.raises(PlotError, match="not drawn"):
        plot_trajectories(insts, {4: (np.zeros((1, 5, 2)), [True])}, train={0})
    with pytest.raises(PlotError, match="scalar"):
        plot_trajectories(insts, {0: Trajectories(np.zeros((1, 5)), np.ones(1, bool))}, train={0})


def test_success_bars(tmp_path):
    results = [{"instance": i, "success": p, "kind": "train" if i < 3 else "unseen"}
               for i, p in enumerate([1.0, 0.95, 0.92, 0.91, 0.5, 0.1])]
    out = tmp_path / "success.png"
    fig = plot_success(results, 0.9, out)
    assert out.exists() and out.stat().st_size > 5_000
    (ax,) = fig.axes
    bars = ax.patches
    assert len(bars) == 6
    heights = [b.get_height() for b in bars]
    assert heights == pytest.approx([1.0, 0.95, 0.92, 0.91, 0.5, 0.1])
    assert [b.get_hatch() for b in bars] == [None, None, None, None, "////", "////"]
    assert any(ln.get_ydata()[0] == 0.9 for ln in _lines(ax))
    assert ax.get_title() == "successful: 3/3 train, 1 unseen"


def test_training_curves(tmp_path):
    metrics = {
        "v0->v1": [CurvePoint(k, -5 + k / 10, None, "base") for k in range(30)]
        + [CurvePoint(k, -2 + k / 50, None, "kappa") for k in range(20)],
        "v1->v2": [{"iteration": k, "reward": -3 + k / 20, "success": k / 30} for k in range(30)],
    }
    out = tmp_path / "curves.png"
    fig = plot_training_curves(metrics, out)
    assert out.exists() and out.stat().st_size > 5_000
    assert len(fig.axes) == 4  # (reward, success) x (base, kappa)
    base_reward, kappa_reward, base_success, kappa_success = fig.axes
    assert len(_lines(base_reward)) == 2 and len(_lines(kappa_reward)) == 1
    assert len(_lines(base_success)) == 2
    assert list(_lines(kappa_reward)[0].get_xdata()) == list(range(20))


def test_curves_from_manifest():
    manifest = {"edges": [{"id": "v0->v1", "training": {"base_curve": [-3.0, -2.0, None],
                                                        "kappa_curve": [-1.5]}}]}
    curves = curves_from_manifest(manifest)
    assert curves == {"v0->v1": [CurvePoint(0, -3.0, None, "base"), CurvePoint(1, -2.0, None, "base"),
                                 CurvePoint(2, None, None, "base"), CurvePoint(0, -1.5, None, "kappa")]}
    fig = plot_training_curves(curves, None)
    assert len(fig.axes) == 2


def test_empty_input_is_an_error():
    with pytest.raises(PlotError):
        plot_success([], 0.9, None)
    with pytest.raises(PlotError):
        plot_training_curves({"e": []}, None)
    with pytest.raises(PlotError):
        plot_trajectories([], {}, train=set())
