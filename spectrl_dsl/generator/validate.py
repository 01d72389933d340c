"""Load-time validation of a policy generator's manifest and tensors.

``read_artifact`` proves that a file is a well-formed, hash-consistent
artifact; the hashes prove nothing about intent (anyone can edit a file and
recompute them). :func:`validate_generator` therefore checks every field the
generator uses before any of it is used, so that a forged or damaged artifact
is refused by ``load_generator`` with :class:`ArtifactError` and never fails
later, at evaluation time (docs/algorithm.md, "Threat model"):

* the IR decodes, its instance sets lie in ``0..MAX_INSTANCE_INDEX``, and its
  environment is a built-in or a gymnasium id that is **already registered**
  and has no ``module:`` prefix (``gymnasium.make("mod:Env-v0")`` imports
  ``mod``: the loader imports nothing an artifact names);
* every learn setting is known, of its kind (an int is a JSON integer), in its
  range and below its maximum (``catalog.LEARN_SETTINGS``), and one test
  evaluation's states fit :data:`MAX_ROLLOUT_STATES`;
* every IR edge has exactly one edge entry with the common architecture, its
  tensors have the dtype and shape that architecture implies (base ``(P,)``,
  kappa ``(m + 1, P)``, normaliser count ``(1,)``, mean and m2 ``(obs_dim,)``),
  every value is finite, counts and m2 are ``>= 0``;
* a guard for every branching vertex, choosing only among its out-edges, on
  the features its mode defines; the training instances and the optional
  ``method`` / ``policy_input`` sections.

Pure checks: nothing here imports or runs what a manifest names.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import torch

from spectrl_dsl import catalog
from spectrl_dsl.generator.artifact import ArtifactError
from spectrl_dsl.ir.serialize import from_json_obj
from spectrl_dsl.learn.features import feature_names
from spectrl_dsl.learn.guards import Guard
from spectrl_dsl.learn.policy import PolicyShape
from spectrl_dsl.pipeline import environment_problem  # noqa: F401 - moved there (issue 12)

__all__ = ["validate_generator", "validate_checkpoint", "check_gym_id", "rollout_budget_error", "environment_problem",
           "MAX_ROLLOUT_STATES", "MAX_KAPPA_DEGREE"]

#: rollouts * (test_horizon + 1) of one success estimate: its states array
#: (rollouts, test_horizon + 1, state_dim) float64 stays within a few hundred MB.
MAX_ROLLOUT_STATES = catalog.MAX_ROLLOUT_STATES
MAX_KAPPA_DEGREE = catalog.LEARN_SETTINGS["degree"].maximum
#: A training method's name (genrl, base1, ...): recorded, never looked up or imported.
_METHOD = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")
_FLOAT_DTYPES = (torch.float32, torch.float64)


def check_gym_id(gym_id) -> str | None:
    """Why ``gym_id`` may not be made, or None (``envs.gym_adapter.gym_id_problem``:
    only ids already in gymnasium's registry, never ``module:Env``)."""
    from spectrl_dsl.envs.gym_adapter import gym_id_problem

    return gym_id_problem(gym_id)


def rollout_budget_error(rollouts: int, horizon: int) -> str | None:
    """Why ``rollouts`` rollouts of ``horizon`` steps are too many to hold, or None."""
    if rollouts * (horizon + 1) > MAX_ROLLOUT_STATES:
        return (f"{rollouts} rollouts of {horizon} steps would hold "
                f"{rollouts * (horizon + 1)} states; the limit is {MAX_ROLLOUT_STATES} "
                f"(use fewer rollouts)")
    return None


class _Check:
    def __init__(self, where):
        self.where = where

    def fail(self, problem: str):
        raise ArtifactError(self.where, problem)

    def dict(self, value, what: str) -> dict:
        if not isinstance(value, dict):
            self.fail(f"{what} must be a JSON object, found {type(value).__name__}")
        return value

    def list(self, value, what: str) -> list:
        if not isinstance(value, list):
            self.fail(f"{what} must be a JSON array, found {type(value).__name__}")
        return value

    def str(self, value, what: str) -> str:
        if not isinstance(value, str):
            self.fail(f"{what} must be a string, found {type(value).__name__}")
        return value

    def int(self, value, what: str, low: int = 0, high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(f"{what} must be an integer, found {_brief(value)}")
        if value < low or (high is not None and value > high):
            self.fail(f"{what} must be in {low}..{high if high is not None else ''}, "
                      f"found {_brief(value)}")
        return value

    def number(self, value, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"{what} must be a finite number, found {_brief(value)}")
        try:
            number = float(value)
        except OverflowError:  # a JSON integer no float holds (10**400): issue 31
            self.fail(f"{what} must be a finite number, at most about 1.8e308 in magnitude "
                      f"(a float's range), found {_brief(value)}")
        if not math.isfinite(number):
            self.fail(f"{what} must be a finite number, found {_brief(value)}")
        return number

    def key(self, mapping: dict, key: str, what: str):
        if key not in mapping:
            self.fail(f"{what} lacks {key!r}")
        return mapping[key]


def _brief(value) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**60:
        return f"{'a negative' if value < 0 else 'an'} integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _settings(c: _Check, raw) -> dict:
    settings = c.dict(raw, "the manifest's 'hyperparameters'")
    for key, value in settings.items():
        spec = catalog.LEARN_SETTINGS.get(key)
        what = f"hyperparameter {key!r}"
        if spec is None:
            c.fail(f"unknown {what}")
        if spec.kind == "word":
            c.str(value, what)
            if spec.choices and value not in spec.choices:
                c.fail(f"{what} must be one of {', '.join(spec.choices)}, found {_brief(value)}")
            continue
        if spec.kind == "ints":
            items = c.list(value, what) if not isinstance(value, int) else [value]
            if not items:
                c.fail(f"{what} must not be empty")
            numbers = [c.int(v, what, 0) for v in items]
        elif spec.kind == "int":
            numbers = [c.int(value, what, 0)]
        else:
            numbers = [c.number(value, what)]
        for v in numbers:
            why = catalog.check_constraint(v, spec.constraint) or catalog.check_maximum(v, spec)
            if why:
                c.fail(f"{what} {why}, found {_brief(v)}")
    for key in ("rollouts", "test_horizon", "threshold", "max_failures"):
        c.key(settings, key, "the manifest's 'hyperparameters'")
    why = rollout_budget_error(settings["rollouts"], settings["test_horizon"])
    if why:
        c.fail(f"hyperparameters: {why}")
    return settings


def _ir(c: _Check, raw):
    c.dict(raw, "the manifest's 'ir'")
    try:
        ir = from_json_obj(raw)
        ir.graph  # noqa: B018 - builds (and so checks) the graph once
        ir.topological_order()
    except ArtifactError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of hostile data is a refusal
        c.fail(f"the manifest's IR is malformed ({type(exc).__name__}: {_brief(str(exc))})")
    for name, instances in (("train", ir.train), ("test", ir.test)):
        for start, stop in instances.ranges:
            for i in (start, stop):
                if i is not None:
                    c.int(i, f"the IR's {name} instances", 0, catalog.MAX_INSTANCE_INDEX)
    _iterates(c, raw)
    env = ir.env
    if env.name == catalog.GYM_ENV:
        why = check_gym_id(env.gym_id)
        if why:
            c.fail(why)
    elif env.name not in catalog.ENVIRONMENTS:
        c.fail(f"unknown environment {_brief(env.name)}")
    return ir


def _iterates(c: _Check, raw) -> None:
    """Every ``iterate`` node of the IR's JSON: ``component`` indexes its ``vars`` (and
    ``step``, ``init`` and ``closed`` have one entry per variable), or evaluating it fails
    (IndexError; an index no machine integer holds, ``10**400``, even before: issue 31)."""
    stack = [raw]
    while stack:
        node = stack.pop()
        if isinstance(node, list):
            stack.extend(node)
            continue
        if not isinstance(node, dict):
            continue
        stack.extend(node.values())
        body = node.get("iterate") if len(node) == 1 else None
        if not isinstance(body, dict):
            continue
        n = len(c.list(c.key(body, "vars", "an IR iterate"), "an IR iterate's vars"))
        for field in ("step", "init") + (("closed",) if body.get("closed") is not None else ()):
            if len(c.list(c.key(body, field, "an IR iterate"), f"an IR iterate's {field}")) != n:
                c.fail(f"an IR iterate has {n} variables but another number of {field!r} entries")
        c.int(c.key(body, "component", "an IR iterate"), "an IR iterate's component", 0, n - 1)


def _tensor(c: _Check, tensors: Mapping[str, torch.Tensor], name, shape: tuple[int, ...],
            what: str, nonnegative: bool = False) -> torch.Tensor:
    if not isinstance(name, str) or name not in tensors:
        c.fail(f"{what}: no tensor {_brief(name)} in the artifact")
    t = tensors[name]
    if t.dtype not in _FLOAT_DTYPES:
        c.fail(f"{what}: tensor {name!r} is {str(t.dtype).removeprefix('torch.')}, "
               f"expected float32 or float64")
    if tuple(t.shape) != shape:
        c.fail(f"{what}: tensor {name!r} has shape {list(t.shape)}, expected {list(shape)}")
    if not bool(torch.isfinite(t).all()):
        c.fail(f"{what}: tensor {name!r} holds non-finite values (inf or nan)")
    if nonnegative and bool((t < 0).any()):
        c.fail(f"{what}: tensor {name!r} holds negative values")
    return t


def _edges(c: _Check, raw, tensors, ir, settings) -> None:
    entries = c.list(raw, "the manifest's 'edges'")
    expected = {e.key for e in ir.edges}
    seen: set = set()
    shape = degree = None
    used: set = set()
    for n, entry in enumerate(entries):
        c.dict(entry, f"edge entry {n}")
        key = (c.str(c.key(entry, "source", f"edge entry {n}"), f"edge entry {n} 'source'"),
               c.str(c.key(entry, "dest", f"edge entry {n}"), f"edge entry {n} 'dest'"))
        label = f"edge {key[0]}->{key[1]}"
        if key not in expected:
            c.fail(f"{label} is not an edge of the artifact's abstract graph")
        if key in seen:
            c.fail(f"{label} appears twice")
        seen.add(key)
        arch = c.dict(c.key(entry, "architecture", label), f"{label} 'architecture'")
        obs_dim = c.int(c.key(arch, "obs_dim", label), f"{label} obs_dim", 1, 4096)
        action_dim = c.int(c.key(arch, "action_dim", label), f"{label} action_dim", 1, 4096)
        hidden = c.list(c.key(arch, "hidden", label), f"{label} hidden")
        high = catalog.LEARN_SETTINGS["hidden"].maximum
        widths = tuple(c.int(h, f"{label} hidden width", 1, high) for h in hidden)
        if len(widths) > 16:
            c.fail(f"{label} has {len(widths)} hidden layers; at most 16")
        try:
            this = PolicyShape.from_dict({**arch, "obs_dim": obs_dim, "action_dim": action_dim,
                                          "hidden": widths})
        except (ValueError, TypeError) as exc:
            c.fail(f"{label} architecture: {exc}")
        if shape is not None and this != shape:
            c.fail(f"{label} has another architecture than the other edges")
        shape = this
        kappa = c.dict(c.key(entry, "kappa", label), f"{label} 'kappa'")
        this_degree = c.int(c.key(kappa, "degree", label), f"{label} kappa degree", 0,
                            MAX_KAPPA_DEGREE)
        if degree is not None and this_degree != degree:
            c.fail(f"{label} has another kappa degree than the other edges")
        degree = this_degree
        if "degree" in settings and settings["degree"] != degree:
            c.fail(f"{label} has kappa degree {degree}, the hyperparameters say {settings['degree']}")
        names = c.dict(c.key(entry, "tensors", label), f"{label} 'tensors'")
        p = this.num_params
        _tensor(c, tensors, names.get("base"), (p,), f"{label} base")
        _tensor(c, tensors, names.get("kappa"), (degree + 1, p), f"{label} kappa")
        _tensor(c, tensors, names.get("norm_count"), (1,), f"{label} normaliser count",
                nonnegative=True)
        _tensor(c, tensors, names.get("norm_mean"), (obs_dim,), f"{label} normaliser mean")
        _tensor(c, tensors, names.get("norm_m2"), (obs_dim,), f"{label} normaliser m2",
                nonnegative=True)
        used.update(names.get(w) for w in ("base", "kappa", "norm_count", "norm_mean", "norm_m2"))
        normalizer = entry.get("normalizer", {})
        if not isinstance(normalizer, dict) or \
                not isinstance(normalizer.get("centered", True), bool):
            c.fail(f"{label} normalizer 'centered' must be true or false")
        if "observation" in entry:
            observation = c.dict(entry["observation"], f"{label} 'observation'")
            clip = observation.get("clip")
            if clip is not None and not (c.number(clip, f"{label} observation clip") > 0):
                c.fail(f"{label} observation clip must be positive or null, found {clip}")
    missing = sorted(expected - seen)
    if missing:
        c.fail(f"the edges {', '.join(f'{a}->{b}' for a, b in missing)} have no policy")
    extra = sorted(set(tensors) - used)
    if extra:
        c.fail(f"the tensors {_brief(extra)} belong to no edge")


def _guards(c: _Check, raw, ir) -> None:
    guards = c.dict(raw, "the manifest's 'guards'")
    mode = c.str(c.key(guards, "features", "the manifest's 'guards'"), "guards 'features'")
    choices = catalog.LEARN_SETTINGS["guard_features"].choices
    if mode not in choices:
        c.fail(f"guards 'features' must be one of {', '.join(choices)}, found {_brief(mode)}")
    try:
        names = tuple(feature_names(ir, mode))
    except Exception as exc:  # noqa: BLE001 - a malformed IR for this mode
        c.fail(f"guards: no {mode} features for this IR ({_brief(str(exc))})")
    vertices = c.dict(c.key(guards, "vertices", "the manifest's 'guards'"), "guards 'vertices'")
    outs = {v.id: {e.key for e in ir.out_edges(v.id)} for v in ir.vertices}
    for u, data in vertices.items():
        if u not in outs or len(outs[u]) < 2:
            c.fail(f"a guard at {_brief(u)}, which is not a branching vertex")
        try:
            guard = Guard.from_dict(c.dict(data, f"the guard at {u}"))
        except (ValueError, TypeError, KeyError, OverflowError) as exc:
            c.fail(f"the guard at {u} is malformed ({_brief(str(exc))})")
        if guard.vertex != u or not all(
                len(e) == 2 and all(isinstance(x, str) for x in e) for e in guard.classes) \
                or not set(guard.classes) <= outs[u]:
            c.fail(f"the guard at {u} chooses edges that do not leave {u}")
        if tuple(guard.feature_names) != names:
            c.fail(f"the guard at {u} reads the features {list(guard.feature_names)}, "
                   f"mode {mode!r} gives {list(names)}")
        if len(guard.integer_features) != len(names) or \
                not all(math.isfinite(t) for t in guard.threshold) or \
                not all(math.isfinite(x) for v in guard.value for x in v):
            c.fail(f"the guard at {u} holds non-finite thresholds or weights")
    missing = sorted(u for u, es in outs.items() if len(es) > 1 and u not in vertices)
    if missing:
        c.fail(f"the branching vertices {', '.join(missing)} have no guard")


def validate_generator(manifest: dict, tensors: Mapping[str, torch.Tensor], where):
    """The IR of a policy generator's manifest, once everything it holds is checked;
    :class:`ArtifactError` naming the first problem otherwise."""
    c = _Check(where)
    c.dict(manifest, "the manifest")
    for section in ("spec", "ir", "hyperparameters", "edges", "guards", "metrics"):
        c.key(manifest, section, "the manifest")
    spec = c.dict(manifest["spec"], "the manifest's 'spec'")
    c.str(c.key(spec, "source", "the manifest's 'spec'"), "spec 'source'")
    if "filename" in spec:
        c.str(spec["filename"], "spec 'filename'")
    settings = _settings(c, manifest["hyperparameters"])
    ir = _ir(c, manifest["ir"])
    _edges(c, manifest["edges"], tensors, ir, settings)
    _guards(c, manifest["guards"], ir)
    metrics = c.dict(manifest["metrics"], "the manifest's 'metrics'")
    train = c.list(c.key(metrics, "train_instances", "the manifest's 'metrics'"),
                   "metrics 'train_instances'")
    for i in train:
        c.int(i, "a training instance", 0, catalog.MAX_INSTANCE_INDEX)
    method = manifest.get("method", "genrl")
    if not isinstance(method, str) or not _METHOD.match(method):
        c.fail(f"the training method {_brief(method)} is not a method name")
    if "observation" in manifest:
        layout = c.dict(manifest["observation"], "the manifest's 'observation'")
        kind = c.str(c.key(layout, "kind", "the manifest's 'observation'"), "observation 'kind'")
        if kind not in ("relative", "env"):
            c.fail(f"observation 'kind' must be 'relative' or 'env', found {_brief(kind)}")
        c.int(layout.get("obstacles", 0), "observation 'obstacles'", 0, 64)
        frame = c.str(layout.get("frame", "world"), "observation 'frame'")
        if frame not in ("world", "goal"):
            c.fail(f"observation 'frame' must be 'world' or 'goal', found {_brief(frame)}")
        detour = c.number(layout.get("detour", 0.0), "observation 'detour'")
        if not (math.isfinite(detour) and 0 <= detour <= 1e6):
            c.fail(f"observation 'detour' must be a margin in [0, 1e6], found {detour}")
        if kind == "env" and (frame != "world" or detour):
            c.fail("an 'env' observation has neither a goal frame nor detours")
        for text in c.list(layout.get("narrowed", []), "observation 'narrowed'")[:64]:
            c.str(text, "an observation narrowing")
        if len(layout.get("narrowed", [])) > 64:
            c.fail("observation 'narrowed' lists more than 64 entries")
        state = c.list(layout.get("state", []), "observation 'state'")
        for k in state:
            c.int(k, "an observed state component", 0, 1024)
        if state and (kind != "relative" or frame != "world" or len(set(state)) != len(state)):
            c.fail("observation 'state' lists distinct components of a 'relative' layout in "
                   "the world frame only")
        known = {p.name for p in ir.env.params}
        for name in c.list(layout.get("env_params", []), "observation 'env_params'"):
            if c.str(name, "an observed environment parameter") not in known:
                c.fail(f"the observation reads {_brief(name)}, which is not a parameter of "
                       f"the environment")
    if "policy_input" in manifest:
        extra = c.dict(manifest["policy_input"], "the manifest's 'policy_input'")
        if set(extra) - {"instance_index"}:
            c.fail(f"unknown policy inputs {_brief(sorted(extra))}")
        if "instance_index" in extra:
            index = c.dict(extra["instance_index"], "policy_input 'instance_index'")
            scale = c.number(c.key(index, "scale", "policy_input 'instance_index'"),
                             "policy_input instance_index scale")
            if not scale > 0:
                c.fail(f"policy_input.instance_index.scale must be positive, found {scale}")
    return ir


def _float_or_none(c: _Check, value, what: str) -> None:
    """A checkpoint float: a number, None, or the repr of inf/-inf/nan (``_json_float``)."""
    if value is None or (isinstance(value, str) and value in ("inf", "-inf", "nan")):
        return
    c.number(value, what)


def validate_checkpoint(manifest: dict, tensors: Mapping[str, torch.Tensor], settings, where) -> None:
    """A training checkpoint's edges (``kind: checkpoint``), checked before ``--resume``
    uses them: every field of each entry, and tensors consistent with the settings'
    architecture (the ``hidden`` widths, one kappa degree) and finite."""
    c = _Check(where)
    entries = c.list(c.key(manifest, "edges", "the checkpoint"), "the checkpoint's 'edges'")
    hidden = tuple(settings["hidden"])
    degree = int(settings["degree"])
    seen: set = set()
    for n, entry in enumerate(entries):
        c.dict(entry, f"checkpoint edge {n}")
        key = (c.str(c.key(entry, "source", f"checkpoint edge {n}"), "an edge's source"),
               c.str(c.key(entry, "dest", f"checkpoint edge {n}"), "an edge's dest"))
        label = f"checkpoint edge {key[0]}->{key[1]}"
        if key in seen:
            c.fail(f"{label} appears twice")
        seen.add(key)
        names = c.dict(c.key(entry, "tensors", label), f"{label} 'tensors'")
        for w in ("base", "kappa", "norm_count", "norm_mean", "norm_m2"):
            if not isinstance(names.get(w), str) or names[w] not in tensors:
                c.fail(f"{label}: no {w} tensor")
        base, kappa = tensors[names["base"]], tensors[names["kappa"]]
        mean = tensors[names["norm_mean"]]
        if base.dim() != 1 or mean.dim() != 1 or not 1 <= mean.shape[0] <= 4096:
            c.fail(f"{label}: base and normaliser mean must be vectors")
        p, obs_dim = base.shape[0], mean.shape[0]
        sizes = (obs_dim, *hidden)
        fits = []
        for bias in (1, 0):   # the mlp and odd_relu families have biases, the odd family none
            inner = sum(o * i + bias * o for i, o in zip(sizes[:-1], sizes[1:]))
            action_dim, rest = divmod(p - inner, sizes[-1] + bias)
            fits.append(not rest and 1 <= action_dim <= 4096)
        if not any(fits):
            c.fail(f"{label}: base has {p} parameters, which no policy with hidden = "
                   f"{list(hidden)} on {obs_dim} observations has")
        _tensor(c, tensors, names["base"], (p,), f"{label} base")
        _tensor(c, tensors, names["kappa"], (degree + 1, p), f"{label} kappa")
        _tensor(c, tensors, names["norm_count"], (1,), f"{label} normaliser count", nonnegative=True)
        _tensor(c, tensors, names["norm_mean"], (obs_dim,), f"{label} normaliser mean")
        _tensor(c, tensors, names["norm_m2"], (obs_dim,), f"{label} normaliser m2", nonnegative=True)
        del kappa
        r = c.dict(c.key(entry, "result", label), f"{label} 'result'")
        for field in ("kappa_instances", "dropped"):
            for i in c.list(c.key(r, field, label), f"{label} {field}"):
                c.int(i, f"{label} {field}", 0, catalog.MAX_INSTANCE_INDEX)
        for i, v in c.dict(c.key(r, "dropped_success", label), f"{label} dropped_success").items():
            # ASCII digits, few of them: int() refuses '²' and numbers of over 4300 digits
            if not (i.isascii() and i.isdigit() and len(i) <= 7) \
                    or int(i) > catalog.MAX_INSTANCE_INDEX:
                c.fail(f"{label} dropped_success: {_brief(i)} is not an instance")
            c.number(v, f"{label} dropped_success")
        for field in ("base_curve", "kappa_curve"):
            for x in c.list(c.key(r, field, label), f"{label} {field}"):
                _float_or_none(c, x, f"{label} {field}")
        for field in ("base_best", "kappa_best"):
            _float_or_none(c, c.key(r, field, label), f"{label} {field}")
        fallback = r.get("safety_fallback")
        if fallback is not None:
            c.dict(fallback, f"{label} safety_fallback")
    if "in_progress" in manifest:
        _in_progress(c, manifest["in_progress"], tensors, seen)


#: ARS runs one edge makes at most (base, DiRL retrain, two kappa fits per template, refine).
_MAX_RUNS = 64


def _bits_tensor(c: _Check, tensors, name, rows: int, what: str) -> int:
    """An int64 ``(rows, n)`` tensor (float64 bit patterns); its ``n``."""
    if not isinstance(name, str) or name not in tensors:
        c.fail(f"{what}: no tensor {_brief(name)} in the checkpoint")
    t = tensors[name]
    if t.dtype != torch.int64 or t.dim() != 2 or t.shape[0] != rows or not 1 <= t.shape[1] <= 4096:
        c.fail(f"{what}: tensor {name!r} must be int64 of shape [{rows}, n], found "
               f"{str(t.dtype).removeprefix('torch.')} {list(t.shape)}")
    return t.shape[1]


def _numpy_state(c: _Check, raw, what: str) -> None:
    """A numpy generator's state, as ``bit_generator.state`` gives it (that generator's kind)."""
    import numpy as np

    bits = np.random.default_rng(0).bit_generator
    state = c.dict(raw, what)
    if state.get("bit_generator") != type(bits).__name__:
        c.fail(f"{what}: not a {type(bits).__name__} generator state")
    try:
        bits.state = state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:
        c.fail(f"{what} is not a generator state ({_brief(str(exc))})")


def _vector_length(c: _Check, tensors, name, limit: int, missing: str) -> int:
    """The length of the 1-D tensor ``name`` (1 to ``limit`` entries); ``missing`` fails."""
    if not isinstance(name, str) or name not in tensors or tensors[name].dim() != 1 \
            or not 1 <= tensors[name].shape[0] <= limit:
        c.fail(missing)
    return tensors[name].shape[0]


def _normaliser(c: _Check, raw, tensors, what: str) -> None:
    entry = c.dict(raw, what)
    if not isinstance(entry.get("centered"), bool):
        c.fail(f"{what}: 'centered' must be true or false")
    names = c.dict(c.key(entry, "tensors", what), f"{what} 'tensors'")
    mean = names.get("mean")
    dim = _vector_length(c, tensors, mean, 4096, f"{what}: no normaliser mean vector")
    _tensor(c, tensors, names.get("count"), (1,), f"{what} count", nonnegative=True)
    _tensor(c, tensors, mean, (dim,), f"{what} mean")
    _tensor(c, tensors, names.get("m2"), (dim,), f"{what} m2", nonnegative=True)


def _in_progress(c: _Check, raw, tensors, finished) -> None:
    """The checkpoint's edges in progress: per edge, its ARS runs' states (``learn.ars.ARSState``,
    written by ``generator._in_progress_section``), every field checked."""
    entries = c.list(raw, "the checkpoint's 'in_progress'")
    generator_size = torch.Generator().get_state().numel()
    seen: set = set()
    for n, entry in enumerate(entries):
        c.dict(entry, f"checkpoint edge in progress {n}")
        where = f"checkpoint edge in progress {n}"
        key = (c.str(c.key(entry, "source", where), "an edge's source"),
               c.str(c.key(entry, "dest", where), "an edge's dest"))
        label = f"checkpoint edge {key[0]}->{key[1]} (in progress)"
        if key in seen or key in finished:
            c.fail(f"{label} appears twice")
        seen.add(key)
        runs = c.list(c.key(entry, "runs", label), f"{label} 'runs'")
        if not 1 <= len(runs) <= _MAX_RUNS:
            c.fail(f"{label} must hold 1 to {_MAX_RUNS} ARS runs, found {len(runs)}")
        for k, run in enumerate(runs):
            what = f"{label} ARS run {k + 1}"
            c.dict(run, what)
            key_text = c.str(c.key(run, "key", what), f"{what} key")
            if not re.fullmatch(r"[0-9a-f]{32}", key_text):
                c.fail(f"{what}: key {_brief(key_text)} is not a run fingerprint")
            iteration = c.int(c.key(run, "iteration", what), f"{what} iteration", 0,
                              catalog.LEARN_SETTINGS["iterations"].maximum)
            done = c.key(run, "done", what)
            if not isinstance(done, bool):
                c.fail(f"{what}: 'done' must be true or false")
            if not done and k != len(runs) - 1:
                c.fail(f"{what} is not done, but a later run follows it")
            if c.key(run, "stopped", what) not in (None, "target", "plateau"):
                c.fail(f"{what}: 'stopped' must be null, \"target\" or \"plateau\"")
            if not c.number(c.key(run, "lr", what), f"{what} lr") > 0:
                c.fail(f"{what}: lr must be positive")
            _float_or_none(c, c.key(run, "best_reward", what), f"{what} best_reward")
            if run["best_reward"] is None:
                c.fail(f"{what}: best_reward must be a number")
            c.int(c.key(run, "best_iteration", what), f"{what} best_iteration", -1,
                  max(iteration - 1, -1))
            c.int(c.key(run, "since_improvement", what), f"{what} since_improvement", 0)
            c.int(c.key(run, "evaluations", what), f"{what} evaluations", 0)
            names = c.dict(c.key(run, "tensors", what), f"{what} 'tensors'")
            theta = names.get("theta")
            size = _vector_length(c, tensors, theta, 100_000_000, f"{what}: no parameter vector")
            _tensor(c, tensors, theta, (size,), f"{what} theta")
            _tensor(c, tensors, names.get("best_params"), (size,), f"{what} best_params")
            gen = names.get("generator")
            if not isinstance(gen, str) or gen not in tensors or tensors[gen].dtype != torch.uint8 \
                    or tuple(tensors[gen].shape) != (generator_size,):
                c.fail(f"{what}: no torch generator state (uint8, {generator_size} bytes)")
            try:
                torch.Generator().set_state(tensors[gen])
            except (RuntimeError, ValueError, TypeError) as exc:
                c.fail(f"{what}: its torch generator state is refused ({_brief(str(exc))})")
            if _bits_tensor(c, tensors, names.get("history"), iteration, f"{what} history") != 6:
                c.fail(f"{what}: its history must have 6 columns")
            if names.get("instance_rewards") is not None:
                _bits_tensor(c, tensors, names["instance_rewards"], iteration,
                             f"{what} instance_rewards")
            objective = c.key(run, "objective", what)
            if objective is None:
                continue
            c.dict(objective, f"{what} objective")
            _numpy_state(c, c.key(objective, "rng", what), f"{what} objective rng")
            for field in ("norm", "best_norm"):
                if field in objective:
                    _normaliser(c, objective[field], tensors, f"{what} objective {field}")
            if ("norm" in objective) != ("best_norm" in objective) or \
                    ("norm" in objective) != ("best_reward" in objective):
                c.fail(f"{what} objective: norm, best_norm and best_reward go together")
            if "best_reward" in objective:
                _float_or_none(c, objective["best_reward"], f"{what} objective best_reward")
                if objective["best_reward"] is None or not isinstance(objective.get("seen"), bool):
                    c.fail(f"{what} objective: best_reward must be a number and seen true or false")
