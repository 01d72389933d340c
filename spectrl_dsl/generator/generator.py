"""The policy generator: instance index -> path (by the guards) -> path policy.

    gen = load_generator("build/choice.genrl")       # needs only the artifact
    policy = gen.policy(7)                          # instance 7's own path policy
    policy.path                                     # ('v0', 'v2', 'v3')
    actions = policy(obs, edge=0)                   # one edge policy on a batch
    states = policy.rollout(100, seed=1)            # (100, T + 1, state_dim)
    policy.success_probability(1000, seed=1)        # judged by the path monitor
    gen.controller(7), gen.make_env(7)              # step by step: generator/controller.py,
                                                    # generator/instance_env.py (docs/api.md)

Instance ``i``'s policy on edge ``e`` has parameters ``Omega_e^i([pi_0^e])``:
the kappa template unrolled ``i`` times from the edge's base parameters, with
the edge's frozen observation normalisation. The path policy runs the first
edge's policy until the next vertex's region holds, then the next edge's, and
after the last edge keeps the last policy running; a rollout succeeds iff the
path monitor (``envs.monitor.monitor_path``) accepts it: every edge's target
reached in turn, its safety held until then, the final vertex's safety to the
horizon.

:func:`save_training` writes a :class:`~spectrl_dsl.learn.training.Training` as
an artifact; :func:`train_to_artifact` trains with any method of
``learn.methods.REGISTRY``, checkpointing on Ctrl-C where the method keeps checkpoints.
What an evaluation yields (:class:`Evaluation`, :class:`UnrollDiverged`) is
``generator/evaluation.py``'s, which the batched path (``generator/batched.py``) shares.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from spectrl_dsl import interrupts
from spectrl_dsl.catalog import MAX_INSTANCE_INDEX
from spectrl_dsl.diagnostics import SpecError
from spectrl_dsl.envs import make_env
from spectrl_dsl.envs.base import EnvError
from spectrl_dsl.envs.reach import out_of_reach
from spectrl_dsl.generator import batched
from spectrl_dsl.generator.artifact import (ArtifactError, read_artifact, sha256_text,
                                            write_artifact)
from spectrl_dsl.generator.controller import PathController
from spectrl_dsl.generator.evaluation import (Evaluation, UnrollDiverged,  # noqa: F401
                                              check_instance_index, eval_seed, path_successes)
from spectrl_dsl.generator.instance_env import InstanceEnv
from spectrl_dsl.generator.unroll import IncrementalUnroll
from spectrl_dsl.generator.validate import validate_checkpoint, validate_generator
from spectrl_dsl.ir.instantiate import instantiate
from spectrl_dsl.ir.serialize import dump_json
from spectrl_dsl.learn import genrl, methods
from spectrl_dsl.learn.ars import ARSState, IterationRecord
from spectrl_dsl.learn.features import instance_features
from spectrl_dsl.learn.guards import Guard, route
from spectrl_dsl.learn.kappa import KappaTemplate
from spectrl_dsl.learn.observation import (INDEX_PARAM, IndexedEnv, ObservationLayout,
                                           ObservedEnv, edge_features)
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape
from spectrl_dsl.learn.rollout import _policy_actions, rollout_path, torch_threads
from spectrl_dsl.learn.settings import effective_settings
from spectrl_dsl.learn.training import EdgeResult, TrainingInterrupted, derive_seed, edge_id

__all__ = [
    "PolicyGenerator",
    "InstancePolicy",
    "Evaluation",
    "load_generator",
    "save_training",
    "training_manifest",
    "checkpoint_path",
    "write_checkpoint",
    "read_checkpoint",
    "read_checkpoint_state",
    "train_to_artifact",
    "evaluate_instances",
    "UnrollDiverged",
]


def _tensor_name(key: tuple[str, str], what: str) -> str:
    return f"edge.{key[0]}.{key[1]}.{what}"


def _spec_name(filename: str | None) -> str:
    """The spec's file name without its directory: an artifact's bytes do not depend on
    the working directory or on how the spec's path was typed (issue 11)."""
    return Path(filename).name if filename else "<input>"


def _spec_section(source: str, filename: str | None) -> dict:
    return {"source": source, "sha256": sha256_text(source), "filename": _spec_name(filename)}


def _ir_json(ir) -> dict:
    data = json.loads(dump_json(ir))
    if "filename" in data:
        data["filename"] = _spec_name(data["filename"])
    return data


def _settings_json(settings: Mapping[str, object]) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in sorted(settings.items())}


# --------------------------------------------------------------------------- writing


