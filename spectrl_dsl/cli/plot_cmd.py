"""``spectrl plot ARTIFACT``: the paper's figures from a trained policy generator.

    spectrl plot build/choice.genrl --instances 0..15 -o traj.png            # trajectories
    spectrl plot build/choice.genrl --instances 0..15 --kind success -o p.png
    spectrl plot build/choice.genrl --kind curves -o curves.png

``trajectories``: the geometry of every instance and ``--rollouts`` (default
10) rollouts of each instance's own path policy, training instances blue,
unseen red, successful rollouts solid with dots, failed ones dotted with
crosses. ``success``: a bar per instance, its success probability from
``--rollouts`` rollouts (default: the artifact's ``rollouts`` setting, the
paper's 1000), and the threshold. ``curves``: reward per ARS iteration, per
edge, from the artifact's training metrics. Needs only the artifact (and
matplotlib). Default instances: the training instances and the test
instances (the first 8 of an open test range).
"""

from __future__ import annotations

from pathlib import Path

import click

from ..diagnostics import SpecError
from .common import EXIT_OK, UserError, output_file, traceback_option
from .instances import parse_instances

__all__ = ["plot_command", "OPEN_RANGE_SHOWN", "IMAGE_SUFFIXES"]

#: The image formats of ``-o``, by suffix (matplotlib writes each; JPEG through Pillow).
IMAGE_SUFFIXES = (".png", ".svg", ".pdf", ".jpg", ".jpeg")

#: How many instances of an open test range (``test 8..``) are drawn by default.
OPEN_RANGE_SHOWN = 8


def _instances_option(ctx, param, value):
    if value is None:
        return None
    try:
        ranges = parse_instances(value)
    except ValueError as err:
        raise click.BadParameter(str(err), ctx=ctx, param=param) from None
    if any(stop is None for _, stop in ranges):
        raise click.BadParameter("a plot needs a closed range of instances (e.g. 0..15, not "
                                 f"{value.strip()})", ctx=ctx, param=param)
    return sorted({i for start, stop in ranges for i in range(start, stop + 1)})


def _default_instances(ir) -> list[int]:
    chosen = set(ir.train.indices())
    for start, stop in ir.test.ranges:
        chosen.update(range(start, (start + OPEN_RANGE_SHOWN - 1 if stop is None else stop) + 1))
    return sorted(chosen)


@click.command("plot")
@click.argument("artifact", type=click.Path(path_type=Path))
@click.option("--instances", callback=_instances_option, default=None, metavar="RANGES",
              help="Instances to draw, e.g. 0..15 or 0,2,4..6 (default: train and test).")
@click.option("-o", "--output", type=click.Path(path_type=str), callback=output_file, default=None,
              help="The image file: .png, .svg, .pdf or .jpg/.jpeg (the format comes from "
                   "the suffix); default <artifact>-<kind>.png.")
@click.option("--kind", type=click.Choice(["trajectories", "success", "curves"]),
              default="trajectories", show_default=True, help="Which figure.")
@click.option("--rollouts", type=click.IntRange(min=1), default=None,
              help="Rollouts per instance (trajectories: 10; success: the artifact's setting).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the rollouts.")
@click.option("--title", default=None, help="The figure's title.")
@traceback_option
def plot_command(artifact, instances, output, kind, rollouts, seed, title) -> int:
    """Draw a policy generator's trajectories, success probabilities or training curves."""
    from ..generator.generator import load_generator
    from ..plots import (PlotError, curves_from_manifest, plot_success, plot_training_curves,
                         plot_trajectories, sample_trajectories)

    generator = load_generator(artifact)
    output = output or artifact.with_name(f"{artifact.stem}-{kind}.png")
    if output.suffix.lower() not in IMAGE_SUFFIXES:
        raise click.BadParameter(f"{output.name}: the image format comes from the suffix "
                                 f"({', '.join(IMAGE_SUFFIXES)})", param_hint="'-o'")
    ir = generator.ir
    chosen = instances if instances is not None else _default_instances(ir)
    train = set(generator.train_instances)
    try:
        if kind == "trajectories":
            trajs = sample_trajectories(generator, chosen, rollouts or 10, seed=seed)
            insts = [generator.instance(i) for i in chosen]
            plot_trajectories(insts, trajs, train, output, title or f"{ir.name}: trajectories")
        elif kind == "success":
            results = [generator.evaluate(i, rollouts, seed) for i in chosen]
            threshold = float(generator.settings.get("threshold", 0.9))
            plot_success([r.to_dict() for r in results], threshold, output, title)
        else:
            plot_training_curves(curves_from_manifest(generator.manifest), output,
                                 title or f"{ir.name}: training curves")
    except PlotError as err:
        raise UserError(str(err)) from None
    except SpecError:
        raise
    click.echo(f"wrote {output}")
    return EXIT_OK
