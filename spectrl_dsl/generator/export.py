"""Export instance ``i``'s edge policies to run outside spectrl_dsl: TorchScript, ONNX, JSON.

    spectrl export build/choice.genrl --instance 7 -o build/choice-7.pt
    # -> build/choice-7.pt (TorchScript) and build/choice-7.pt.json (the sidecar)

    model = torch.jit.load("build/choice-7.pt")
    actions = model(obs)          # (L, B, action_dim): every edge's action, in path order

The exported module reads the environment's own observation ``obs (B, obs_dim)``
(float64 or float32; what ``generator.make_env(i)`` and the gymnasium env
return) and computes, for each of the path's ``L`` edges, exactly what the
generator computes: the edge policy's input (for a ``genrl-ir`` generator the
goal vector to the edge's target and the obstacle corners of instance ``i``,
or the vector to the next waypoint around them, in the world or the goal frame,
``learn/observation.py``; for Base3 the normalised index), its frozen
normalisation, the MLP with instance ``i``'s parameters (the kappa unroll is
done at export), and in the goal frame the displacement turned into the
environment's own action. Which edge acts is the caller's: the sidecar says how the
path switches (the rule of ``generator/controller.py``) and lists each edge's
target and safety predicates of instance ``i``.

With the ``onnx`` extra installed, ``--format onnx`` writes the same module
as ONNX (input ``obs`` float32, output ``actions`` float32), for onnxruntime: the
float32 observation is cast to float64 inside and every step computes as above,
except car2d's heading, whose ``atan2`` runs in float32 (onnxruntime has no
float64 Atan). It matches the generator's actions on that observation to 1e-5.
(All in float32, the waypoint choice between two near-equal detours could flip
and change the action entirely.)
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from spectrl_dsl.generator.controller import _base_env
from spectrl_dsl.learn.observation import CLIP, GOAL, INDEX_PARAM, _box_names, detour_graph
from spectrl_dsl.values import AndP, Atom, Ball, Box, OrP, TrueP

__all__ = ["ExportError", "PathModule", "path_module", "sidecar", "export_instance",
           "pred_json", "FORMATS", "INPUT_DTYPES", "SIDECAR_FORMAT"]

FORMATS = ("torchscript", "onnx")
#: The model input's dtype per format (the sidecar's ``model.input.dtype``). TorchScript
#: also accepts float32 (it computes in float64 from either); ONNX takes float32 only.
INPUT_DTYPES = {"torchscript": "float64", "onnx": "float32"}
SIDECAR_FORMAT = "spectrl-export"
SIDECAR_VERSION = 1
#: The ONNX opset written (onnxruntime >= 1.14 runs it).
ONNX_OPSET = 18

class ExportError(ValueError):
    """An instance whose policies cannot be exported (the message says why)."""


# --------------------------------------------------------------------------- predicates as JSON


def _value_json(v):
    if isinstance(v, Box):
        return {"box": {"lo": list(v.lo), "hi": list(v.hi)}}
    if isinstance(v, Ball):
        return {"ball": {"center": list(v.center), "radius": v.radius}}
    if isinstance(v, tuple):
        return [_value_json(x) for x in v]
    return v


def pred_json(pred) -> dict | list | None:
    """A predicate (``values.Pred``) of an instantiated IR as plain JSON:
    ``{"atom": KIND, "args": {...}}``, ``{"and": [l, r]}``, ``{"or": [l, r]}``,
    ``{"true": true}``; a constraint list (``c_1* ... c_m*``) as a list of them."""
    if pred is None:
        return None
    if isinstance(pred, tuple):
        return [pred_json(p) for p in pred]
    if isinstance(pred, TrueP):
        return {"true": True}
    if isinstance(pred, AndP):
        return {"and": [pred_json(pred.left), pred_json(pred.right)]}
    if isinstance(pred, OrP):
        return {"or": [pred_json(pred.left), pred_json(pred.right)]}
    if isinstance(pred, Atom):
        return {"atom": pred.kind, "args": {k: _value_json(v) for k, v in pred.args}}
    raise ExportError(f"cannot describe predicate {pred!r}")


# --------------------------------------------------------------------------- the module


def _hits(a, b, lo, hi):
    """``learn/observation.py:_hits`` in torch: segments ``a -> b`` through open boxes."""
    d = b - a
    t1 = (lo - a) / d
    t2 = (hi - a) / d
    near = torch.amax(torch.minimum(t1, t2), dim=-1)
    far = torch.amin(torch.maximum(t1, t2), dim=-1)
    return (near < far) & (far > 0) & (near < 1)


def _clear(a, b, box_lo, box_hi):
    return ~torch.any(_hits(a.unsqueeze(-2), b.unsqueeze(-2), box_lo, box_hi), dim=-1)


class _Edge(nn.Module):
    """One edge policy of one instance: observation -> input -> normalise -> MLP
    (-> for the goal frame, the displacement as car2d's speed and heading)."""

    def __init__(self, kind: str, family: str, layers, mean, std, goal=None, clip=None,
                 boxes=None, constants=None, position=(0, 2), frame: str = "world",
                 detour: float = 0.0, graph=None, atan32: bool = False):
        super().__init__()
        self.atan32 = bool(atan32)        # the heading's atan2 in float32 (ONNX)
        self.kind = kind                  # "plain", "relative"
        self.family = family
        self.n_layers = len(layers)
        for k, (w, b) in enumerate(layers):
            self.register_buffer(f"w{k}", w.detach().clone().to(torch.float32))
            self.register_buffer(f"b{k}", b.detach().clone().to(torch.float32))
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float64).clone())
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float64).clone())
        self.register_buffer("goal", torch.as_tensor(goal if goal is not None else [0.0, 0.0],
                                                     dtype=torch.float64))
        self.clip = float("inf") if clip is None else float(clip)
        # Obstacle slots (relative): (slots, 4) corners lo_x, lo_y, hi_x, hi_y; a row of an
        # empty slot is used only through ``filled`` (it reads 0).
        boxes = np.zeros((0, 4)) if boxes is None else np.asarray(boxes, dtype=np.float64)
        self.register_buffer("boxes", torch.as_tensor(np.nan_to_num(boxes, nan=0.0)))
        self.filled = [bool(not np.isnan(row).any()) for row in boxes]
        self.register_buffer("constants", torch.as_tensor(
            constants if constants is not None else np.zeros(0), dtype=torch.float64))
        self.n_constants = int(self.constants.numel())
        self.position = tuple(position)
        self.goal_frame = frame == "goal"
        # Waypoints (ir_detour): the raw boxes (NaN where a slot is empty) and the
        # instance's detour graph, which does not depend on the position.
        self.detour = float(detour) if graph is not None else 0.0
        self.register_buffer("box_lo", torch.as_tensor(boxes[:, :2].copy(), dtype=torch.float64))
        self.register_buffer("box_hi", torch.as_tensor(boxes[:, 2:].copy(), dtype=torch.float64))
        corners, dist = graph if graph is not None else (np.zeros((0, 2)), np.zeros(0))
        self.register_buffer("corners", torch.as_tensor(np.asarray(corners), dtype=torch.float64))
        self.register_buffer("dist", torch.as_tensor(np.asarray(dist), dtype=torch.float64))

    def _test_boxes(self, point):
        half_lo, half_hi = self.box_lo - self.detour / 2, self.box_hi + self.detour / 2
        inside = torch.all((point.unsqueeze(-2) > half_lo) & (point.unsqueeze(-2) < half_hi),
                           dim=-1).unsqueeze(-1)
        return (torch.where(inside, self.box_lo, half_lo).unsqueeze(-3),
                torch.where(inside, self.box_hi, half_hi).unsqueeze(-3))

    def _waypoint(self, pos, goal):
        """``learn/observation.py:waypoints`` with this instance's graph."""
        p_lo, p_hi = self._test_boxes(pos)
        direct = _clear(pos.unsqueeze(1), goal.unsqueeze(1), p_lo, p_hi)[:, 0]
        corners = self.corners.unsqueeze(0).expand(pos.shape[0], -1, -1)
        pos_m = pos.unsqueeze(1).expand_as(corners)
        inf = torch.full_like(self.dist.unsqueeze(0).expand(pos.shape[0], -1), float("inf"))
        via = torch.where(_clear(pos_m, corners, p_lo, p_hi),
                          torch.linalg.vector_norm(corners - pos_m, dim=-1) + self.dist, inf)
        via = torch.where(torch.isnan(via), inf, via)
        # Each row's best corner by gather: indexing by an arange exports to ONNX as an
        # advanced index, which torch warns may be wrong.
        best = torch.argmin(via, dim=-1, keepdim=True).unsqueeze(-1).expand(-1, 1, 2)
        corner = torch.gather(corners, 1, best).squeeze(1)
        usable = ~direct & torch.isfinite(torch.amin(via, dim=-1))
        return torch.where(usable.unsqueeze(-1), corner, goal)

    def features(self, obs: torch.Tensor):
        """The edge policy's input, and the goal frame's axes (unused in the world frame)."""
        x = obs.to(torch.float64)
        n = x.shape[0]
        parts = []
        u = torch.zeros(n, 2, dtype=torch.float64)
        v = torch.zeros(n, 2, dtype=torch.float64)
        if self.kind == "relative":
            pos = x[:, self.position[0]:self.position[1]]
            target = self.goal.unsqueeze(0).expand(n, 2)
            if self.detour > 0:
                target = self._waypoint(pos, target)
            vector = target - pos
            length = torch.linalg.vector_norm(vector, dim=-1, keepdim=True)
            scale = torch.where(length > self.clip, self.clip / torch.clamp(length, min=1e-12),
                                torch.ones_like(length))
            vector = vector * scale
            if self.goal_frame:
                length = torch.linalg.vector_norm(vector, dim=-1, keepdim=True)
                unit = torch.cat([torch.ones_like(length), torch.zeros_like(length)], dim=-1)
                u = torch.where(length > 1e-9, vector / torch.clamp(length, min=1e-12), unit)
                v = torch.stack([-u[:, 1], u[:, 0]], dim=-1)
                parts.append(torch.stack([(vector * u).sum(-1), (vector * v).sum(-1)], dim=-1))
            else:
                parts.append(vector)
            for k in range(self.boxes.shape[0] if self.detour == 0 else 0):
                if not self.filled[k]:
                    parts.append(torch.zeros(n, 4, dtype=torch.float64))
                elif self.goal_frame:
                    lo, hi = self.box_lo[k].unsqueeze(0), self.box_hi[k].unsqueeze(0)
                    ends = [torch.minimum(torch.maximum(pos, lo), hi) - pos, (lo + hi) / 2 - pos]
                    parts.append(torch.cat([torch.stack([(e * u).sum(-1), (e * v).sum(-1)], dim=-1)
                                            for e in ends], dim=-1))
                else:
                    lo_hi = self.boxes[k].unsqueeze(0)
                    parts.append(torch.stack([lo_hi[:, 0] - pos[:, 0], lo_hi[:, 1] - pos[:, 1],
                                              lo_hi[:, 2] - pos[:, 0], lo_hi[:, 3] - pos[:, 1]],
                                             dim=-1))
        else:
            parts.append(x)
        if self.n_constants:
            parts.append(self.constants.unsqueeze(0).expand(n, -1))
        return torch.cat(parts, dim=-1), u, v

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        features, u, v = self.features(obs)
        act = self._policy(((features - self.mean) / self.std).to(torch.float32))
        if not self.goal_frame:
            return act
        # car2d's position_action of the displacement, turned back to the world frame.
        d = torch.clamp(act.to(torch.float64), -1.0, 1.0)
        disp = d[:, :1] * u + d[:, 1:] * v
        speed = torch.clamp(torch.linalg.vector_norm(disp, dim=-1), max=1.0)
        if self.atan32:
            heading = torch.atan2(disp[:, 1].to(torch.float32), disp[:, 0].to(torch.float32))
            return torch.stack([(2.0 * speed - 1.0).to(torch.float32), heading / np.pi], dim=-1)
        return torch.stack([2.0 * speed - 1.0, torch.atan2(disp[:, 1], disp[:, 0]) / np.pi], dim=-1)

    def _policy(self, x: torch.Tensor) -> torch.Tensor:
        weights = [(getattr(self, f"w{k}"), getattr(self, f"b{k}")) for k in range(self.n_layers)]
        if self.family == "odd_relu":
            n = x.shape[0]
            h = torch.cat([x, -x], dim=0)
            for k, (w, b) in enumerate(weights):
                h = torch.nn.functional.linear(h, w, b)
                if k < self.n_layers - 1:
                    h = torch.relu(h)
            return torch.tanh(h[:n] - h[n:])
        h = x
        for k, (w, b) in enumerate(weights):
            h = torch.nn.functional.linear(h, w, b)
            if k == self.n_layers - 1:
                h = torch.tanh(h)
            elif self.family == "odd":
                h = torch.tanh(h)
            else:
                h = torch.relu(h)
        return h