def _edges_section(training) -> tuple[list, dict]:
    entries, tensors = [], {}
    for key in sorted(training.edges, key=lambda k: (training.table.rank(k[0]), training.table.rank(k[1]))):
        result = training.edges[key]
        names = {w: _tensor_name(key, w) for w in ("base", "kappa", "norm_count", "norm_mean", "norm_m2")}
        state = result.norm.state_dict()
        tensors[names["base"]] = result.base.to(torch.float32)
        tensors[names["kappa"]] = result.kappa.to(torch.float32)
        tensors[names["norm_count"]] = state["count"].reshape(1)
        tensors[names["norm_mean"]] = state["mean"]
        tensors[names["norm_m2"]] = state["m2"]
        entry = {
            "id": edge_id(key), "source": key[0], "dest": key[1],
            "architecture": training.shape.to_dict(),
            "kappa": {"degree": training.template.degree, "template": training.template.name,
                      "coefficients": training.template.n_coefficients,
                      "structure": result.template},
            "normalizer": {"count": float(state["count"]),
                           "kind": ("per-dimension running mean/std" if result.norm.centered
                                    else "per-dimension running root mean square (not centred)"),
                           "centered": result.norm.centered},
            "tensors": names,
            "seed": derive_seed(training.seed, f"base:{edge_id(key)}"),
            "training": result.metrics(),
            "success": {str(i): round(p, 6) for i, p in sorted(training.edge_success[key].items())},
            "mean_steps": {str(i): round(s, 6) for i, s in sorted(training.edge_steps[key].items())},
        }
        if result.observation is not None:
            entry["observation"] = dict(result.observation)
        entries.append(entry)
    return entries, tensors


def training_manifest(training, source: str, filename: str) -> tuple[dict, dict]:
    """The manifest sections and tensors of a trained policy generator."""
    edges, tensors = _edges_section(training)
    table = training.table
    instances = {}
    for i in training.train_instances:
        dropped = [e["id"] for e in edges if i in e["training"]["dropped"]]
        instances[str(i)] = {
            "best_path": list(training.paths[i]) if training.paths[i] else None,
            "path_success_estimate": round(table.success(i), 6),
            "dropped_on": dropped,
            "unreachable": sorted(u for u, miss in training.unreachable.items() if i in miss),
        }
    manifest = {
        "spec": _spec_section(source, filename),
        "ir": _ir_json(training.ir),
        "hyperparameters": _settings_json(training.settings),
        "seeds": {"seed": training.seed,
                  "edges": {e["id"]: e["seed"] for e in edges},
                  "init": {str(i): derive_seed(training.seed, f"init:{i}") for i in training.train_instances}},
        "edges": edges,
        "guards": {"features": training.feature_mode, "feature_names": list(training.feature_names),
                   "vertices": {u: g.to_dict() for u, g in sorted(training.guards.items())}},
        "metrics": {"train_instances": list(training.train_instances), "instances": instances},
    }
    if getattr(training, "method", "genrl") != "genrl":
        manifest["method"] = training.method
    if getattr(training, "layout", None) is not None:
        manifest["observation"] = training.layout.to_dict()
    if getattr(training, "policy_input", None) is not None:
        manifest["policy_input"] = dict(training.policy_input)
    return manifest, tensors


def save_training(training, path: os.PathLike | str, source: str, filename: str) -> Path:
    manifest, tensors = training_manifest(training, source, filename)
    return write_artifact(path, manifest, tensors)


# --------------------------------------------------------------------------- checkpoints


def checkpoint_path(artifact: os.PathLike | str) -> Path:
    artifact = Path(artifact)
    return artifact.with_name(artifact.name + ".ckpt")


def write_checkpoint(path: os.PathLike | str, ir, settings: Mapping[str, object], completed,
                     source: str, filename: str, partial=None) -> Path:
    """The finished edges of an interrupted run, in the artifact format (``kind: checkpoint``),
    and, in its section ``in_progress``, the ARS runs of each edge in progress
    (``partial``: ``key -> [learn.ars.ARSState]``, :func:`_in_progress_section`). Should those
    not encode (a value no artifact holds), the checkpoint keeps the finished edges."""
    entries, tensors = [], {}
    for key in sorted(completed):
        result = completed[key]
        names = {w: _tensor_name(key, w) for w in ("base", "kappa", "norm_count", "norm_mean", "norm_m2")}
        state = result.norm.state_dict()
        tensors.update({names["base"]: result.base, names["kappa"]: result.kappa,
                        names["norm_count"]: state["count"].reshape(1),
                        names["norm_mean"]: state["mean"], names["norm_m2"]: state["m2"]})
        entries.append({"id": edge_id(key), "source": key[0], "dest": key[1], "tensors": names,
                        "result": {"kappa_instances": list(result.kappa_instances),
                                   "dropped": list(result.dropped),
                                   "dropped_success": {str(i): v for i, v in result.dropped_success.items()},
                                   "base_curve": [_json_float(x) for x in result.base_curve],
                                   "kappa_curve": [_json_float(x) for x in result.kappa_curve],
                                   "base_best": _json_float(result.base_best),
                                   "kappa_best": _json_float(result.kappa_best),
                                   "safety_fallback": (dict(result.safety_fallback)
                                                       if result.safety_fallback else None),
                                   "template": result.template,
                                   "template_fallback": (dict(result.template_fallback)
                                                         if result.template_fallback else None),
                                   "observation": (dict(result.observation)
                                                   if result.observation is not None else None),
                                   "fit": result.fit, "kappa_noise": result.kappa_noise,
                                   "centered": result.norm.centered}})
    manifest = {"kind": "checkpoint",
                "spec": _spec_section(source, filename),
                "ir": _ir_json(ir), "hyperparameters": _settings_json(settings),
                "seeds": {"seed": int(settings["seed"])}, "edges": entries, "guards": {},
                "metrics": {}}
    partial = {key: runs for key, runs in (partial or {}).items() if runs and key not in completed}
    if partial:
        progress, progress_tensors = _in_progress_section(partial)
        try:
            return write_artifact(path, dict(manifest, in_progress=progress),
                                  dict(tensors, **progress_tensors))
        except ArtifactError:
            pass
    return write_artifact(path, manifest, tensors)


