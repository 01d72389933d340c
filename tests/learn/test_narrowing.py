"""genrl-ir never narrows a spec silently (issue 33).

Each construct its observation does not read as written is named before any edge trains
(a ``warning`` event; ``spectrl run`` prints it on stderr) and recorded in the artifact
(``observation.narrowed``), with what is observed instead.
"""

import subprocess
import sys

import pytest

from spectrl_dsl import api
from spectrl_dsl.generator.generator import load_generator

TINY = ("learn { iterations = 2  kappa_iterations = 1  edge_rollouts = 10  train_rollouts = 2 "
        "directions = 4  top_directions = 2  hidden = 4  rollouts = 10 }\n")


def _spec(body: str) -> str:
    return ("env car2d\nregion wall = box((1, 3), (5, 5))\nregion lane = box((-3, -3), (12, 12))\n"
            "pred g1 = reach((4, 8), 1)\npred g2 = reach((-4, 8), 1)\n"
            f"task t {{\n    init normal((0, 0), 0.3)\n    spec {body}\n"
            "    update_pred g1 shift (0.5, 0)\n}\ntrain 0..1\ntest 2\n" + TINY)


CASES = {
    "or target": ("achieve (g1 or g2)", "an `or` target is observed as the centre of its first"),
    "inside safety": ("achieve g1 ensuring inside(lane)",
                      "the safety constraint inside(...) is not observed"),
    "above safety": ("achieve g1 ensuring above(1, -2)",
                     "the safety constraint above(...) is not observed"),
    "ball": ("achieve g1 ensuring avoid(ball((3, 4), 1))",
             "avoid(ball) is observed as the ball's bounding box"),
    "avoid or avoid": ("achieve g1 ensuring (avoid(wall) or avoid(ball((-3, 4), 1)))",
                       "avoid(a) or avoid(b) is observed as avoiding both"),
    "no centre": ("achieve above(1, 5)", "its target has no centre to observe"),
    # the goal caged by four boxes: no corner of the grown boxes sees it
    "no detour": ("achieve g1 ensuring (avoid(box((2, 6), (2.5, 10))) and "
                  "avoid(box((6.5, 6), (7, 10))) and avoid(box((2, 6), (7, 6.5))) and "
                  "avoid(box((2, 9.5), (7, 10))))",
                  "no path round its avoided boxes (grown by the detour margin 0.5) reaches"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_narrowing_is_said_before_training_and_recorded(case, tmp_path):
    body, text = CASES[case]
    events = []
    path = tmp_path / "t.genrl"
    api.train(_spec(body), filename="t.spec", output=path, progress=events.append)
    kinds = [e.kind for e in events]
    warnings = [e.label for e in events if e.kind == "warning"]
    assert any(text in w for w in warnings), warnings
    first_training = min(k for k, e in enumerate(events) if e.phase in ("base", "kappa"))
    assert max(k for k, kind in enumerate(kinds) if kind == "warning") < first_training
    recorded = load_generator(path).layout.narrowed
    assert any(text in r for r in recorded) and list(recorded) == warnings


def test_a_spec_observed_as_written_warns_nothing(tmp_path):
    events = []
    gen = api.train(_spec("achieve g1 ensuring avoid(wall)"), filename="t.spec",
                    progress=events.append)
    assert not [e for e in events if e.kind == "warning"] and gen.layout.narrowed == ()


def test_spectrl_run_prints_the_warning_on_stderr_and_q_keeps_it_quiet(tmp_path):
    spec = tmp_path / "ball.spec"
    spec.write_text(_spec(CASES["ball"][0]))
    run = [sys.executable, "-m", "spectrl_dsl.cli.entry", "spectrl", "run", str(spec),
           "--retrain", "-o", str(tmp_path / "b.genrl")]
    done = subprocess.run(run, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    warned = [k for k, line in enumerate(lines) if line.startswith("warning: ") and "ball" in line]
    trained = [k for k, line in enumerate(lines) if line.startswith("trained ")]
    assert warned and trained and warned[0] < trained[0]
    quiet = subprocess.run(run + ["-q"], capture_output=True, text=True, timeout=240)
    assert quiet.returncode == 0 and "warning:" not in quiet.stderr
