"""Instance ``i``'s edge parameters ``Omega^i([pi_0])``, unrolled incrementally.

``KappaTemplate.unroll(base, kappa, [i])`` applies the template ``i`` times
from the base parameters, so evaluating instances ``0..n`` one at a time costs
``O(n^2)`` steps. :class:`IncrementalUnroll` keeps the last instance reached
and steps on from there: a run over increasing indices costs ``O(n)`` steps
in all (an index below the last one starts again from the base parameters).
It performs exactly the operations of ``KappaTemplate.unroll`` (the same
``step``, the same divergence test, zeros once diverged), so the parameters
are bit-identical to the per-instance unroll; once an unroll has diverged it
stays diverged and is not stepped any further.
"""

from __future__ import annotations

import torch

__all__ = ["IncrementalUnroll"]


class IncrementalUnroll:
    """``at(i) -> (params (P,), diverged)`` for one edge's base and kappa."""

    def __init__(self, template, base: torch.Tensor, kappa: torch.Tensor):
        self.template = template
        self.base = base
        self.kappa = kappa.unsqueeze(0)  # (1, m + 1, P): one candidate, as unroll takes it
        self._restart()

    def _restart(self) -> None:
        self.index = 0
        self.params = self.base.to(self.kappa.dtype).unsqueeze(0).clone()  # (1, P)
        self.diverged = False

    def at(self, i: int) -> tuple[torch.Tensor, bool]:
        i = int(i)
        if i < 0:
            raise ValueError("instance indices must be >= 0")
        if i < self.index:
            self._restart()
        t = self.template
        while self.index < i and not self.diverged:
            params = t.step(self.kappa, self.params)
            bad = bool((~torch.isfinite(params).all(dim=1) | (params.abs() > t.max_abs).any(dim=1))[0])
            self.params = torch.zeros_like(params) if bad else params
            self.diverged = bad
            self.index += 1
        if self.diverged:
            self.index = max(self.index, i)  # zeros from the step it diverged on
        return self.params[0].clone(), self.diverged
