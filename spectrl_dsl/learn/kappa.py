"""Kappa-polynomials: the inductive relation between an edge's policies (paper, eq. 1).

For an edge with base parameters ``[pi_0]`` (the flat vector of
:class:`~spectrl_dsl.learn.policy.PolicyShape`), instance ``i`` uses
``[pi_i] = Omega^i([pi_0])`` where one step of the *degree-m template* is the
Hadamard polynomial

    [pi_{i+1}] = kappa_m ⊙ [pi_i]^m + ... + kappa_1 ⊙ [pi_i] + kappa_0     (m >= 1)

evaluated by Horner's rule. Degree 0 is **not** the degree-0 case of that
formula (which would forget ``pi_i`` and make every instance ``i >= 1`` the
same constant policy): it is the paper's *constant-update template*
(appendix "Template Complexity Analysis")

    [pi_{i+1}] = [pi_i] + kappa_0                                            (m = 0)

so ``[pi_i] = [pi_0] + i kappa_0``. Degree 1 is the paper's *linear template*
``kappa_1 ⊙ [pi_i] + kappa_0``.

Coefficients are stored as ``(m + 1, P)`` (row ``k`` multiplies ``[pi_i]^k``)
and handed to ARS flattened to ``((m + 1) P,)``.

*Structured templates* (``free``): the template's coefficients are free on a
subset of the coordinates only (e.g. the biases of the first and the output
layer, ``learn { kappa_template = io_biases }``); on every other coordinate the
step is the identity (``kappa_1 = 1``, the rest 0, or ``kappa_0 = 0`` for the
constant template), so those parameters stay at the base policy's values for
every instance. ARS then searches ``(m + 1) |free|`` numbers
(:meth:`KappaTemplate.flatten` / :meth:`KappaTemplate.reshape`); the stored
coefficients are still the full ``(m + 1, P)`` matrix, which unrolls like any
other. A first-layer bias change is exactly an input translation
(``W1 (s - c) + b1 = W1 s + (b1 - W1 c)``), which is what moving starts and
goals are. :meth:`KappaTemplate.identity`
starts training from the base policy (``kappa_1 = 1``, the rest 0, plus
optional small noise), where the paper starts from a normal random vector.

Numerical guard: an unroll whose parameters leave ``[-max_abs, max_abs]`` or
become non-finite is marked *diverged* from that step on (its parameters are
replaced by zeros so that nothing downstream sees NaN/inf);
:func:`kappa_objective` turns a diverged (candidate, instance) into reward
``-inf``, which :func:`softmin` propagates and ARS treats as the worst reward.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

__all__ = ["KappaTemplate", "Unrolled", "softmin", "kappa_objective", "kappa_penalty",
           "KAPPA_STRUCTURES", "structured_template"]


@dataclass(frozen=True)
class Unrolled:
    params: torch.Tensor    # (K, n_instances, P)
    diverged: torch.Tensor  # (K, n_instances) bool


@dataclass(frozen=True)
class KappaTemplate:
    """The degree-``degree`` kappa template on parameter vectors of length ``num_params``.

    ``free``: the coordinates whose coefficients are learned (sorted, unique);
    None means all of them (the paper's template on the full vector).
    ``structure`` names the choice (``full``, ``io_biases``, ``biases``) for reports.
    """

    degree: int
    num_params: int
    max_abs: float = 1e6
    free: tuple[int, ...] | None = None
    structure: str = "full"

    def __post_init__(self) -> None:
        if int(self.degree) != self.degree or self.degree < 0:
            raise ValueError(f"kappa degree must be an integer >= 0, got {self.degree!r}")
        if self.num_params < 1:
            raise ValueError("num_params must be positive")
        if self.free is not None:
            free = tuple(sorted(set(int(k) for k in self.free)))
            if not free or free[0] < 0 or free[-1] >= self.num_params:
                raise ValueError(f"free kappa coordinates must be a non-empty subset of "
                                 f"0..{self.num_params - 1}")
            object.__setattr__(self, "free", None if len(free) == self.num_params else free)

    @property
    def n_free(self) -> int:
        return self.num_params if self.free is None else len(self.free)

    @property
    def name(self) -> str:
        return {0: "constant", 1: "linear"}.get(self.degree, f"polynomial-{self.degree}")

    @property
    def n_coefficients(self) -> int:
        return self.degree + 1

    @property
    def flat_size(self) -> int:
        """How many numbers ARS searches: ``(m + 1)`` times the free coordinates."""
        return self.n_coefficients * self.n_free

    def identity(self, generator: torch.Generator | None = None, noise: float = 0.0,
                 dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """Coefficients ``(m + 1, P)`` whose step is the identity, plus ``noise * N(0, 1)``."""
        kappa = torch.zeros(self.n_coefficients, self.num_params, dtype=dtype)
        if self.degree >= 1:
            kappa[1] = 1
        if noise:
            if generator is None:
                raise ValueError("identity(noise > 0) needs a seeded generator")
            kappa = kappa + noise * torch.randn(kappa.shape, generator=generator, dtype=dtype)
        return kappa

    def reshape(self, flat: torch.Tensor) -> torch.Tensor:
        """``(K, flat_size)`` or ``(flat_size,)`` -> full coefficients ``(K, m+1, P)`` or
        ``(m+1, P)``; coordinates outside ``free`` get the identity step."""
        if flat.shape[-1] != self.flat_size:
            raise ValueError(f"expected {self.flat_size} kappa entries, got {flat.shape[-1]}")
        block = flat.reshape(*flat.shape[:-1], self.n_coefficients, self.n_free)
        if self.free is None:
            return block
        full = self.identity(dtype=flat.dtype).expand(*flat.shape[:-1], -1, -1).clone()
        full[..., list(self.free)] = block
        return full

    def flatten(self, kappa: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`reshape`: full coefficients ``(..., m+1, P)`` -> ``(..., flat_size)``
        (the free coordinates only)."""
        if tuple(kappa.shape[-2:]) != (self.n_coefficients, self.num_params):
            raise ValueError(f"kappa must end in ({self.n_coefficients}, {self.num_params}), "
                             f"got {tuple(kappa.shape)}")
        block = kappa if self.free is None else kappa[..., list(self.free)]
        return block.reshape(*kappa.shape[:-2], self.flat_size)

    def step(self, kappa: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """One application of the template: ``kappa (K, m+1, P)``, ``params (K, ..., P)``."""
        if self.degree == 0:
            return params + _expand_like(kappa[:, 0], params)
        acc = _expand_like(kappa[:, self.degree], params)
        for k in range(self.degree - 1, -1, -1):
            acc = acc * params + _expand_like(kappa[:, k], params)
        return acc

    def unroll(self, base: torch.Tensor, kappa: torch.Tensor, instances: Sequence[int] | torch.Tensor) -> Unrolled:
        """``[pi_i]`` for every candidate and instance in one pass over ``i = 0..max(i)``.

        ``base (P,)``; ``kappa (K, m+1, P)`` (or ``(m+1, P)`` for one candidate,
        giving ``K = 1``); ``instances``: indices ``>= 0`` in any order, repeats
        allowed. Returns :class:`Unrolled` with ``params (K, n, P)`` in the order
        of ``instances``.
        """
        if kappa.dim() == 2:
            kappa = kappa.unsqueeze(0)
        if kappa.dim() != 3 or tuple(kappa.shape[1:]) != (self.n_coefficients, self.num_params):
            raise ValueError(f"kappa must be (K, {self.n_coefficients}, {self.num_params}), "
                             f"got {tuple(kappa.shape)}")
        if base.shape != (self.num_params,):
            raise ValueError(f"base parameters must be ({self.num_params},), got {tuple(base.shape)}")
        index = torch.as_tensor(list(instances) if not isinstance(instances, torch.Tensor) else instances,
                                dtype=torch.long).reshape(-1)
        if index.numel() and int(index.min()) < 0:
            raise ValueError("instance indices must be >= 0")
        k = kappa.shape[0]
        n = index.numel()
        out = torch.empty(k, n, self.num_params, dtype=kappa.dtype)   # every column is written
        diverged_out = torch.zeros(k, n, dtype=torch.bool)
        if n == 0:
            return Unrolled(out, diverged_out)
        params = base.to(kappa.dtype).unsqueeze(0).expand(k, -1).clone()
        diverged = torch.zeros(k, dtype=torch.bool)
        columns: dict[int, list[int]] = {}
        for column, i in enumerate(index.tolist()):
            columns.setdefault(i, []).append(column)
        for i in range(max(columns) + 1):
            if i > 0:
                params = self.step(kappa, params)
                # not finite, or out of range: |x| <= max_abs fails for NaN and inf too
                # (the row's largest |x|: amax propagates NaN; one reduction, no bool table)
                bad = ~(params.abs().amax(dim=1) <= self.max_abs)
                if bool(bad.any()) or bool(diverged.any()):
                    diverged = diverged | bad
                    params = torch.where(diverged.unsqueeze(1), torch.zeros_like(params), params)
            if i in columns:
                cols = columns[i]
                if len(cols) == 1:
                    out[:, cols[0]] = params
                    diverged_out[:, cols[0]] = diverged
                else:
                    out[:, cols] = params.unsqueeze(1)
                    diverged_out[:, cols] = diverged.unsqueeze(1)
        return Unrolled(out, diverged_out)


def _expand_like(coefficient: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    # coefficient (K, P) against params (K, ..., P)
    return coefficient.reshape(coefficient.shape[0], *([1] * (params.dim() - 2)), coefficient.shape[-1])


def softmin(rewards: torch.Tensor, temperature: float = 1.0, dim: int = -1,
            mode: str = "logsumexp") -> torch.Tensor:
    """The softmin of rewards over ``dim`` (over training instances for kappa).

    ``mode="logsumexp"`` (default): ``-T log sum_i exp(-r_i / T)``, a smooth
    lower bound of the minimum: ``min r - T log n <= softmin <= min r``, and
    ``-> min r`` as ``T -> 0``. ``mode="weighted"``: ``sum_i w_i r_i`` with
    ``w = softmax(-r / T)``, which lies between the minimum and the mean.
    NaN counts as ``-inf``; any ``-inf`` reward makes the result ``-inf``.
    """
    if not temperature > 0:
        raise ValueError(f"softmin temperature must be positive, got {temperature}")
    r = torch.as_tensor(rewards)
    if not r.is_floating_point():
        r = r.to(torch.float64)
    r = torch.where(torch.isnan(r), float("-inf"), r)
    if mode == "logsumexp":
        return -temperature * torch.logsumexp(-r / temperature, dim=dim)
    if mode == "weighted":
        has_neg_inf = torch.isneginf(r).any(dim=dim)
        safe = torch.where(torch.isneginf(r), torch.zeros_like(r), r)
        weights = torch.softmax(-safe / temperature, dim=dim)
        value = (weights * safe).sum(dim=dim)
        return torch.where(has_neg_inf, torch.full_like(value, float("-inf")), value)
    raise ValueError(f"unknown softmin mode {mode!r} (expected 'logsumexp' or 'weighted')")


def kappa_objective(template: KappaTemplate, base: torch.Tensor, instances: Sequence[int],
                    evaluate_params: Callable[[torch.Tensor], torch.Tensor],
                    regularization: float = 0.0) -> Callable[[torch.Tensor], torch.Tensor]:
    """An ARS objective over flat kappa candidates ``(C, (m+1) P)``.

    Unrolls every candidate for every instance in one pass, calls
    ``evaluate_params(params (C, n, P)) -> rewards (C, n)`` once, and sets the
    reward of every diverged (candidate, instance) to ``-inf``. Combine the
    per-instance rewards with ``aggregate=functools.partial(softmin, temperature=T)``.

    ``regularization = lambda > 0`` subtracts :func:`kappa_penalty` (``lambda``
    times the squared distance of the candidate from the identity template)
    from every instance's reward; the penalty is the same for all instances,
    so ``softmin(r - c) = softmin(r) - c``: the softmin objective less the
    penalty (docs/algorithm.md, "Kappa regularisation").
    """
    if not regularization >= 0:
        raise ValueError(f"kappa regularization must be >= 0, got {regularization}")
    instances = list(instances)

    def evaluate(candidates: torch.Tensor) -> torch.Tensor:
        unrolled = template.unroll(base, template.reshape(candidates), instances)
        rewards = torch.as_tensor(evaluate_params(unrolled.params))
        if tuple(rewards.shape) != tuple(unrolled.diverged.shape):
            raise ValueError(f"evaluate_params must return {tuple(unrolled.diverged.shape)} rewards, "
                             f"got {tuple(rewards.shape)}")
        rewards = rewards.to(torch.float64)
        if regularization:
            rewards = rewards - kappa_penalty(template, candidates, regularization).unsqueeze(1)
        return torch.where(unrolled.diverged | torch.isnan(rewards),
                           torch.full_like(rewards, float("-inf")), rewards)

    return evaluate


def kappa_penalty(template: KappaTemplate, candidates: torch.Tensor, weight: float) -> torch.Tensor:
    """``weight * ||kappa - identity||^2`` per flat candidate ``(C, (m+1) P) -> (C,)`` (float64).

    The identity template (``kappa_1 = 1``, the rest 0) is the kappa that gives
    every instance the base policy, so the penalty prefers, among coefficients
    that fit the training instances equally well, the one that changes the base
    policy least per step: coordinates the training rewards do not constrain
    (most of an MLP's) are pulled back instead of drifting with ARS's noise, and
    that drift is what the unroll multiplies by ``i`` for unseen instances.
    """
    flat = torch.as_tensor(candidates).to(torch.float64)
    if flat.dim() == 1:
        flat = flat.unsqueeze(0)
    diff = flat - _flat_identity(template)
    return weight * diff.mul_(diff).sum(dim=1)   # diff ** 2 is diff * diff, the same bits


@functools.lru_cache(maxsize=32)
def _flat_identity(template: KappaTemplate) -> torch.Tensor:
    """The identity template's free coefficients, flat, in float64 (read-only use)."""
    return template.flatten(template.identity(dtype=torch.float64))


#: ``learn { kappa_template = ... }``: which coordinates a template's coefficients change.
KAPPA_STRUCTURES = ("full", "io_biases", "biases")


def structured_template(structure: str, degree: int, shape) -> KappaTemplate | None:
    """The degree-``degree`` template on ``shape``'s parameters (a ``PolicyShape``), free on

    * ``full``: every coordinate (the paper's template, eq. 1, on the whole vector);
    * ``io_biases``: the biases of the first and the output layer;
    * ``biases``: every layer's biases.

    None when the structure leaves no coordinate free (the ``odd`` family has no biases).
    """
    if structure == "full":
        return KappaTemplate(degree, shape.num_params)
    if structure not in KAPPA_STRUCTURES:
        raise ValueError(f"kappa_template must be one of {', '.join(KAPPA_STRUCTURES)}, "
                         f"got {structure!r}")
    free = shape.bias_indices("io" if structure == "io_biases" else "all")
    if not free:
        return None
    return KappaTemplate(degree, shape.num_params, free=free, structure=structure)
