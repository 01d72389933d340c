"""The built-in vocabulary of the language, as plain data.

Environments with their parameters, predicate constructors, region and
distribution constructors, math functions and learning settings.  The
checker validates a spec against this table, the compiler reads defaults from
it, and ``spectrl_dsl.envs`` implements what it names.  No numpy, no torch:
the compile stage imports this module.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

__all__ = [
    "ParamSpec",
    "EnvSignature",
    "FunctionSignature",
    "ENVIRONMENTS",
    "GYM_ENV",
    "PREDICATES",
    "REGIONS",
    "DISTRIBUTIONS",
    "MATH_FUNCTIONS",
    "MATH_CONSTANTS",
    "LEARN_SETTINGS",
    "BUILTIN_PREDICATE_NAMES",
    "MAX_INSTANCE_INDEX",
    "MAX_ROLLOUT_STATES",
    "check_maximum",
]

#: The largest instance index a command evaluates, trains or draws: an instance's
#: policy unrolls kappa ``i`` times, so the index bounds the work of one instance.
MAX_INSTANCE_INDEX = 1_000_000

#: ``rollouts * (test_horizon + 1)`` of one success estimate (and ``edge_rollouts *
#: (horizon + 1)`` in training): the states of one estimate stay in a few hundred MB.
MAX_ROLLOUT_STATES = 20_000_000


@dataclass(frozen=True)
class ParamSpec:
    """A named parameter: its default and the range it must lie in.

    ``constraint`` is one of ``"any"``, ``"positive"`` (> 0),
    ``"nonnegative"`` (>= 0), ``"int>=0"``, ``"int>=1"``, ``"unit"`` (in (0, 1]),
    ``"prob"`` (in [0, 1]).
    """

    name: str
    default: object
    constraint: str = "any"
    doc: str = ""


def check_constraint(value: float, constraint: str) -> str | None:
    """Why ``value`` violates ``constraint``, or None when it is fine.

    ``value`` may be any real number, an int of any size included: one that no float
    holds (``10**400``, from a JSON integer) is refused here, since every consumer
    converts the value to a float (issue 31)."""
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int (or Fraction) beyond the largest float
        return "must be a number at most about 1.8e308 in magnitude (a float's range)"
    if not finite:
        return "must be a finite number"
    if constraint == "positive" and not value > 0:
        return "must be > 0"
    if constraint == "nonnegative" and not value >= 0:
        return "must be >= 0"
    if constraint in ("int>=0", "int>=1"):
        if value != int(value):
            return "must be an integer"
        low = 0 if constraint == "int>=0" else 1
        if value < low:
            return f"must be >= {low}"
    if constraint == "unit" and not 0 < value <= 1:
        return "must be in (0, 1]"
    if constraint == "prob" and not 0 <= value <= 1:
        return "must be in [0, 1]"
    return None


@dataclass(frozen=True)
class EnvSignature:
    """A built-in environment: parameters and the state quantities predicates read.

    ``quantities`` names what the environment exposes to predicates:
    ``position`` (a 2-D point: the car, the arm's end effector), ``pole_angle``
    (cartpole), ``angle`` (pendulum), ``tip_height`` (acrobot); every
    environment exposes ``obs`` (the observation vector).  ``init_dim`` is the
    dimension of the space an ``init`` distribution is written in (``None``:
    only the environment's default initial distribution).
    """

    name: str
    params: tuple[ParamSpec, ...]
    quantities: tuple[str, ...]
    obs_dim: int
    action_dim: int
    init_dim: int | None
    doc: str
    gym_id: str | None = None  # the gymnasium environment it reproduces

    def param(self, name: str) -> ParamSpec | None:
        return next((p for p in self.params if p.name == name), None)

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


P = ParamSpec

ENVIRONMENTS: dict[str, EnvSignature] = {
    "car2d": EnvSignature(
        "car2d",
        (P("noise", 0.05, "nonnegative", "std of the truncated-normal step noise"),
         P("max_speed", 1.0, "positive", "distance covered per step at full speed")),
        ("position", "obs"), obs_dim=2, action_dim=2, init_dim=2,
        doc="DiRL's 2-D car: speed = max_speed * (0.5 a0 + 0.5), heading = pi a1"),
    "inertia_car": EnvSignature(
        "inertia_car",
        (P("dt", 0.1, "positive", "length of one step (time units)"),
         P("max_accel", 20.0, "positive", "acceleration at full action, per time unit squared"),
         P("drag", 0.5, "nonnegative",
           "velocity lost per time unit, as a fraction: v' = (1 - drag dt) v + ..."),
         P("max_speed", 10.0, "positive",
           "the speed |v| is clipped to this after each step (per time unit)"),
         P("noise", 1.0, "nonnegative",
           "std of the truncated-normal noise added to the acceleration, per axis")),
        ("position", "obs"), obs_dim=4, action_dim=2, init_dim=2,
        doc="2-D car with inertia: the action is an acceleration, v' = (1 - drag dt) v + "
            "dt max_accel a, |v'| clipped to max_speed, p' = p + dt v'; obs = (x, y, vx, vy); "
            "init is written over the position (the car starts at rest)"),
    "arm2link": EnvSignature(
        "arm2link",
        (P("l1", 10.0, "positive", "length of the first link"),
         P("l2", 10.0, "positive", "length of the second link"),
         P("max_step", 0.2, "positive", "largest joint-angle change per step (radians)")),
        ("position", "obs"), obs_dim=4, action_dim=2, init_dim=2,
        doc="two-link planar arm; actions move the joint angles, predicates read the "
            "end effector; init is written in end-effector coordinates"),
    "cartpole": EnvSignature(
        "cartpole",
        (P("gravity", 9.8, "positive"), P("masscart", 1.0, "positive"),
         P("masspole", 0.1, "positive"), P("length", 0.5, "positive", "half the pole length"),
         P("force_mag", 10.0, "positive"), P("tau", 0.02, "positive")),
        ("pole_angle", "obs"), obs_dim=4, action_dim=1, init_dim=None,
        doc="batched CartPole-v1 (no termination; action > 0 pushes right)",
        gym_id="CartPole-v1"),
    "pendulum": EnvSignature(
        "pendulum",
        (P("g", 10.0, "positive"), P("m", 1.0, "positive"), P("l", 1.0, "positive"),
         P("max_speed", 8.0, "positive"), P("max_torque", 2.0, "positive"),
         P("dt", 0.05, "positive")),
        ("angle", "obs"), obs_dim=3, action_dim=1, init_dim=None,
        doc="batched Pendulum-v1", gym_id="Pendulum-v1"),
    "acrobot": EnvSignature(
        "acrobot",
        (P("link_mass_1", 1.0, "positive"), P("link_mass_2", 1.0, "positive"),
         P("link_length_1", 1.0, "positive"), P("link_length_2", 1.0, "positive"),
         P("link_com_pos_1", 0.5, "positive"), P("link_com_pos_2", 0.5, "positive"),
         P("link_moi", 1.0, "positive")),
        ("tip_height", "obs"), obs_dim=6, action_dim=1, init_dim=None,
        doc="batched Acrobot-v1 (action in [-1, 1] is rounded to the torque -1, 0 or +1)",
        gym_id="Acrobot-v1"),
}

#: ``env gym("Id-v0", param = value, ...)``: any gymnasium environment by id.
#: Its parameters are checked when the environment is made (they depend on the id).
GYM_ENV = "gym"


@dataclass(frozen=True)
class FunctionSignature:
    """A built-in function: positional/keyword parameters with kinds.

    ``kinds`` per parameter: ``number``, ``vector``, ``point``, ``region``,
    ``box``, ``ball``, ``pred``; ``returns`` is the kind of the result.
    ``needs`` is the environment quantity a predicate reads.
    """

    name: str
    params: tuple[tuple[str, str, object], ...]  # (name, kind, default or REQUIRED)
    returns: str
    doc: str
    needs: str | None = None


REQUIRED = object()

PREDICATES: dict[str, FunctionSignature] = {
    "reach": FunctionSignature(
        "reach", (("target", "point|ball", REQUIRED), ("eps", "number", None)), "pred",
        "within eps of a point (Euclidean), or inside a ball: eps - ||s - target||",
        needs="position"),
    "inside": FunctionSignature(
        "inside", (("region", "region", REQUIRED),), "pred",
        "inside a box or ball: signed distance to the boundary, > 0 inside",
        needs="position"),
    "avoid": FunctionSignature(
        "avoid", (("region", "region", REQUIRED),), "pred",
        "outside a box or ball: signed distance to the region, > 0 outside",
        needs="position"),
    "hold_angle": FunctionSignature(
        "hold_angle", (("target", "number", REQUIRED), ("eps", "number", REQUIRED),
                       ("steps", "number", 1)), "pred",
        "the pole angle has stayed within eps of target for the last `steps` states",
        needs="pole_angle"),
    "reach_angle": FunctionSignature(
        "reach_angle", (("target", "number", REQUIRED), ("eps", "number", REQUIRED)), "pred",
        "the pendulum angle (wrapped to [-pi, pi)) is within eps of target",
        needs="angle"),
    "tip_above": FunctionSignature(
        "tip_above", (("height", "number", REQUIRED),), "pred",
        "the acrobot's tip, -cos(t1) - cos(t1 + t2), is above height",
        needs="tip_height"),
    "above": FunctionSignature(
        "above", (("dim", "number", REQUIRED), ("value", "number", REQUIRED)), "pred",
        "observation component dim is above value: obs[dim] - value", needs="obs"),
    "below": FunctionSignature(
        "below", (("dim", "number", REQUIRED), ("value", "number", REQUIRED)), "pred",
        "observation component dim is below value: value - obs[dim]", needs="obs"),
}

#: Predicates available as plain names.
BUILTIN_PREDICATE_NAMES = ("true",)

REGIONS: dict[str, FunctionSignature] = {
    "box": FunctionSignature("box", (("lo", "point", REQUIRED), ("hi", "point", REQUIRED)),
                             "box", "the axis-aligned box [lo, hi]"),
    "ball": FunctionSignature("ball", (("center", "point", REQUIRED),
                                       ("radius", "number", REQUIRED)),
                              "ball", "the closed ball of radius around center"),
    "center": FunctionSignature("center", (("of", "region|pred", REQUIRED),), "point",
                                "the centre of a region, or of the region of a predicate"),
}

DISTRIBUTIONS: dict[str, FunctionSignature] = {
    "uniform": FunctionSignature("uniform", (("region", "box", REQUIRED),), "dist",
                                 "uniform over a box"),
    "normal": FunctionSignature("normal", (("mean", "point", REQUIRED),
                                           ("std", "number", REQUIRED),
                                           ("trunc", "number", 1.0)), "dist",
                                "normal around mean, truncated at +-trunc standard deviations"),
}

MATH_FUNCTIONS: dict[str, FunctionSignature] = {
    name: FunctionSignature(name, (("x", "number", REQUIRED),), "number", f"math.{name}")
    for name in ("sqrt", "sin", "cos", "abs")
}

MATH_CONSTANTS: dict[str, float] = {"pi": math.pi}


@dataclass(frozen=True)
class LearnSetting:
    name: str
    default: object
    kind: str  # "int" | "number" | "ints" | "word"
    constraint: str
    doc: str
    choices: tuple[str, ...] = field(default=())
    #: The largest value accepted (None: no maximum); an int setting bounds the
    #: work or memory it asks for.
    maximum: float | None = None


def check_maximum(value: float, setting: "LearnSetting") -> str | None:
    """Why ``value`` exceeds ``setting``'s maximum, or None."""
    if setting.maximum is not None and value > setting.maximum:
        return f"must be at most {setting.maximum}"
    return None


L = LearnSetting

#: ``learn { ... }`` keys, with the paper's settings as defaults (appendix,
#: "Implementation Level Details"); where the paper is silent, the public
#: GenRL code's value (see docs/algorithm.md).
LEARN_SETTINGS: dict[str, LearnSetting] = {s.name: s for s in (
    L("degree", 1, "int", "int>=0", "degree m of the kappa-polynomial", maximum=8),
    L("directions", 30, "int", "int>=1", "ARS directions sampled per iteration",
      maximum=10_000),
    L("top_directions", 8, "int", "int>=1", "ARS directions kept for the update",
      maximum=10_000),
    # Measured (docs/algorithm.md, "Step sizes"): the paper's 1 -> 0.1 with the
    # reference update (no extra nu factor) moves every parameter by ~0.35 per
    # iteration; on choice it left every edge at success 0, 0.03 -> 0.003 learned
    # them all. Kappa uses 0.2x these.
    L("step_size", 0.03, "number", "positive", "initial ARS learning rate"),
    L("final_step_size", 0.003, "number", "positive", "learning rate after step decay"),
    L("exploration_noise", 0.05, "number", "positive", "ARS perturbation scale nu"),
    L("iterations", 200, "int", "int>=1",
      "ARS iterations for each base edge policy, and the most any ARS run of an edge makes",
      maximum=1_000_000),
    L("kappa_iterations", 200, "int", "int>=1",
      "ARS iterations for each edge's kappa (and genrl-ir's refinement), at most iterations",
      maximum=1_000_000),
    L("hidden", (30, 30), "ints", "int>=1", "hidden layer widths of each edge policy",
      maximum=4096),
    L("horizon", 15, "int", "int>=1", "steps per training episode of an edge",
      maximum=100_000),
    L("test_horizon", 60, "int", "int>=1", "steps per test episode of a whole task",
      maximum=100_000),
    L("rollouts", 1000, "int", "int>=1", "rollouts per success-probability estimate",
      maximum=1_000_000),
    L("train_rollouts", 5, "int", "int>=1", "rollouts per perturbed policy during ARS",
      maximum=10_000),
    L("edge_rollouts", 100, "int", "int>=1", "rollouts per edge-success estimate",
      maximum=1_000_000),
    # Measured (docs/algorithm.md, "Safety penalty"): DiRL's 0 lets a policy that
    # cuts through an obstacle and ends near the target outscore a safe detour;
    # 3 made every training instance of the three 1-reach obstacle rows succeed.
    L("safety_penalty", 3.0, "number", "nonnegative",
      "reward lost per training step after the edge's safety constraint is violated, "
      "besides DiRL's cap of -1"),
    L("threshold", 0.9, "number", "prob", "success iff probability > threshold"),
    L("feasibility", 0.1, "number", "prob",
      "a training instance is dropped from an edge whose success stays below this"),
    L("temperature", 1.0, "number", "positive", "softmin temperature over instances"),
    L("max_failures", 5, "int", "int>=1", "open test ranges stop after this many failures",
      maximum=MAX_INSTANCE_INDEX),
    L("max_open_instances", 200, "int", "int>=1",
      "an open test range tries at most this many instances (reaching it means 'at least')",
      maximum=MAX_INSTANCE_INDEX),
    L("guard_features", "index", "word", "any",
      "features of the guards: the instance index, or the environment inputs "
      "(the parameters of the instance's initial distribution)", ("index", "inputs")),
    # Measured over the suite (docs/algorithm.md, "Kappa templates").
    L("kappa_template", "full", "word", "any",
      "which coordinates of the edge policy kappa changes: all of them (the paper's "
      "reading), the biases of the first and output layers, or every bias",
      ("full", "io_biases", "biases")),
    L("kappa_noise", 1.0, "number", "positive",
      "kappa's ARS perturbs by this times exploration_noise (its step is already 0.2x)"),
    L("ir_kappa", "off", "word", "any",
      "genrl-ir: the kappa template on top of the IR-informed observation (off: every "
      "instance runs the same policy on its own observation)",
      ("off", "full", "io_biases", "biases")),
    L("ir_family", "odd", "word", "any",
      "genrl-ir: the edge policy family: odd (no biases, tanh; pi(-o) = -pi(o)), odd_relu "
      "(tanh(g(o) - g(-o)) for a ReLU MLP g) or the paper's mlp", ("odd", "odd_relu", "mlp")),
    L("ir_fit", "refine", "word", "any",
      "genrl-ir: train each edge policy on instance 0 (base), on every reachable "
      "training instance at once (all, softmin), or on instance 0 and then on all of "
      "them from there (refine)", ("base", "all", "refine")),
    L("ir_stop", "all", "word", "any",
      "genrl-ir, environments with a position: stop an edge's ARS once its rate is at "
      "final_step_size and its reward has not improved for 10 iterations: the base "
      "policy's run on instance 0 and the run over every training instance (all), only "
      "the latter (softmin: ir_fit all or refine), or never (off); a kappa on top "
      "(ir_kappa) runs every iteration",
      ("off", "softmin", "all")),
    L("ir_env_inputs", "off", "word", "any",
      "genrl-ir, environments without a position (classic control): also observe the "
      "environment parameters that vary across instances", ("off", "on")),
    L("ir_frame", "auto", "word", "any",
      "genrl-ir: observe and act in the goal frame (the observation rotated so the goal "
      "vector is its first axis, the action a displacement in that frame), in the world "
      "frame, or auto: the goal frame where the environment moves by displacements (car2d)",
      ("auto", "world", "goal")),
    L("ir_detour", 0.5, "number", "nonnegative",
      "genrl-ir: read the vector to the next waypoint of the shortest path around the "
      "edge's avoided boxes grown by this margin, instead of the goal vector and the "
      "boxes (0: off)"),
    L("goal_clip", 0.0, "number", "nonnegative",
      "genrl-ir: the goal vector is clipped to this times the median start distance of "
      "instance 0 (0: never clipped)"),
    # Chosen on benchmarks/heldout/dev (2 seeds, genrl-ir unseen medians; 0 / 12 / 24):
    # car_box_up 99 / 99 / 99, inertia_left 50.5 / 104.5 / 104.5, inertia_park_up
    # 67.5 / 68 / 69, inertia_wall_seq 3 / 41 / 81.5.
    L("ir_samples", 24, "int", "int>=0",
      "genrl-ir (ir_fit all or refine, environments with a position): also fit each edge "
      "policy on this many instances at real indices sampled from the update rules' "
      "closed forms over [0, ir_sample_span x the last training index], on test_horizon "
      "steps (0: the training instances only)", maximum=10_000),
    L("ir_sample_span", 10.0, "number", "positive",
      "genrl-ir: the sampled indices (ir_samples) reach this times the last training index"),
    L("seed", 0, "int", "int>=0", "seed of every random choice", maximum=2**63 - 1),
)}


# --------------------------------------------------------------------------- shared defaults
# One table each, read by both the checker (spectrl_dsl.check) and the compiler
# (spectrl_dsl.ir); tests/test_defaults.py fails when either writes its own copy again.

#: The instance index: the name ``i`` in predicate, region, init and env expressions
#: (unless a definition or parameter of that name shadows it), ``Var("i")`` in the IR.
INSTANCE_NAME = "i"

#: The training instances when a file declares no ``train``: inclusive ranges ``0..5``
#: (design.md: |T| = 6, the paper's common setting).
DEFAULT_TRAIN: tuple[tuple[int, int], ...] = ((0, 5),)

#: Range constraints (``check_constraint``) of built-in function arguments, as
#: docs/language.md states them: ``eps``, radii and ``trunc`` > 0, ``steps`` an integer
#: >= 1, ``std`` >= 0, ``dim`` an index.  The checker applies them to constant
#: arguments (E304), the compiler to each instance's values (E603).
ARG_CONSTRAINTS: dict[tuple[str, str], str] = {
    ("reach", "eps"): "positive",
    ("ball", "radius"): "positive",
    ("normal", "std"): "nonnegative",
    ("normal", "trunc"): "positive",
    ("hold_angle", "eps"): "positive",
    ("hold_angle", "steps"): "int>=1",
    ("reach_angle", "eps"): "positive",
    ("above", "dim"): "int>=0",
    ("below", "dim"): "int>=0",
}

#: Per built-in predicate: (the argument ``update_pred p shift v`` moves, the argument
#: ``update_pred p scale c`` resizes); None where it has none (scaling ``tip_above`` is
#: E408 in the checker, E610 in the compiler).
PREDICATE_TRANSFORMS: dict[str, tuple[str | None, str | None]] = {
    "reach": ("target", "eps"),
    "inside": ("region", "region"),
    "avoid": ("region", "region"),
    "hold_angle": ("target", "eps"),
    "reach_angle": ("target", "eps"),
    "tip_above": ("height", None),
    "above": ("value", None),
    "below": ("value", None),
}

__all__ += ["INSTANCE_NAME", "DEFAULT_TRAIN", "ARG_CONSTRAINTS", "PREDICATE_TRANSFORMS"]


def numeric_attributes(u) -> tuple[tuple[str, float], ...]:
    """The public real-valued attributes of an unwrapped gymnasium env, ``(name, value)``
    sorted by name: what a spec may set as the parameters of ``env gym("Id", ...)``
    (the checker's ``check.gym_info`` and the backend's ``envs.gym_adapter`` read the
    parameters of a gym environment by this one rule)."""
    found = []
    for name in dir(u):
        if name.startswith("_") or name.startswith("np_random"):
            continue
        try:
            value = getattr(u, name)
        except Exception:  # noqa: BLE001 - properties that need state
            continue
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            found.append((name, float(value)))
    return tuple(sorted(found))


__all__ += ["numeric_attributes"]


@dataclass(frozen=True)
class GymExtras:
    """What ``env gym("Id", ...)`` has besides the numeric attributes, for one unwrapped
    gymnasium class: parameters that choose what the environment draws at reset (each
    copy resets with its row's values; ``envs.gym_adapter`` applies and validates them)
    and a ``position`` quantity, so that ``reach``, ``inside`` and ``avoid`` apply."""

    reset_params: tuple[str, ...]
    position_dim: int | None
    position: str                 # what the position is, for messages and docs


#: Per unwrapped gymnasium class name (the checker's ``check.gym_info`` and the backend's
#: ``envs.gym_adapter`` read it, so a spec is checked as it is trained).
GYM_EXTRAS: dict[str, GymExtras] = {
    "ReacherEnv": GymExtras(("target_x", "target_y"), 2, "the fingertip's (x, y)"),
    "PointMazeEnv": GymExtras(("goal_row", "goal_col", "reset_row", "reset_col"), 2,
                              "the ball's (x, y), the achieved_goal"),
}

#: The packages whose gymnasium ids ``env gym("Id")`` may name without importing anything
#: the spec names: when an id is not registered yet, each installed one is imported once
#: (importing it registers its ids) and the id is looked up again.  A fixed list.
GYM_PLUGINS = ("gymnasium_robotics",)


def register_gym_plugins() -> None:
    """Import the installed :data:`GYM_PLUGINS` (their notices on stderr are dropped)."""
    import contextlib
    import importlib
    import io

    for name in GYM_PLUGINS:
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                importlib.import_module(name)
        except Exception:  # noqa: BLE001 - a broken or absent plugin registers nothing
            continue


__all__ += ["GymExtras", "GYM_EXTRAS", "GYM_PLUGINS", "register_gym_plugins"]
