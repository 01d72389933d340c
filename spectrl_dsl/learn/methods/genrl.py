"""``genrl``: the paper's method, a base policy and kappa coefficients per edge.

Per edge (Algorithm 1's step 3; the loop is ``learn/genrl.py``): the base policy by ARS
on instance 0, the kappa coefficients by ARS with the softmin over the other reachable
training instances less ``KAPPA_REGULARIZATION * ||kappa - identity||^2``; instances
whose generated policy succeeds less often than ``feasibility`` are dropped and kappa is
trained once more without them (the paper's pre-processing), or once more on the same
instances when one of them is feasible but at most ``threshold``. Instance ``i``'s policy
is the kappa template unrolled ``i`` times from the base parameters
(docs/algorithm.md, "Kappa").

Every random choice comes from generators seeded by ``derive_seed`` from the run seed and
a name (``base:v0->v1``, ``kappa0:v0->v1``, ...), so an edge's result depends only on the
seed, the settings and its start states.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import torch

from spectrl_dsl.learn.ars import ARSConfig
from spectrl_dsl.learn.edges import EdgeProblem, estimate_success, train_base_policy, train_kappa
from spectrl_dsl.learn.kappa import KappaTemplate, structured_template
from spectrl_dsl.learn.methods.protocol import EdgeMethod, ars_config, generators
from spectrl_dsl.learn.policy import PolicyShape
from spectrl_dsl.learn.training import EdgeResult, Key, Progress, ProgressEvent, ars_reporter, edge_id

__all__ = ["GenRL", "create", "kappa_config", "KAPPA_REGULARIZATION", "KAPPA_RATE_SCALE",
           "KAPPA_NOISE_SCALE"]

def kappa_config(settings: Mapping[str, object]) -> ARSConfig:
    """Kappa's ARS: the same settings, its rates ``KAPPA_RATE_SCALE`` times the base
    policy's and its exploration noise ``kappa_noise`` times (default ``KAPPA_NOISE_SCALE``;
    kappa entries near 1 are unrolled ``i`` times; docs/algorithm.md, "Step sizes")."""
    config = ARSConfig.from_settings(settings, iterations_key="kappa_iterations")
    scale = KAPPA_RATE_SCALE
    noise = float(settings.get("kappa_noise", KAPPA_NOISE_SCALE))
    return replace(config, exploration_noise=config.exploration_noise * noise,
                   schedule=replace(config.schedule,
                                    step_size=config.schedule.step_size * scale,
                                    final_step_size=config.schedule.final_step_size * scale))


#: Weight of the penalty ``||kappa - identity||^2`` in kappa's objective
#: (docs/algorithm.md, "Kappa regularisation"; ``learn/kappa.py:kappa_penalty``).
KAPPA_REGULARIZATION = 0.1

#: Kappa's learning rate is the base policy's times this (docs/algorithm.md, "Step sizes").
KAPPA_RATE_SCALE = 0.2

#: The default of ``learn { kappa_noise }``: kappa's ARS perturbs by the base policy's
#: ``exploration_noise`` times this. 0.2 (the perturbation is unrolled ``i`` times, like
#: the step) was measured over the suite with the io_biases template and lost on the
#: whole (docs/results.md, "Kappa templates"), so the default stays the original 1.
KAPPA_NOISE_SCALE = 1.0


class GenRL(EdgeMethod):
    """The paper's edge learner (see the module docstring)."""

    name = "genrl"

    def setup(self, ir, settings: Mapping[str, object], instances, env) -> None:
        self.settings = settings
        self.env = env                      # what the edge policies observe
        self.shape = PolicyShape(env.obs_dim, env.action_dim, tuple(settings["hidden"]))
        self.degree = int(settings["degree"])
        self.structure = str(settings["kappa_template"])
        self.layout = None

    def train_edge(self, problem: EdgeProblem, key: Key, seed: int, report: Progress) -> EdgeResult:
        return _train_edge(problem, key, self.structure, self.degree, self.settings, seed, report)

    def instance_params(self, result: EdgeResult, instances: Sequence[int]) -> dict[int, torch.Tensor]:
        return _instance_params(self.template, result, instances)


def create(name: str = "genrl") -> GenRL:
    return GenRL()