#: The columns of an in-progress ARS run's ``history`` tensor (``learn.ars.IterationRecord``).
_HISTORY = ("reward", "best_reward", "lr", "max_candidate", "sigma_r", "nonfinite")


def _bits(values) -> torch.Tensor:
    """float64 values as their int64 bit patterns: exact, infinities and NaN included (an
    artifact's float tensors must be finite)."""
    return torch.as_tensor(values, dtype=torch.float64).contiguous().view(torch.int64)


def _unbits(t: torch.Tensor) -> torch.Tensor:
    return t.contiguous().view(torch.float64)


def _in_progress_section(partial) -> tuple[list, dict]:
    """The checkpoint's ``in_progress`` entries and tensors: per edge, each ARS run's
    ``learn.ars.ARSState`` (its loop's numbers in JSON, its vectors, the torch generator's
    state and the history as tensors; the objective's numpy generator state in JSON, its
    normalisers as tensors)."""
    entries, tensors = [], {}
    for key in sorted(partial):
        runs = []
        for n, st in enumerate(partial[key]):
            history = list(st.history[:st.iteration])
            prefix = f"progress.{key[0]}.{key[1]}.{n}"
            names = {w: f"{prefix}.{w}" for w in ("theta", "best_params", "generator", "history")}
            tensors[names["theta"]] = st.theta
            tensors[names["best_params"]] = st.best_params
            tensors[names["generator"]] = st.generator
            tensors[names["history"]] = _bits([[getattr(r, f) for f in _HISTORY] for r in history]
                                              ).reshape(len(history), len(_HISTORY))
            widths = {len(r.instance_rewards) for r in history if r.instance_rewards is not None}
            if history and all(r.instance_rewards is not None for r in history) \
                    and len(widths) == 1 and widths != {0}:
                names["instance_rewards"] = f"{prefix}.instance_rewards"
                tensors[names["instance_rewards"]] = _bits([list(r.instance_rewards)
                                                            for r in history])
            run = {"key": st.key, "iteration": int(st.iteration), "done": bool(st.done),
                   "stopped": st.stopped, "lr": float(st.lr),
                   "best_reward": _json_float(st.best_reward),
                   "best_iteration": int(st.best_iteration),
                   "since_improvement": int(st.since_improvement),
                   "evaluations": int(st.evaluations), "tensors": names, "objective": None}
            if st.objective is not None:
                objective = dict(st.objective)
                run["objective"] = out = {"rng": objective["rng"]}
                for field in ("norm", "best_norm"):
                    if field in objective:
                        norm = objective[field]
                        state = norm.state_dict()
                        where = {w: f"{prefix}.{field}.{w}" for w in ("count", "mean", "m2")}
                        tensors[where["count"]] = state["count"].reshape(1)
                        tensors[where["mean"]] = state["mean"]
                        tensors[where["m2"]] = state["m2"]
                        out[field] = {"tensors": where, "centered": bool(norm.centered)}
                if "best_reward" in objective:
                    out["best_reward"] = _json_float(objective["best_reward"])
                    out["seen"] = bool(objective["seen"])
            runs.append(run)
        entries.append({"id": edge_id(key), "source": key[0], "dest": key[1], "runs": runs})
    return entries, tensors


def _json_float(x):
    if x is None:
        return None
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")):
        return repr(x)  # exact, and JSON-safe
    return x


def _from_json_float(x):
    return None if x is None else float(x)


def read_checkpoint(path: os.PathLike | str, source: str, settings: Mapping[str, object]):
    """The finished edges of a checkpoint that matches ``source`` and ``settings``."""
    return read_checkpoint_state(path, source, settings)[0]


