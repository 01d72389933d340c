"""``planner``: a zero-learning baseline over the same IR, beside every learned method.

It reads what genrl-ir reads (``learn/observation.py``): per edge, the vector to the
next waypoint of the shortest path from the position to the centre of the edge's
target around the boxes its safety constraint avoids (each grown by ``ir_detour``,
0.5 unless set; a visibility graph over their corners), and drives at it by a fixed
rule chosen by what the environment's action does (``action_semantics``):

* ``displacement`` (car2d): in the goal frame the waypoint is ``(|w|, 0)``; the action
  is the displacement ``(min(|w|, 1), 0)``, full speed toward it;
* ``acceleration`` (inertia_car): full acceleration along ``w`` (it does not brake);
* ``jacobian`` (arm2link): the Jacobian-transpose step of the joints toward ``w``, the
  step length that best moves the end effector by ``w`` (Buss 2004), as a fraction of
  ``max_step``.

Nothing is learned: every edge's policy is its rule with a gain of 1 (one parameter,
recorded in the artifact, so the generator, its evaluation and the batched rollouts are
those of every method). The path is Algorithm 1's: the loop measures every edge's rule
on the training instances and learns the guards from those measurements, as for every
method, so ``planner`` beside ``genrl-ir`` shows what learning the edge policies adds.
An environment without position or without known action semantics (classic control, a
gymnasium id) is refused before training, with the reason.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import torch

from spectrl_dsl.learn.edges import EdgeProblem
from spectrl_dsl.learn.kappa import KappaTemplate
from spectrl_dsl.learn.methods.genrl_ir import IRInformed
from spectrl_dsl.learn.observation import ObservedEnv
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape
from spectrl_dsl.learn.training import EdgeResult, MethodNotApplicable, ProgressEvent, edge_id

__all__ = ["Planner", "create", "planner_problem"]

#: action semantics -> (the rule's policy family, the frame it reads)
_RULES = {"displacement": ("rule_displacement", "goal"),
          "acceleration": ("rule_acceleration", "world"),
          "jacobian": ("rule_jacobian", "world")}

#: The waypoints' margin when ``ir_detour`` is 0 (the rule cannot read boxes itself).
_DEFAULT_DETOUR = 0.5


def planner_problem(env, layout) -> str | None:
    """Why the planner cannot drive ``env`` (the raw environment) through a genrl-ir
    ``layout``, or None."""
    if layout.kind != "relative":
        return (f"the planner needs a position and a target region with a centre on every "
                f"edge; {getattr(env, 'name', 'this environment')} observed as "
                f"'{layout.describe()}' has none to drive at")
    if getattr(env, "action_semantics", None) not in _RULES:
        return (f"the planner knows what an action does only for car2d (a displacement), "
                f"inertia_car (an acceleration) and arm2link (joint steps); "
                f"{getattr(env, 'name', 'this environment')} has no known action semantics")
    return None


class Planner(IRInformed):
    """The ``planner`` method (see the module docstring)."""

    name = "planner"

    def setup(self, ir, settings: Mapping[str, object], instances, env) -> None:
        super().setup(ir, settings, instances, env)
        why = planner_problem(env, self.layout)
        if why:
            raise MethodNotApplicable(f"method planner does not apply: {why}")
        family, frame = _RULES[env.action_semantics]
        layout = replace(self.layout, frame=frame, env_params=(), state=(),
                         detour=(self.layout.detour or _DEFAULT_DETOUR)
                         if self.layout.obstacles else 0.0)
        if family == "rule_jacobian":   # the joint angles and the arm's own lengths
            layout = replace(layout, state=(2, 3), env_params=("l1", "l2", "max_step"))
        self.layout = layout
        self.env = ObservedEnv(env, layout)
        self.shape = PolicyShape(self.env.obs_dim, env.action_dim, (), family=family)
        self.degree = 0
        self.kappa_off = True

    def train_edge(self, problem: EdgeProblem, key, seed: int, report) -> EdgeResult:
        label = edge_id(key)
        report(ProgressEvent("end", "base", label, info={"best": float("nan")}))
        clip = self._clips[key]
        template = KappaTemplate(0, self.shape.num_params)
        norm = ObsNormalizer(self.shape.obs_dim, centered=False)   # never updated: identity
        return EdgeResult(key=key, base=torch.ones(1), kappa=template.identity(), norm=norm,
                          kappa_instances=(), dropped=(), base_curve=(), kappa_curve=(),
                          base_best=float("nan"), kappa_best=None, template="off",
                          observation={"clip": clip if clip < float("inf") else None},
                          fit="none")

    def instance_params(self, result: EdgeResult, instances: Sequence[int]) -> dict[int, torch.Tensor]:
        return {i: result.base for i in instances}


def create(name: str = "planner") -> Planner:
    return Planner()