def _instance_params(template: KappaTemplate, result: EdgeResult, instances: Sequence[int]) -> dict[int, torch.Tensor]:
    unrolled = template.unroll(result.base, result.kappa, list(instances))
    return {i: unrolled.params[0, k] for k, i in enumerate(instances)
            if not bool(unrolled.diverged[0, k])}


def _train_edge(problem: EdgeProblem, key: Key, structure: str, degree: int, settings,
                seed: int, report: Progress, kappa_off: bool = False,
                stop_base: bool = False) -> EdgeResult:
    """An edge's base policy (ARS on instance 0) and kappa coefficients.

    ``structure``: the kappa template (``learn/kappa.py:structured_template``);
    ``kappa_off`` (or a structure that leaves no coordinate free): every instance runs
    the base policy (identity coefficients). A restricted template that leaves a
    training instance at or below ``threshold`` is followed by the full template, and
    the one with the better worst training success is kept (``template_fallback``).
    """
    label = edge_id(key)
    base_config = ars_config(settings, "iterations")
    if stop_base:   # genrl-ir's ir_stop = all
        base_config = replace(base_config, early_stopping=True)
    rollouts = int(settings["train_rollouts"])
    rng, gen = generators(seed, f"base:{label}")
    theta0 = problem.shape.init_params(gen)
    base_result, norm = train_base_policy(problem, base_config, theta0, rollouts, rng, gen,
                                          ars_reporter(report, "base", label, base_config.iterations))
    report(ProgressEvent("end", "base", label, info={"best": base_result.best_reward}))
    base = base_result.best_params.to(torch.float32)
    threshold = float(settings["threshold"])
    safety_fallback = None
    if problem.safety_penalty > 0:
        # The penalty can leave instance 0 at a timid optimum that never reaches the
        # target (docs/algorithm.md, "Safety penalty"): then train the base policy once
        # more under DiRL's reward and keep the one whose policy succeeds more often.
        # (On an edge without a safety constraint both rewards are the same: a second
        # try from another seed.)
        mrng, _ = generators(seed, f"base-check:{label}")
        first = estimate_success(problem, {0: base}, norm, int(settings["edge_rollouts"]), mrng)
        success = first.success.get(0, 0.0)
        if success <= threshold:
            dirl = replace(problem, safety_penalty=0.0)
            rng, gen = generators(seed, f"base-dirl:{label}")
            again, again_norm = train_base_policy(
                dirl, base_config, theta0, rollouts, rng, gen,
                ars_reporter(report, "base", f"{label} (DiRL reward)", base_config.iterations))
            second = estimate_success(problem, {0: again.best_params.to(torch.float32)}, again_norm,
                                      int(settings["edge_rollouts"]), mrng)
            safety_fallback = {"penalty_success": success,
                               "dirl_success": second.success.get(0, 0.0)}
            if second.success.get(0, 0.0) > success:
                base_result, norm = again, again_norm
                base = again.best_params.to(torch.float32)
                safety_fallback["kept"] = "dirl"
            else:
                safety_fallback["kept"] = "penalty"
    others = tuple(i for i in problem.instances if i != 0)
    template = None if kappa_off else structured_template(structure, degree, problem.shape)
    fields = dict(key=key, base=base, norm=norm, base_curve=tuple(r.reward for r in base_result.history),
                  base_best=base_result.best_reward, safety_fallback=safety_fallback)
    if template is None or not others:
        return EdgeResult(kappa=KappaTemplate(degree, problem.shape.num_params).identity(),
                          kappa_instances=others, dropped=(), kappa_curve=(), kappa_best=None,
                          template="off" if template is None else template.structure, **fields)
    fit = _fit_kappa(problem, key, template, base, norm, others, settings, seed, report)
    template_fallback = None
    if template.structure != "full":
        worst = _worst_success(problem, key, template, base, norm, fit, others, settings, seed)
        if worst <= threshold:
            full = KappaTemplate(degree, problem.shape.num_params)
            again = _fit_kappa(problem, key, full, base, norm, others, settings, seed, report,
                               label_suffix=" (full template)")
            worst_full = _worst_success(problem, key, full, base, norm, again, others, settings,
                                        seed)
            template_fallback = {"requested": template.structure, "requested_worst": worst,
                                 "full_worst": worst_full}
            if worst_full > worst:
                fit, template = again, full
            template_fallback["kept"] = template.structure
    kappa, trained_on, dropped, dropped_success, kappa_curve, kappa_best = fit
    return EdgeResult(kappa=kappa, kappa_instances=trained_on, dropped=dropped,
                      kappa_curve=kappa_curve, kappa_best=kappa_best,
                      dropped_success=dropped_success, template=template.structure,
                      template_fallback=template_fallback,
                      kappa_noise=float(settings.get("kappa_noise", KAPPA_NOISE_SCALE)), **fields)