def read_checkpoint_state(path: os.PathLike | str, source: str, settings: Mapping[str, object]):
    """``(finished edges, edges in progress)`` of a checkpoint that matches ``source`` and
    ``settings``: ``{key: EdgeResult}`` and ``{key: [learn.ars.ARSState]}``."""
    manifest, tensors = read_artifact(path)
    if manifest.get("kind") != "checkpoint":
        raise ArtifactError(path, "not a training checkpoint")
    if not isinstance(manifest.get("spec"), dict) or manifest["spec"].get("sha256") != sha256_text(source):
        raise ArtifactError(path, "the checkpoint was made from another version of the spec; "
                                  "train again without --resume")
    if manifest.get("hyperparameters") != _settings_json(settings):
        raise ArtifactError(path, "the checkpoint was made with other settings or seed; "
                                  "train again without --resume")
    validate_checkpoint(manifest, tensors, settings, path)
    completed = {}
    for entry in manifest["edges"]:
        key = (entry["source"], entry["dest"])
        names, r = entry["tensors"], entry["result"]
        norm = ObsNormalizer.from_state_dict({"count": tensors[names["norm_count"]][0],
                                              "mean": tensors[names["norm_mean"]],
                                              "m2": tensors[names["norm_m2"]]},
                                             centered=bool(r.get("centered", True)))
        completed[key] = EdgeResult(
            key=key, base=tensors[names["base"]], kappa=tensors[names["kappa"]], norm=norm,
            kappa_instances=tuple(r["kappa_instances"]), dropped=tuple(r["dropped"]),
            base_curve=tuple(_from_json_float(x) for x in r["base_curve"]),
            kappa_curve=tuple(_from_json_float(x) for x in r["kappa_curve"]),
            base_best=_from_json_float(r["base_best"]), kappa_best=_from_json_float(r["kappa_best"]),
            dropped_success={int(i): v for i, v in r["dropped_success"].items()},
            safety_fallback=r.get("safety_fallback"), template=str(r.get("template", "full")),
            template_fallback=r.get("template_fallback"), observation=r.get("observation"),
            fit=str(r.get("fit", "base")), kappa_noise=r.get("kappa_noise"))
    return completed, _read_in_progress(manifest, tensors)


def _read_norm(entry: dict, tensors) -> ObsNormalizer:
    names = entry["tensors"]
    return ObsNormalizer.from_state_dict({"count": tensors[names["count"]][0],
                                          "mean": tensors[names["mean"]],
                                          "m2": tensors[names["m2"]]},
                                         centered=bool(entry["centered"]))


def _read_in_progress(manifest: dict, tensors) -> dict:
    """The checkpoint's edges in progress (validated: ``validate_checkpoint``)."""
    partial = {}
    for entry in manifest.get("in_progress", ()):
        runs = []
        for run in entry["runs"]:
            names = run["tensors"]
            history = _unbits(tensors[names["history"]]).tolist()
            inst = (_unbits(tensors[names["instance_rewards"]]).tolist()
                    if names.get("instance_rewards") else None)
            records = tuple(IterationRecord(
                iteration=k, reward=row[0], best_reward=row[1], lr=row[2], max_candidate=row[3],
                sigma_r=row[4], nonfinite=int(row[5]),
                instance_rewards=None if inst is None else tuple(inst[k]))
                for k, row in enumerate(history))
            objective = None
            if run["objective"] is not None:
                raw = run["objective"]
                objective = {"rng": raw["rng"]}
                for field in ("norm", "best_norm"):
                    if field in raw:
                        objective[field] = _read_norm(raw[field], tensors)
                if "best_reward" in raw:
                    objective["best_reward"] = _from_json_float(raw["best_reward"])
                    objective["seen"] = bool(raw["seen"])
            runs.append(ARSState(
                key=run["key"], iteration=run["iteration"], theta=tensors[names["theta"]],
                lr=float(run["lr"]), best_params=tensors[names["best_params"]],
                best_reward=_from_json_float(run["best_reward"]),
                best_iteration=run["best_iteration"], since_improvement=run["since_improvement"],
                history=records, evaluations=run["evaluations"],
                generator=tensors[names["generator"]], objective=objective,
                stopped=run["stopped"], done=run["done"]))
        partial[(entry["source"], entry["dest"])] = runs
    return partial


def train_to_artifact(ir, path: os.PathLike | str, overrides: Mapping[str, object] | None = None,
                      seed: int | None = None, progress=None, resume: bool = False,
                      method: str = "genrl", workers: int | None = None):
    """Train with ``method`` (a name of ``learn.methods.REGISTRY``: ``genrl``, the paper's,
    ``genrl-ir``, ``base1``...) and write the artifact; on Ctrl-C (or SIGTERM, under
    ``interrupts.install``) write a checkpoint next to it, for a method that keeps them
    (``TrainingInterrupted.checkpoint``: its path, or None), and re-raise.

    ``resume``: continue from the checkpoint (its finished edges are not trained
    again; ``ValueError`` for a method without checkpoints); ``workers``: see
    ``learn.genrl.train`` (the same artifact for any number). Returns
    ``(training, artifact path)``; the checkpoint is removed once the artifact is written.
    """
    spec = methods.get(method)
    if resume and not spec.checkpoints:
        raise ValueError(methods.resume_problem(method))
    source = ir.source or ""
    filename = ir.filename
    settings = effective_settings(ir, overrides, seed)
    settings.update(spec.fixed_settings)
    ckpt = checkpoint_path(path)
    completed = None
    if resume:
        if not ckpt.exists():
            raise ArtifactError(ckpt, "no checkpoint to resume from (it is written when training "
                                      "is interrupted with Ctrl-C)")
        completed, partial = read_checkpoint_state(ckpt, source, settings)
    else:
        partial = None
    try:
        training = genrl.train(ir, settings, progress=progress, completed=completed,
                               method=method, workers=workers, partial=partial)
    except TrainingInterrupted as stop:
        stop.checkpoint = None
        if spec.checkpoints:
            # a second Ctrl-C / SIGTERM waits until the checkpoint is on disk
            with interrupts.deferred():
                write_checkpoint(ckpt, ir, settings, stop.completed, source, filename,
                                 partial=getattr(stop, "partial", None))
            stop.checkpoint = ckpt
        raise
    written = save_training(training, path, source, filename)
    if spec.checkpoints and ckpt.exists():
        ckpt.unlink()
    return training, written