class PathModule(nn.Module):
    """Every edge policy of one instance's path: ``forward(obs (B, obs_dim))`` returns
    ``(L, B, action_dim)``, edge ``z``'s actions at ``[z]`` (path order)."""

    def __init__(self, edges, out_dtype: torch.dtype | None = None):
        super().__init__()
        self.edges = nn.ModuleList(edges)
        self.out_dtype = out_dtype        # None: as the edges compute (TorchScript)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        actions = [edge(obs) for edge in self.edges]
        if self.out_dtype is not None:
            actions = [a.to(self.out_dtype) for a in actions]
        return torch.stack(actions)


def path_module(generator, i: int, onnx: bool = False) -> PathModule:
    """Instance ``i``'s edge policies as a :class:`PathModule` (not yet traced). ``onnx``:
    for an ONNX export, every operator in a dtype onnxruntime runs (the heading's atan2
    in float32) and the actions float32."""
    policy = generator.policy(i)
    shape = generator.shape
    if shape.is_rule:
        raise ExportError(f"the planner's fixed rule ({shape.family}) is not exported: it "
                          f"has no network to export")
    base = _base_env(generator.env)
    layout = generator.layout
    edges = []
    for z, key in enumerate(policy.edges):
        params = policy.params[z].to(torch.float32)
        layers = shape.unflatten(params)
        mean, std = policy.mean[z], policy.std[z]
        constants: list[float] = []
        seen = generator.policy_params(policy.index, key)
        if layout is not None:
            constants.extend(float(seen[name]) if name in seen else float(base.params[name])
                             for name in layout.env_params)
        if generator.index_scale is not None:
            constants.append(float(seen[INDEX_PARAM]))
        if layout is not None and layout.kind == "relative":
            boxes = [[seen[n] for n in _box_names(k)] for k in range(layout.obstacles)]
            goal = [seen[GOAL[0]], seen[GOAL[1]]]
            graph = None
            if layout.detour and boxes:
                array = np.asarray(boxes, dtype=np.float64)
                corners, dist = detour_graph(np.asarray(goal, dtype=np.float64)[None],
                                             array[None, :, :2], array[None, :, 2:], layout.detour)
                graph = (corners[0], dist[0])
            if layout.state:
                raise ExportError(f"environment {base.name}: a layout that reads observation "
                                  f"components {list(layout.state)} is not exported yet")
            if layout.frame == "goal" and base.name != "car2d":
                raise ExportError(f"environment {base.name}: the goal frame's actions are "
                                  f"exported for car2d only")
            edges.append(_Edge("relative", shape.family, layers, mean, std, goal=goal,
                               clip=seen[CLIP], boxes=boxes if boxes else None,
                               constants=constants, frame=layout.frame, detour=layout.detour,
                               graph=graph, atan32=onnx))
        else:
            edges.append(_Edge("plain", shape.family, layers, mean, std, constants=constants))
    module = PathModule(edges, out_dtype=torch.float32 if onnx else None)
    module.eval()
    if layout is not None and layout.kind == "relative":
        _check_position(base, policy)
    return module


