"""Which shipped examples this install can run: an example whose gymnasium id needs an
optional extra (PointMaze and Reacher: ``spectrl_dsl[mujoco]``) is left out of the tests
that go over every example where the extra is absent (CI installs it)."""

import re
from functools import lru_cache
from pathlib import Path

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"


@lru_cache(maxsize=1)
def examples_needing_an_extra() -> dict[str, str]:
    """File stem -> why, for the examples whose gymnasium id cannot be made here."""
    import gymnasium as gym

    from spectrl_dsl.envs.gym_adapter import gym_id_problem

    try:
        import mujoco  # noqa: F401
        has_mujoco = True
    except ImportError:
        has_mujoco = False
    out = {}
    for path in sorted(EXAMPLES_DIR.glob("*.spec")):
        found = re.search(r'gym\("([^"]+)"', path.read_text(encoding="utf-8"))
        if not found:
            continue
        gym_id = found.group(1)
        missing = gym_id_problem(gym_id) is not None
        if not missing and not has_mujoco:   # a MuJoCo env gymnasium registers anyway
            missing = "mujoco" in str(gym.registry[gym_id].entry_point)
        if missing:
            out[path.stem] = f"{path.name} needs {gym_id}: pip install 'spectrl_dsl[mujoco]'"
    return out


def usable_examples() -> list[Path]:
    """The shipped examples this install can compile and run, sorted."""
    skip = examples_needing_an_extra()
    return [p for p in sorted(EXAMPLES_DIR.glob("*.spec")) if p.stem not in skip]
