"""Seeded, vectorised sampling of initial distributions (``values.Dist``).

Every sampler takes a ``numpy.random.Generator``; the same generator state
and the same request give the same samples.  No scipy: the truncated normal
is drawn by exact, vectorised rejection sampling (see
:func:`truncated_standard_normal`).

An *initial-distribution request* (:data:`Init`) is either one ``Dist`` (with
a row count) or a sequence of ``(dist, count)`` pairs whose rows are stacked
in order, so different rows of one batch may start from different
distributions (e.g. several task instances in one batch).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Union

import numpy as np

from spectrl_dsl.values import Dist, EnvDefault, Normal, Uniform

__all__ = [
    "Init",
    "DistributionError",
    "truncated_standard_normal",
    "sample",
    "sample_init",
    "init_parts",
]

Init = Union[Dist, Sequence[tuple[Dist, int]]]

#: ``default(n, rng) -> (n, d)``: an environment's own initial distribution.
DefaultSampler = Callable[[int, np.random.Generator], np.ndarray]

# Below this truncation (in standard deviations) a uniform proposal on
# [-c, c] is accepted more often than a normal proposal; either way the
# acceptance rate is at least 0.77, so the loop below ends after a few rounds.
_UNIFORM_PROPOSAL_BELOW = 1.2
_MAX_ROUNDS = 1000


class DistributionError(ValueError):
    """An initial distribution that cannot be sampled (bad shape, bad numbers)."""


def truncated_standard_normal(shape: tuple[int, ...], trunc: float,
                              rng: np.random.Generator) -> np.ndarray:
    """Samples of N(0, 1) conditioned on ``|x| <= trunc``, exactly, in float64.

    Vectorised rejection: for ``trunc < 1.2`` propose uniformly on
    ``[-trunc, trunc]`` and accept with probability ``exp(-x^2 / 2)``;
    otherwise propose N(0, 1) and accept ``|x| <= trunc``.  Only the rejected
    entries are redrawn; each round accepts at least 77% of them, so the
    bounded loop (1000 rounds) never runs out in practice.
    ``trunc = 0`` gives zeros; ``trunc = inf`` is the plain normal.
    """
    if not trunc >= 0:
        raise DistributionError(f"truncation must be >= 0, got {trunc}")
    n = int(shape) if isinstance(shape, (int, np.integer)) else math.prod(int(k) for k in shape)
    if trunc == 0 or n == 0:
        return np.zeros(shape)
    if np.isinf(trunc):
        return rng.standard_normal(shape)
    uniform = trunc < _UNIFORM_PROPOSAL_BELOW
    span = trunc - (-trunc)
    out = np.empty(n)
    todo = None   # the entries still to draw (None: all of them, in the first round)
    m = n
    for _ in range(_MAX_ROUNDS):
        if uniform:
            # rng.uniform(-trunc, trunc, m) then rng.random(m), as one draw: uniform is
            # low + (high - low) * random, on the same stream (the same bits).
            u = rng.random(2 * m)
            x = -trunc + span * u[:m]
            ok = u[m:] < np.exp(-0.5 * x * x)
        else:
            x = rng.standard_normal(m)
            ok = np.abs(x) <= trunc
        if todo is None:
            np.copyto(out, x, where=ok)
            todo = np.flatnonzero(~ok)
        else:
            out[todo[ok]] = x[ok]
            todo = todo[~ok]
        m = todo.size
        if m == 0:
            return out.reshape(shape)
    raise RuntimeError("truncated normal rejection sampling did not terminate")  # pragma: no cover


def _sample_uniform(dist: Uniform, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = np.asarray(dist.box.lo, dtype=np.float64)
    hi = np.asarray(dist.box.hi, dtype=np.float64)
    if lo.shape != hi.shape or np.any(hi < lo):
        raise DistributionError(f"uniform over a bad box {dist.box}")
    return rng.uniform(lo, hi, size=(n, lo.size))


def _sample_normal(dist: Normal, n: int, rng: np.random.Generator) -> np.ndarray:
    mean = np.asarray(dist.mean, dtype=np.float64)
    if not dist.std >= 0:
        raise DistributionError(f"normal std must be >= 0, got {dist.std}")
    return mean + dist.std * truncated_standard_normal((n, mean.size), dist.trunc, rng)


_SAMPLERS = {Uniform: _sample_uniform, Normal: _sample_normal}


def sample(dist: Dist, n: int, rng: np.random.Generator,
           default: DefaultSampler | None = None) -> np.ndarray:
    """``n`` samples of ``dist`` as an (n, d) float64 array.

    ``EnvDefault`` calls ``default(n, rng)`` (the environment's own reset
    distribution); without one it is an error.
    """
    if isinstance(dist, EnvDefault):
        if default is None:
            raise DistributionError("this environment has no default initial distribution")
        return np.asarray(default(n, rng), dtype=np.float64)
    try:
        sampler = _SAMPLERS[type(dist)]
    except KeyError:
        raise DistributionError(f"not a distribution: {dist!r}") from None
    return sampler(dist, n, rng)


def init_parts(init: Init, n: int | None) -> list[tuple[Dist, int]]:
    """Normalise an :data:`Init` to ``[(dist, count), ...]`` (checking ``n``)."""
    if isinstance(init, (Uniform, Normal, EnvDefault)):
        if n is None:
            raise DistributionError("a single initial distribution needs a row count n")
        parts = [(init, int(n))]
    else:
        parts = [(d, int(c)) for d, c in init]
        total = sum(c for _, c in parts)
        if n is not None and n != total:
            raise DistributionError(f"n = {n} but the (dist, count) pairs give {total} rows")
    if any(c < 0 for _, c in parts):
        raise DistributionError("row counts must be >= 0")
    return parts


def sample_init(init: Init, rng: np.random.Generator, n: int | None = None,
                default: DefaultSampler | None = None) -> np.ndarray:
    """Rows of all ``(dist, count)`` parts of ``init``, stacked in order: (n, d).

    Parts are drawn one after another from ``rng`` (one vectorised call per
    part), so the result is reproducible for a seed.  All parts must have the
    same dimension.
    """
    chunks = [sample(d, c, rng, default) for d, c in init_parts(init, n)]
    dims = {c.shape[1] for c in chunks if c.ndim == 2}
    if len(dims) > 1:
        raise DistributionError(f"initial distributions of different dimensions {sorted(dims)}")
    if not chunks:
        raise DistributionError("no initial distribution given")
    return np.concatenate(chunks, axis=0)