def _check_position(base, policy) -> None:
    """A relative layout reads the position from the observation's first two numbers
    (car2d: the state; arm2link: the end effector): checked, not assumed."""
    rng = np.random.default_rng(0)
    states = base.reset(rng, policy.instance.init, n=16, params=policy.instance.params)
    states = states + rng.normal(0.0, 1.0, states.shape)
    pos = base.quantities(states, policy.instance.params)["position"]
    obs = base.observe(states, policy.instance.params)
    if not np.allclose(pos, obs[..., :2], rtol=0, atol=1e-9):
        raise ExportError(f"environment {base.name}: its observation does not start with the "
                          f"position the edge policies read; it cannot be exported")


def sidecar(generator, i: int, model_file: str, fmt: str) -> dict:
    """The JSON description of an export (see docs/api.md, "Export")."""
    policy = generator.policy(i)
    inst = policy.instance
    base = _base_env(generator.env)
    edges = []
    for z, key in enumerate(policy.edges):
        edge = inst.edge(*key)
        edges.append({"position": z, "id": f"{key[0]}->{key[1]}", "source": key[0],
                      "dest": key[1], "target": pred_json(edge.target),
                      "safety": pred_json(edge.safety),
                      "normalisation": {"mean": [float(x) for x in policy.mean[z]],
                                        "std": [float(x) for x in policy.std[z]],
                                        "applied": "inside the module, to the edge policy's "
                                                   "input: (x - mean) / std"}})
    final = inst.vertex(policy.path[-1]).final_safety
    layout = generator.layout
    return {
        "format": SIDECAR_FORMAT, "version": SIDECAR_VERSION,
        "model": {"file": model_file, "format": fmt,
                  "input": {"name": "obs", "shape": ["B", int(base.obs_dim)],
                            "dtype": INPUT_DTYPES[fmt],
                            "what": "the environment's observation (the gymnasium env's)"},
                  "output": {"name": "actions", "shape": [len(policy.edges), "B",
                                                          int(base.action_dim)],
                             "range": [-1.0, 1.0],
                             "what": "row z: edge z's action, the environment's own (a "
                                     "genrl-ir policy in the goal frame acts by displacements, "
                                     "turned into car2d's speed and heading inside the module); "
                                     "the acting edge is the caller's (see switching)"}},
        "spec": {"task": generator.ir.name,
                 "filename": generator.manifest.get("spec", {}).get("filename")},
        "method": generator.method,
        "instance": int(i),
        "environment": {"name": generator.ir.env.name, "gym_id": generator.ir.env.gym_id,
                        "params": inst.params, "obs_dim": int(base.obs_dim),
                        "action_dim": int(base.action_dim), "state_dim": int(base.state_dim),
                        "actions": "in [-1, 1]^action_dim, mapped by the environment "
                                   "(docs/environments.md)"},
        "policy_input": (layout.to_dict() if layout is not None else
                         {"kind": "observation", "description": "the environment observation"
                          + (" + the instance index / scale" if generator.index_scale else "")}),
        "path": list(policy.path),
        "edges": edges,
        "final_safety": pred_json(final),
        "switching": ("Start on edge 0. At every state s_t (s_0 included), before acting: if "
                      "the current edge z has not finished and its target holds at s_t, edge "
                      "z is done and z + 1 becomes current (at most one switch per state). "
                      "The acting edge is min(z, L - 1): after the last target the last edge "
                      "keeps acting. Predicates read the state; the position of a relative "
                      "layout is obs[0:2]."),
        "success": ("every edge's target reached in turn, each edge's safety held from its "
                    "switch state to the next, and final_safety from the last switch to the "
                    "horizon"),
        "horizon": int(generator.settings["test_horizon"]),
    }


