"""``spectrl export ARTIFACT --instance I -o FILE``: instance I's edge policies for use
outside spectrl_dsl (``generator/export.py``).

    spectrl export build/choice.genrl --instance 7 -o build/choice-7.pt
    spectrl export build/choice.genrl --instance 7 -o build/choice-7.onnx --format onnx

Writes FILE (TorchScript, or float32 ONNX with the ``onnx`` extra) and its JSON
sidecar (FILE.json, e.g. ``choice-7.pt.json``: the input dtype, the path, each edge's
switching predicate, the observation layout). Exit codes as every command's: 1 for an
artifact or an instance that cannot be exported, 2 for a bad flag.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ..catalog import MAX_INSTANCE_INDEX
from ..diagnostics import SpecError
from .common import EXIT_OK, UserError, check_output_path, output_file, traceback_option

__all__ = ["export_command"]


@click.command("export")
@click.argument("artifact", type=click.Path(path_type=Path))
@click.option("--instance", "index", required=True, metavar="I",
              type=click.IntRange(min=0, max=MAX_INSTANCE_INDEX),
              help="The instance whose path policy to export.")
@click.option("-o", "--output", type=click.Path(path_type=str), callback=output_file, default=None,
              help="The model file (default: build/STEM.instanceI.pt, or .onnx).")
@click.option("--format", "fmt", type=click.Choice(["torchscript", "onnx"]),
              default="torchscript", show_default=True,
              help="TorchScript (torch.jit.load), or ONNX (needs the onnx extra).")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="No notes on stderr.")
@traceback_option
def export_command(artifact, index, output, fmt, as_json, quiet) -> int:
    """Export instance I's edge policies of ARTIFACT (normalisation included) and a JSON
    sidecar describing its path, so they run without spectrl_dsl."""
    from ..generator.export import ExportError, export_instance
    from ..generator.generator import load_generator

    generator = load_generator(artifact)
    if output is None:
        output = Path("build") / f"{artifact.stem}.instance{index}.{'pt' if fmt == 'torchscript' else 'onnx'}"
    check_output_path(output)
    try:
        model, side = export_instance(generator, index, output, fmt)
    except SpecError as err:
        message = err.diagnostics[0].message if err.diagnostics else str(err)
        prefix = "" if message.startswith(f"instance {index} ") else f"instance {index}: "
        raise UserError(prefix + message) from None
    except ExportError as err:
        raise UserError(str(err)) from None
    path = generator.path(index)
    if as_json:
        click.echo(json.dumps({"model": str(model), "sidecar": str(side), "format": fmt,
                               "instance": index, "path": list(path)}, indent=2))
    else:
        click.echo(f"wrote {model}")
        click.echo(f"wrote {side}")
        if not quiet:
            click.echo(f"instance {index}: path {' -> '.join(path)}; the model maps an "
                       f"observation batch (B, obs_dim) to every edge's actions "
                       f"(edges, B, action_dim)", err=True)
    return EXIT_OK
