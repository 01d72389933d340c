"""The training-curve plot names what the method learned (issue 34): ``genrl-ir``'s plot said
"kappa coefficients" where ``spectrl run`` says ``kappa template off``; its second curve is
the refinement on every training instance. Baselines' one policy is not a "base policy on
instance 0" either."""

import pytest

from cli_helpers import TINY_SPEC, spectrl  # noqa: I001 - tests/ on sys.path (conftest)
from spectrl_dsl.plots import PHASE_TITLES, curves_from_manifest, plot_training_curves


def _manifest(method, template, fit, kappa_curve=(-1.0, -0.5)):
    manifest = {"edges": [{"id": "v0->v1", "training": {
        "base_curve": [-3.0, -2.0], "kappa_curve": list(kappa_curve), "template": template,
        "fit": fit}}]}
    if method is not None:
        manifest["method"] = method
    return manifest


@pytest.mark.parametrize("method, template, fit, phases", [
    (None, "full", None, ["base", "kappa"]),                 # genrl (no method recorded)
    ("genrl-ir", "off", "refine", ["base", "refine"]),
    ("genrl-ir", "full", "refine", ["base", "kappa"]),       # ir_kappa = full: a kappa fit
    ("genrl-ir", "off", "all", ["all", "refine"]),
    ("base2", "off", None, ["base2"]),
])
def test_phases_are_named_after_the_method(method, template, fit, phases):
    kappa = () if method == "base2" else (-1.0, -0.5)
    curves = curves_from_manifest(_manifest(method, template, fit, kappa))
    assert sorted({p.phase for p in curves["v0->v1"]}, key=phases.index) == phases
    fig = plot_training_curves(curves, None)
    assert [ax.get_title() for ax in fig.axes] == [PHASE_TITLES[p] for p in phases]


def test_a_genrl_ir_artifact_says_kappa_template_off(tmp_path, capsys):
    from spectrl_dsl.generator.generator import load_generator

    (tmp_path / "t.spec").write_text(TINY_SPEC)
    assert spectrl("run", str(tmp_path / "t.spec"), "-o", str(tmp_path / "t.genrl"),
                   "--instances", "0") == 0
    assert "kappa template off" in capsys.readouterr().err
    fig = plot_training_curves(curves_from_manifest(load_generator(tmp_path / "t.genrl").manifest))
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["base policy (ARS on instance 0)",
                      "refinement on every training instance (softmin; kappa template off)"]
    assert not any("kappa coefficients" in t for t in titles)