def export_instance(generator, i: int, output: os.PathLike | str, fmt: str = "torchscript",
                    sidecar_path: os.PathLike | str | None = None) -> tuple[Path, Path]:
    """Write instance ``i``'s :class:`PathModule` to ``output`` as ``fmt`` (``torchscript``,
    ``onnx``) and its sidecar (default: ``output``'s name + ``.json``, ``x.pt.json``,
    ``x.onnx.json``, so two formats of one stem keep their own). Returns both paths.
    ``ExportError`` for an unknown format, a missing ``onnx`` extra, or an instance whose
    policies cannot be exported.

    TorchScript takes float64 (or float32) observations; ONNX takes float32 (module
    docstring)."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r} (formats: {', '.join(FORMATS)})")
    output = Path(output)
    default = output.with_name(output.name + ".json")
    sidecar_path = Path(sidecar_path) if sidecar_path is not None else default
    if sidecar_path == output:
        sidecar_path = default
    if fmt == "onnx":
        try:
            import onnx  # noqa: F401
        except ImportError:
            raise ExportError("ONNX export needs the onnx package: "
                              "pip install 'spectrl_dsl[onnx]'") from None
    dtype = torch.float64 if fmt == "torchscript" else torch.float32
    module = path_module(generator, i, onnx=fmt == "onnx")
    obs_dim = int(_base_env(generator.env).obs_dim)
    example = torch.zeros(3, obs_dim, dtype=dtype)
    output.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "torchscript":
        with torch.no_grad(), warnings.catch_warnings():
            # torch >= 2.10 calls TorchScript deprecated; it still loads everywhere torch
            # does, without spectrl_dsl, which is what an export is for.
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            traced = torch.jit.trace(module, example, check_trace=False)
            traced.save(str(output))
    else:
        _export_onnx(module, example, output)
    doc = sidecar(generator, i, output.name, fmt)
    sidecar_path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return output, sidecar_path


def _export_onnx(module: PathModule, example: torch.Tensor, output: Path) -> None:
    """``module`` as ONNX: input ``obs (B, obs_dim)`` float32, batch axis dynamic, output
    ``actions (L, B, action_dim)`` float32.

    Through torch's TorchScript-based exporter (``dynamo=False``): it needs only the
    ``onnx`` package and takes a second. torch >= 2.9 calls it deprecated (the
    ``torch.export``-based one, the default there, needs onnxscript and, in torch 2.13,
    warns from its own internals and takes some 5-20 s for this module); those two
    deprecation notices are all that is ignored: any other warning (a TracerWarning, an
    operator exported approximately) is the module's to fix."""
    with torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="You are using the legacy TorchScript-based "
                                "ONNX export", category=DeprecationWarning)
        warnings.filterwarnings("ignore", message="The feature will be removed",
                                category=DeprecationWarning, module=r"torch\.onnx")
        torch.onnx.export(module, (example,), str(output), input_names=["obs"],
                          output_names=["actions"], opset_version=ONNX_OPSET,
                          dynamic_axes={"obs": {0: "B"}, "actions": {1: "B"}}, dynamo=False)
