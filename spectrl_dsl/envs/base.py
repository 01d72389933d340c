"""The batched-environment protocol every environment implements.

A batched environment simulates ``B`` independent copies at once.  States are
plain numpy arrays of shape ``(B, state_dim)`` (float64); the environment
object holds only constants and default parameters, so the same object steps
any batch, and a batch may mix instances: every physical parameter may be
given per row as an array of shape ``(B,)`` (a scalar means "every row").

    states = env.reset(rng, init, n)                 # (B, state_dim)
    states = env.step(states, actions, rng, params)  # actions in [-1, 1]^action_dim
    obs    = env.observe(states, params)             # (..., obs_dim), for policies
    q      = env.quantities(states, params)          # {"position": (..., 2), "obs": ...}

``observe`` and ``quantities`` accept any leading shape, e.g. a trajectory
``(B, T + 1, state_dim)``; per-row parameters then broadcast over time.
Randomness only comes from the ``numpy.random.Generator`` passed in.
Batched environments never terminate an episode: the horizon is the caller's.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Protocol, Union, runtime_checkable

import numpy as np

from spectrl_dsl import catalog
from spectrl_dsl.envs.distributions import Init, sample_init, truncated_standard_normal
from spectrl_dsl.values import EnvDefault

__all__ = [
    "EnvError",
    "EnvParameterError",
    "Params",
    "BatchedEnv",
    "BuiltinEnv",
    "suggest",
    "per_row",
    "InputEnv",
]

ParamValue = Union[float, np.ndarray]
#: Per-call parameters: name -> scalar or array of shape (B,).
Params = Mapping[str, "float | np.ndarray"]


class EnvError(ValueError):
    """An environment that cannot be made or run as asked."""


class EnvParameterError(EnvError):
    """A parameter the environment does not have (or a bad value for one).

    The message names the parameter, lists the ones the environment has and
    suggests the closest.
    """

    def __init__(self, env: str, name: str, known: tuple[str, ...], problem: str = ""):
        self.env, self.name, self.known = env, name, tuple(known)
        if problem:
            msg = f"parameter {name!r} of environment {env!r} {problem}"
        else:
            msg = f"environment {env!r} has no parameter {name!r}"
            close = suggest(name, self.known)
            if close:
                msg += f"; did you mean {close!r}?"
            msg += f" (its parameters: {', '.join(self.known) or 'none'})"
        super().__init__(msg)


def suggest(name: str, known: tuple[str, ...] | list[str]) -> str | None:
    """The closest known name to ``name`` (case-insensitive), or None."""
    lowered = {k.lower(): k for k in known}
    hits = difflib.get_close_matches(name.lower(), list(lowered), n=1, cutoff=0.6)
    return lowered[hits[0]] if hits else None


def per_row(value: ParamValue, states: np.ndarray) -> ParamValue:
    """A parameter shaped to broadcast against ``states[..., k]``.

    Scalars stay scalars; a (B,) array gets trailing axes for the extra
    leading dimensions of ``states`` (e.g. the time axis of a trajectory).
    """
    if type(value) is float or np.ndim(value) == 0:   # (a Python float: no numpy call)
        return value
    extra = states.ndim - 2
    return np.reshape(value, np.shape(value) + (1,) * extra) if extra > 0 else value


@runtime_checkable
class BatchedEnv(Protocol):
    """What the GenRL backend needs from an environment (see the module doc)."""

    name: str
    state_dim: int
    obs_dim: int
    action_dim: int
    param_names: tuple[str, ...]
    params: Mapping[str, float]

    def reset(self, rng: np.random.Generator, init: Init = EnvDefault(),
              n: int | None = None, params: Params | None = None) -> np.ndarray: ...

    def step(self, states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None,
             params: Params | None = None) -> np.ndarray: ...

    def observe(self, states: np.ndarray, params: Params | None = None) -> np.ndarray: ...

    def quantities(self, states: np.ndarray,
                   params: Params | None = None) -> dict[str, np.ndarray]: ...


class BuiltinEnv:
    """Shared machinery of the built-in environments: parameters and reset.

    Subclasses set ``name`` (a key of ``catalog.ENVIRONMENTS``) and
    ``state_dim``, and implement ``_default_init``, ``_from_init`` (an init
    sample, written in the catalog's init space, to states), ``step``,
    ``observe`` and ``quantities``.
    """

    name: str = ""
    state_dim: int = 0

    def __init__(self, params: Mapping[str, float] | None = None):
        sig = catalog.ENVIRONMENTS[self.name]
        self.signature = sig
        self.obs_dim = sig.obs_dim
        self.action_dim = sig.action_dim
        self.param_names = sig.param_names
        defaults = {p.name: float(p.default) for p in sig.params}
        for key, value in (params or {}).items():
            spec = sig.param(key)
            if spec is None:
                raise EnvParameterError(self.name, key, self.param_names)
            why = catalog.check_constraint(float(value), spec.constraint)
            if why:
                raise EnvParameterError(self.name, key, self.param_names, why)
            defaults[key] = float(value)
        self.params: dict[str, float] = defaults

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params})"

    # -- parameters
    def resolve(self, params: Params | None, n: int) -> dict[str, ParamValue]:
        """Defaults overridden by per-call ``params`` (scalars or (n,) arrays)."""
        if not params:
            return self.params
        out: dict[str, ParamValue] = dict(self.params)
        for key, value in params.items():
            if key not in out:
                raise EnvParameterError(self.name, key, self.param_names)
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim == 0:
                out[key] = float(arr)
            elif arr.shape == (n,):
                out[key] = arr
            else:
                raise EnvParameterError(self.name, key, self.param_names,
                                        f"has shape {arr.shape}; expected a scalar or ({n},)")
        return out

    # -- reset
    def reset(self, rng: np.random.Generator, init: Init = EnvDefault(),
              n: int | None = None, params: Params | None = None) -> np.ndarray:
        """States drawn from ``init`` (a Dist with ``n``, or (dist, count) pairs)."""
        samples = sample_init(init, rng, n, default=self._default_init_sampler(params))
        p = self.resolve(params, samples.shape[0])
        return self._from_init(samples, p)

    def step_noise(self, rng: np.random.Generator, n: int, steps: int,
                   params: Params | None = None) -> np.ndarray | None:
        """The random numbers ``steps`` calls of ``step`` on ``n`` rows use, drawn in one
        call, ``(steps, n, ...)``; ``step`` takes row ``t`` wrapped in ``PreDrawnNoise``.
        None: the dynamics draw nothing (the default)."""
        return None

    def _default_init_sampler(self, params):
        def default(n: int, rng: np.random.Generator) -> np.ndarray:
            return self._default_init(n, rng)
        return default

    def _default_init(self, n: int, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def _from_init(self, samples: np.ndarray, p: dict[str, ParamValue]) -> np.ndarray:
        """Init samples (already in state space unless overridden) to states."""
        if samples.shape[1] != self.state_dim:
            raise EnvError(f"{self.name}: an initial distribution of dimension "
                           f"{samples.shape[1]} does not fit states of dimension {self.state_dim}")
        return samples

    @staticmethod
    def _actions(actions: np.ndarray, n: int, dim: int) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64).reshape(n, dim)
        # = np.clip(a, -1, 1), NaN and -0 included, without its Python wrapper
        return np.minimum(np.maximum(a, -1.0), 1.0)


def frame_displacement(actions: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The displacement ``d_0 u + d_1 v`` of policy ``actions`` (clipped to [-1, 1]) along a
    frame's axes ``u``, ``v`` ``(..., 2)`` (genrl-ir's goal frame)."""
    d = np.asarray(actions, dtype=np.float64).reshape(np.shape(u))
    d = np.minimum(np.maximum(d, -1.0), 1.0)   # = np.clip, without its wrapper
    return d[..., :1] * u + d[..., 1:] * v


class PreDrawnNoise:
    """This step's random numbers, drawn beforehand by ``step_noise``: passed to ``step`` in
    place of the generator (evaluation draws an instance's whole noise in one call, so
    rollouts of many instances can be batched and still use each instance's own stream)."""

    __slots__ = ("z",)

    def __init__(self, z: np.ndarray):
        self.z = z


class PlanarNoise:
    """The 2-D step noise of the cars (car2d, inertia_car): two independent standard normals
    truncated at +-1 per row and step, scaled by the ``noise`` parameter in ``step``."""

    def _noise(self, rng, n: int) -> np.ndarray:
        """This step's truncated normals ``(n, 2)``: drawn beforehand, or from ``rng``."""
        if rng is None:
            raise ValueError(f"{self.name} with noise > 0 needs a random generator")
        return rng.z if isinstance(rng, PreDrawnNoise) else \
            truncated_standard_normal((n, 2), 1.0, rng)

    def step_noise(self, rng, n, steps, params=None):
        """``steps`` steps' truncated normals ``(steps, n, 2)`` in one call (None when the
        noise is 0): the distribution ``step`` draws from, not the same numbers (the
        rejection sampler's rounds run over all the draws at once)."""
        if not np.any(np.asarray(self.resolve(params, n)["noise"]) != 0):
            return None
        return truncated_standard_normal((steps, n, 2), 1.0, rng)


class InputEnv:
    """Base of the wrappers that give policies extra inputs through per-row parameters
    (``learn/baselines.py:IndexedEnv``, ``learn/observation.py:ObservedEnv``).

    ``own``: the parameter names the wrapper reads; every method but ``observe`` strips
    them and delegates, so dynamics, predicates and quantities are the wrapped
    environment's own. Attributes not defined here are the wrapped one's.
    """

    def __init__(self, env, own, obs_dim: int):
        self.env = env
        self._own = frozenset(own)
        self.obs_dim = int(obs_dim)

    def __getattr__(self, name):
        if name == "env":
            raise AttributeError(name)
        inner = getattr(self.env, name)
        if name == "step_noise":   # present exactly when the wrapped one has it
            return lambda rng, n, steps, params=None: inner(rng, n, steps, self._strip(params))
        return inner

    def _strip(self, params):
        if not params:
            return params
        inner = {k: v for k, v in params.items() if k not in self._own}
        return inner or None

    def step(self, states, actions, rng=None, params=None):
        return self.env.step(states, actions, rng, self._strip(params))

    def quantities(self, states, params=None):
        return self.env.quantities(states, self._strip(params))

    def reset(self, rng, init=None, n=None, params=None):
        if init is None:
            return self.env.reset(rng, n=n, params=self._strip(params))
        return self.env.reset(rng, init, n=n, params=self._strip(params))