# --------------------------------------------------------------------------- loading


@dataclass(frozen=True)
class EdgeModel:
    key: tuple[str, str]
    base: torch.Tensor
    kappa: torch.Tensor
    mean: torch.Tensor
    std: torch.Tensor
    clip: float = float("inf")   # genrl-ir: the goal vector's clip length


class PolicyGenerator:
    """A trained policy generator, loaded from its artifact (no .spec file, no training).

    ``path(i)``: the path the guards choose for instance ``i``; ``policy(i)``: its edge
    policies (batched rollouts, ``spectrl eval``'s ``evaluate(i)``); ``controller(i)`` and
    ``make_env(i)``: the whole path step by step in a gymnasium env of instance ``i``
    (docs/api.md). ``ir``, ``settings``, ``guards``, ``method``, ``train_instances``.
    """

    def __init__(self, manifest: dict, tensors: Mapping[str, torch.Tensor], path: Path | None = None):
        where = path or "<artifact>"
        if manifest.get("kind") == "checkpoint":
            raise ArtifactError(where, "this is a training checkpoint, not a policy generator; "
                                       "finish training with --resume")
        # Every field and tensor is checked here, so a bad file fails now, not at eval.
        ir = validate_generator(manifest, tensors, where)
        try:
            self.manifest = manifest
            self.artifact_path = path
            self.ir = ir
            self.settings = dict(manifest["hyperparameters"])
            self.feature_mode = manifest["guards"]["features"]
            self.guards = {u: Guard.from_dict(g) for u, g in manifest["guards"]["vertices"].items()}
            self.edges: dict[tuple[str, str], EdgeModel] = {}
            self._unrollers: dict = {}  # edge -> IncrementalUnroll (edge_params)
            shape = None
            for entry in manifest["edges"]:
                shape = PolicyShape.from_dict(entry["architecture"])
                names = entry["tensors"]
                centered = bool(entry.get("normalizer", {}).get("centered", True))
                norm = ObsNormalizer.from_state_dict({"count": tensors[names["norm_count"]][0],
                                                      "mean": tensors[names["norm_mean"]],
                                                      "m2": tensors[names["norm_m2"]]},
                                                     centered=centered)
                mean, std = norm.frozen()
                key = (entry["source"], entry["dest"])
                clip = (entry.get("observation") or {}).get("clip")
                self.edges[key] = EdgeModel(key, tensors[names["base"]], tensors[names["kappa"]],
                                            mean, std, float("inf") if clip is None else float(clip))
                degree = int(entry["kappa"]["degree"])
            if shape is None:
                raise ValueError("no edges")
            self.shape = shape
            self.template = KappaTemplate(degree, shape.num_params)
            inst0 = self.instance(0)
            self.env = make_env(self.ir.env.name, inst0.params, self.ir.env.gym_id)
            # Optional (absent in GenRL artifacts): the method that trained the
            # edges, and extra policy inputs (Base3 reads the instance index).
            self.method = str(manifest.get("method", "genrl"))
            index_input = (manifest.get("policy_input") or {}).get("instance_index")
            self.index_scale = None if index_input is None else float(index_input["scale"])
            if self.index_scale is not None and not self.index_scale > 0:
                raise ValueError(f"policy_input.instance_index.scale must be positive, "
                                 f"got {self.index_scale}")
            extra = 0 if self.index_scale is None else 1
            layout = manifest.get("observation")
            self.layout = None
            if layout is not None:
                self.layout = ObservationLayout.from_dict(layout)
                self.env = ObservedEnv(self.env, self.layout)
            if shape.obs_dim != self.env.obs_dim + extra:
                raise ValueError(f"the edge policies read {shape.obs_dim} inputs, the environment "
                                 f"observes {self.env.obs_dim}"
                                 + (" plus the instance index" if extra else ""))
        except ArtifactError:
            raise
        except (KeyError, TypeError, ValueError, ArithmeticError, RecursionError, SpecError) as exc:
            raise ArtifactError(where, f"the manifest is not a complete policy generator ({exc})") from None
        self.train_instances = tuple(manifest["metrics"]["train_instances"])

    def __repr__(self) -> str:
        where = f", artifact={str(self.artifact_path)!r}" if self.artifact_path else ""
        return (f"PolicyGenerator({self.ir.name!r}, method={self.method!r}, "
                f"env={self.ir.env.name}, edges={len(self.edges)}, "
                f"train={list(self.train_instances)}{where})")

    # -- the whole path of one instance, for reinforcement-learning users (api.md)

    def controller(self, i: int):
        """Instance ``i``'s whole path policy as a stateful controller
        (:class:`~spectrl_dsl.generator.controller.PathController`: ``reset``/``act``,
        stable-baselines3's ``predict``), switching edges as the evaluation does."""
        return PathController(self, i)

    def make_env(self, i: int, horizon: int | None = None, stop_at_final: bool = False,
                 reward: str = "sparse"):
        """Instance ``i`` as a ``gymnasium.Env``
        (:class:`~spectrl_dsl.generator.instance_env.InstanceEnv`): its initial
        distribution and parameters, reward and termination from the spec, truncated
        at ``horizon`` steps (default: the ``test_horizon`` learn setting). ``reward``:
        ``"sparse"`` (1.0 on success) or ``"robustness"`` (dense, from the current edge's
        target and safety robustness; ``instance_env``'s module doc); another name is a
        ``ValueError``."""
        return InstanceEnv(self.ir, i, int(horizon or self.settings["test_horizon"]),
                           stop_at_final=stop_at_final, reward=reward)

    # -- instances and paths

    def instance(self, i: int):
        """Instance ``i`` of the task (``ir.instantiate``): its regions, parameters, init."""
        return instantiate(self.ir, check_instance_index(i))

    def features(self, i: int) -> tuple[float, ...]:
        """What the guards read for instance ``i``: its index, or its environment inputs."""
        return instance_features(self.ir, self.instance(i), self.feature_mode)

    def path(self, i: int) -> tuple[str, ...]:
        """The path the guards choose for instance ``i``."""
        outs = {u: [e.key for e in self.ir.out_edges(u)] for u in (v.id for v in self.ir.vertices)}
        order = {v: k for k, v in enumerate(self.ir.topological_order())}
        outs = {u: sorted(es, key=lambda e: order[e[1]]) for u, es in outs.items()}
        return route(self.guards, outs, self.ir.initial, self.ir.finals, self.features(i))

    def edge_params(self, key: tuple[str, str], i: int) -> torch.Tensor:
        """``Omega_e^i([pi_0^e])``, equal to ``template.unroll``'s; unrolled on from the
        last instance asked for, so increasing indices cost O(1) steps each."""
        if key not in self._unrollers:
            model = self.edges[key]
            self._unrollers[key] = IncrementalUnroll(self.template, model.base, model.kappa)
        params, diverged = self._unrollers[key].at(check_instance_index(i))
        if diverged:
            raise UnrollDiverged(self.artifact_path or "<artifact>",
                                 f"the kappa unroll of edge {key[0]}->{key[1]} diverges at instance {i}")
        return params

    def policy_env(self):
        """The environment the edge policies observe: ``self.env``, or for an
        artifact with an instance-index input (Base3) the env that appends it."""
        if self.index_scale is None:
            return self.env
        return IndexedEnv(self.env)

    def policy_params(self, i: int, key: tuple[str, str] | None = None) -> dict:
        """Instance ``i``'s environment parameters as its policies see them (with
        the normalised index ``i / scale`` when the policies read it, and for a
        ``genrl-ir`` generator edge ``key``'s numbers of instance ``i``: its goal,
        the boxes it avoids)."""
        instance = self.instance(i)
        params = dict(instance.params)
        if self.layout is not None and key is not None:
            params.update(edge_features(self.layout, instance.edge(*key), self.edges[key].clip))
        if self.index_scale is not None:
            params[INDEX_PARAM] = int(i) / self.index_scale
        return params

    def policy(self, i: int) -> "InstancePolicy":
        """Instance ``i``'s path policy (its path chosen by the guards)."""
        path = self.path(i)
        keys = list(zip(path[:-1], path[1:]))
        return InstancePolicy(self, int(i), path, keys)

    def evaluate(self, i: int, rollouts: int | None = None, seed: int | None = None,
                 horizon: int | None = None, threshold: float | None = None,
                 bound: bool = True) -> Evaluation:
        """Instance ``i``'s success probability over ``rollouts`` batched path rollouts
        (``spectrl eval``'s number; passed iff above ``threshold``).  ``bound``: an
        instance whose targets no start state can reach within the horizon is decided
        without rollouts (``envs/reach.py``; the same result)."""
        rollouts = int(rollouts or self.settings["rollouts"])
        threshold = float(self.settings["threshold"] if threshold is None else threshold)
        train = int(i) in self.train_instances
        try:
            path = self.path(i)
            policy = self.policy(i)
        except SpecError as err:
            message = err.diagnostics[0].message if getattr(err, "diagnostics", None) else str(err)
            return Evaluation(int(i), (), 0.0, 0, False, train, error=message)
        except UnrollDiverged:
            # The generator has no policy for this instance: it fails (success 0), and
            # an open range goes on counting consecutive failures.
            return Evaluation(int(i), path, 0.0, rollouts, False, train)
        try:
            states = policy.rollout(rollouts, seed=seed, horizon=horizon, bound=bound)
        except EnvError as err:   # the environment refuses this instance's parameters
            return Evaluation(int(i), policy.path, 0.0, 0, False, train,
                              error=f"instance {int(i)}: {err}")
        if states is None:
            return Evaluation(int(i), policy.path, 0.0, rollouts, False, train, out_of_reach=True)
        p = float(policy.successes(states).mean())
        return Evaluation(int(i), policy.path, p, rollouts, p > threshold, train)