def _worst_success(problem, key, template, base, norm, fit, instances, settings, seed) -> float:
    """The lowest success of the generated policies over ``instances`` (every reachable
    training instance but 0: one the pre-processing dropped counts, it is lost too)."""
    kappa = fit[0]
    srng, _ = generators(seed, f"template-check:{edge_id(key)}:{template.structure}")
    params = _instance_params(template, _partial(key, base, kappa, norm), instances)
    estimate = estimate_success(problem, params, norm, int(settings["edge_rollouts"]), srng)
    return min(estimate.success.get(i, 0.0) for i in instances)


def _fit_kappa(problem, key, template, base, norm, others, settings, seed, report,
               label_suffix: str = ""):
    """Kappa by ARS with the paper's pre-processing (drop instances that stay infeasible,
    fit again); ``(kappa, trained_on, dropped, dropped_success, curve, best)``."""
    label = edge_id(key)
    k_config = kappa_config(settings)
    rollouts = int(settings["train_rollouts"])
    kappa = template.identity()
    kappa_curve: tuple[float, ...] = ()
    kappa_best = None
    dropped: tuple[int, ...] = ()
    dropped_success: dict[int, float] = {}
    trained_on = tuple(others)
    feasibility = float(settings["feasibility"])
    threshold = float(settings["threshold"])
    temperature = float(settings["temperature"])
    tag = "" if template.structure == "full" or not label_suffix else f":{template.structure}"
    for attempt in range(2):
        krng, kgen = generators(seed, f"kappa{attempt}{tag}:{label}")
        callback = ars_reporter(report, "kappa",
                                 (label if attempt == 0 else f"{label} (again)") + label_suffix,
                                 k_config.iterations)
        k_result = train_kappa(problem, template, base, norm, trained_on, k_config, rollouts,
                               temperature, krng, kgen,
                               kappa0=None if attempt == 0 else kappa, callback=callback,
                               regularization=KAPPA_REGULARIZATION)
        report(ProgressEvent("end", "kappa", label, info={"best": k_result.best_reward}))
        kappa = template.reshape(k_result.best_params.to(torch.float32))
        kappa_curve += tuple(r.reward for r in k_result.history)
        kappa_best = k_result.best_reward
        if attempt == 1:
            break
        # Pre-processing: drop instances whose generated policy stays infeasible.
        srng, _ = generators(seed, f"feasible{tag}:{label}")
        params = _instance_params(template, _partial(key, base, kappa, norm), trained_on)
        estimate = estimate_success(problem, params, norm, int(settings["edge_rollouts"]), srng)
        bad = tuple(i for i in trained_on if estimate.success.get(i, 0.0) < feasibility)
        # An instance that is feasible but not yet passing (the penalty slows the
        # fit) gets the second run too, on the same instances, from the kappa found.
        weak = tuple(i for i in trained_on if estimate.success.get(i, 0.0) <= threshold)
        if not bad and not weak:
            break
        if not bad:
            continue
        dropped = bad
        dropped_success = {i: estimate.success.get(i, 0.0) for i in bad}
        trained_on = tuple(i for i in trained_on if i not in bad)
        if not trained_on:
            break
    return kappa, trained_on, dropped, dropped_success, kappa_curve, kappa_best


def _partial(key, base, kappa, norm) -> EdgeResult:
    return EdgeResult(key=key, base=base, kappa=kappa, norm=norm, kappa_instances=(), dropped=(),
                      base_curve=(), kappa_curve=(), base_best=0.0, kappa_best=None)
