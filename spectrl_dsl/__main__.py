"""``python -m spectrl_dsl ARGS...`` is ``spectrl ARGS...`` (train, evaluate, draw);
``python -m spectrl_dsl.cli.entry spectrlc ARGS...`` runs the compiler's ``spectrlc``."""

from spectrl_dsl.cli.entry import spectrl

if __name__ == "__main__":
    spectrl()