#: (its old name; ``generator/evaluation.py``)
_eval_seed = eval_seed


class InstancePolicy:
    """Instance ``index``'s own path policy: ``path``, one edge policy per edge."""

    def __init__(self, generator: PolicyGenerator, index: int, path: tuple[str, ...],
                 keys: Sequence[tuple[str, str]]):
        self.generator = generator
        self.index = index
        self.path = path
        self.edges = tuple(keys)
        self.params = torch.stack([generator.edge_params(k, index) for k in self.edges])
        self.mean = torch.stack([generator.edges[k].mean for k in self.edges]).numpy()
        self.std = torch.stack([generator.edges[k].std for k in self.edges]).numpy()
        self.instance = generator.instance(index)
        self._env = generator.policy_env()
        # per edge, what its policy reads beside the state (made once: the instance never
        # changes, and the same mapping lets the observation keep its constants, such as
        # the detour graph, from one step to the next)
        self._params = {k: generator.policy_params(index, k) for k in self.edges}

    def __repr__(self) -> str:
        return f"InstancePolicy(instance={self.index}, path={'->'.join(self.path)})"

    def observe(self, states, edge: int = 0) -> np.ndarray:
        """What the path's ``edge``-th policy reads in environment ``states (B, state_dim)``
        (for a ``genrl-ir`` generator: built from the state and this instance's predicates)."""
        x = np.atleast_2d(np.asarray(states, dtype=np.float64))
        return self._env.observe(x, self._params[self.edges[edge]])

    def act(self, states, edge: int = 0) -> np.ndarray:
        """The environment's own actions ``(B, action_dim)`` of the path's ``edge``-th
        policy in ``states (B, state_dim)``: :meth:`observe`, the policy, and (for a
        ``genrl-ir`` policy in the goal frame) its displacement turned into the
        environment's action."""
        x = np.atleast_2d(np.asarray(states, dtype=np.float64))
        actions = self(self.observe(x, edge=edge), edge=edge)
        if getattr(self._env, "transforms_actions", False):
            actions = self._env.native_actions(x, actions, self._params[self.edges[edge]])
        return actions

    def __call__(self, obs, edge: int = 0) -> np.ndarray:
        """Actions ``(B, action_dim)`` of the path's ``edge``-th policy on what it reads,
        ``(B, obs_dim)`` (:meth:`observe` builds that from states)."""
        x = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if self.generator.index_scale is not None and x.shape[-1] == self.generator.env.obs_dim:
            x = np.concatenate([x, np.full(x.shape[:-1] + (1,), self.index / self.generator.index_scale)],
                               axis=-1)
        act = _policy_actions(self.generator.shape, self.params[edge:edge + 1], x[None],
                              self.mean[edge:edge + 1], self.std[edge:edge + 1])
        return act[0]

    def rollout(self, n: int, seed: int | None = None, horizon: int | None = None,
                bound: bool = False) -> np.ndarray | None:
        """``n`` rollouts of the path policy from the instance's initial distribution:
        states ``(n, horizon + 1, state_dim)``; ``bound``: None instead where no start
        state can reach a target of the path within the horizon (``envs/reach.py``).

        The random stream (``_eval_seed(seed, index)``): the start states, then every
        step's noise in one call (``env.step_noise``), so ``batched.evaluate_batch`` can
        roll many instances out together with the same numbers."""
        horizon = int(horizon or self.generator.settings["test_horizon"])
        rng = np.random.default_rng(eval_seed(seed, self.index))
        env, inst = self.generator.env, self.instance
        starts = env.reset(rng, inst.init, n=int(n), params=inst.params)
        targets = [inst.edge(*k).target for k in self.edges]
        if bound and out_of_reach(env, starts, targets, inst.params, horizon):
            return None
        noise = env.step_noise(rng, int(n), horizon, inst.params) \
            if hasattr(env, "step_noise") else None
        per_edge = None
        if self.generator.layout is not None:
            per_edge = [self.generator.policy_params(self.index, k) for k in self.edges]
        with torch_threads():
            return rollout_path(self.generator.policy_env(), self.generator.shape, self.params,
                                targets, starts, self.generator.policy_params(self.index), horizon,
                                rng, self.mean, self.std, edge_params=per_edge,
                                noise=noise).states

    def successes(self, states: np.ndarray) -> np.ndarray:
        """Which rollouts satisfy the path (the path monitor)."""
        return path_successes(self.generator.env, self.instance, self.edges, self.path[-1],
                              states)

    def success_probability(self, rollouts: int | None = None, seed: int | None = None,
                            horizon: int | None = None) -> float:
        """The fraction of ``rollouts`` path rollouts the path monitor accepts."""
        rollouts = int(rollouts or self.generator.settings["rollouts"])
        return float(self.successes(self.rollout(rollouts, seed, horizon)).mean())


