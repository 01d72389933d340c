"""Helpers the CLI tests share: ``spectrl(*args)`` runs the CLI in-process and returns its
exit code, and ``TINY_SPEC`` is a two-step car2d task small enough to train in seconds."""

from spectrl_dsl.cli.common import run

TINY_SPEC = """env car2d
pred a = reach((2, 0), 1)
pred b = reach((2, 2), 1)
task tiny {
    init normal((0, 0), 0.3)
    spec achieve a; achieve b
    update_init shift (0.2, 0)
}
train 0..1
test 2..3
learn { iterations = 4  kappa_iterations = 3  edge_rollouts = 20  train_rollouts = 2
        directions = 4  top_directions = 2  hidden = 6  rollouts = 30 }
"""


def spectrl(*args) -> int:
    """``spectrl ARGS...`` in this process, as the console script runs it."""
    from spectrl_dsl.cli.spectrl import cli
    from spectrl_dsl.generator.artifact import ArtifactError

    return run(cli, list(args), prog_name="spectrl", user_errors=(ArtifactError,))