def load_generator(path: os.PathLike | str) -> PolicyGenerator:
    """The policy generator stored in an artifact (verified; see ``read_artifact``)."""
    manifest, tensors = read_artifact(path)
    return PolicyGenerator(manifest, tensors, Path(path))


# --------------------------------------------------------------------------- evaluation protocol


#: Fewest rows (instances x rollouts) of an open range's block, so that a block of few
#: instances with few rollouts still fills the batched rollout's arrays.
OPEN_BLOCK_ROWS = 4000


def open_block(last: int, failures: int, max_failures: int, rollouts: int) -> int:
    """Instances in an open test range's next block: the ``max_failures - failures``
    instances that could end the range (so nothing past its end is rolled out), at least
    ``OPEN_BLOCK_ROWS`` rows' worth; after a block whose every instance passed (``last``,
    its length; 0 otherwise), twice that block, up to ``batched.BLOCK``.  Which instances
    share a block never changes a result (each has its own random stream)."""
    needed = max(1, max_failures - failures)
    floor = -(-OPEN_BLOCK_ROWS // max(1, int(rollouts)))
    return max(needed, min(batched.BLOCK, max(floor, 2 * last)))


#: A few instances are spread over the evaluation's worker processes (rather than left in
#: one block of ``batched.BLOCK``) when they hold at least this many transitions (rows x
#: test_horizon): acrobot's 5 instances of 1000 x 500 (seconds of work) are, and so are
#: choice's 10 of 1000 x 60 (0.83-0.96 s in one process, 0.50-0.75 s in two, in a fresh
#: process; 0.62-0.72 against 0.45-0.50 s with the kernels compiled, as after training);
#: 6 stay together (0.51-0.53 against 0.50-0.53 s), 2 lose (0.21 against 0.24-0.27 s).
PARALLEL_TRANSITIONS = 500_000


def _spread(generator, count: int, rollouts: int, processes: int) -> int | None:
    """The block size that spreads ``count`` instances over ``processes`` workers, or None
    where they are too few transitions to be worth it (see ``PARALLEL_TRANSITIONS``)."""
    if processes < 2 or count < 2 or \
            count * rollouts * int(generator.settings["test_horizon"]) < PARALLEL_TRANSITIONS:
        return None
    return min(batched.BLOCK, -(-count // processes))


def evaluate_instances(generator: PolicyGenerator, requested: "Iterable[tuple[int, int | None]]",
                       rollouts: int | None = None, seed: int | None = None,
                       max_failures: int | None = None, progress=None,
                       workers: int | None = None, bound: bool = True) -> Iterator[Evaluation]:
    """Evaluate instance ranges ``(start, stop)`` (inclusive; ``stop=None`` is open).

    Closed ranges evaluate every instance. An open range is tried in increasing
    index until ``max_failures`` consecutive instances fail (the paper's
    protocol), an instance does not exist (its update rules leave their range),
    or ``max_open_instances`` (200) instances of it were tried: a task whose
    every instance succeeds (cartpole's ever longer poles) would otherwise never
    end.  A count that reaches the cap means "at least that many".

    Instances are rolled out in batches (``batched.evaluate_many``; ``workers``
    processes, default one per usable CPU): the results are those of
    ``generator.evaluate(i, rollouts, seed)`` one by one, in the same order.  An open
    range is evaluated a block at a time (:func:`open_block`: no longer than the failures
    still needed to end it, unless every instance of the last block passed); what lies
    past its end is computed and dropped.
    ``bound``: an instance no start state can reach within the horizon is decided without
    rollouts (``envs/reach.py``: success exactly 0, ``Evaluation.out_of_reach``); False
    rolls every instance out, with the same results.
    """
    max_failures = int(max_failures or generator.settings["max_failures"])
    max_open = int(generator.settings.get("max_open_instances", 200))  # older artifacts
    batches = batched.can_batch(generator)
    per_instance = int(rollouts or generator.settings["rollouts"]) if batches else 1
    processes = batched.eval_workers(workers) if batches else 1
    seen: set[int] = set()
    for start, stop in requested:
        if stop is not None:
            todo = []
            for i in range(start, stop + 1):
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
            spread = _spread(generator, len(todo), per_instance, processes)
            yield from batched.evaluate_many(generator, todo, rollouts, seed, workers=processes,
                                             bound=bound, block=spread or batched.BLOCK)
            continue
        failures, i, tried = 0, start, 0
        size = 0  # the last block's length while every instance passes, else 0
        while failures < max_failures and tried < max_open and i <= MAX_INSTANCE_INDEX:
            # one by one (not batched): nothing evaluated ahead
            size = open_block(size, failures, max_failures, per_instance) if batches else 1
            block, j = [], i
            while len(block) < min(size, max_open - tried) and j <= MAX_INSTANCE_INDEX:
                if j not in seen:
                    block.append(j)
                j += 1
            ended, all_passed = False, True
            # in this process, or spread over the workers where the block is costly
            spread = _spread(generator, len(block), per_instance, processes)
            results = batched.evaluate_many(generator, block, rollouts, seed,
                                            workers=processes if spread else 1, bound=bound,
                                            block=spread or batched.BLOCK)
            try:
                for result in results:
                    seen.add(result.index)
                    tried += 1
                    yield result
                    if result.error is not None:
                        ended = True
                        break
                    all_passed &= result.passed
                    failures = 0 if result.passed else failures + 1
                    if failures >= max_failures or tried >= max_open:
                        ended = True
                        break
            finally:
                results.close()   # the pool's workers stop (an early end, or the caller's)
            if ended:
                break
            size = size if all_passed else 0
            i = j
