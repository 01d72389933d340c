"""Edge policies: an MLP stored as one flat parameter vector, evaluated in batches.

GenRL's kappa-polynomials act on the *flattened* parameters of an edge policy
(paper, eq. 1), and ARS perturbs that same flat vector, so the policy is never
an ``nn.Module``: a :class:`PolicyShape` says how a vector of length
``num_params`` is cut into layers, and :meth:`PolicyShape.forward` evaluates
``K`` parameter vectors on ``K x B`` observations in one call
(``torch.baddbmm`` per layer, no Python loop over candidates or states).

Layout of the flat vector, layer after layer: the weight matrix ``W`` of shape
``(out, in)`` in row-major order, then the bias ``b`` of shape ``(out,)``.
Two families (``PolicyShape.family``):

* ``mlp`` (the paper's, appendix "Implementation Level Details"): hidden
  layers ReLU, output tanh, every layer with a bias;
* ``odd``: no biases, tanh hidden and output layers, so ``pi(0) = 0`` and
  ``pi(-o) = -pi(o)``: a feedback law learned on one side of a target
  reverses on the other (the ``genrl-ir`` method; docs/algorithm.md). Its flat
  vector holds the weight matrices only.
* ``odd_relu``: the ``mlp`` layout and parameters ``g`` (ReLU hidden layers,
  biases, a linear last layer) read as ``pi(o) = tanh(g(o) - g(-o))``: odd like
  ``odd``, but piecewise linear inside the tanh, so it extrapolates linearly
  where ``odd``'s tanh hidden units saturate.

Either way actions lie in ``[-1, 1]^action_dim``.

Observations are normalised per dimension before the network
(:class:`ObsNormalizer`, ARS V2): running mean and standard deviation merged
from batch statistics (Chan et al.'s parallel form of Welford's algorithm),
updated by the trainer *between* ARS iterations and frozen while the
candidates of one iteration are evaluated.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["FAMILIES", "RULES", "PolicyShape", "PreparedPolicy", "RulePolicy", "ObsNormalizer",
           "EdgePolicy"]

#: Policy families: ``mlp`` (ReLU hidden layers, biases), ``odd`` (tanh, no biases) and
#: ``odd_relu`` (a ReLU MLP ``g`` with biases, made odd: ``tanh(g(o) - g(-o))``); and the
#: fixed rules of the zero-learning ``planner`` method (:data:`RULES`), which have no hidden
#: layers and one parameter, a gain fixed at 1 that nothing learns.
FAMILIES = ("mlp", "odd", "odd_relu", "rule_displacement", "rule_acceleration", "rule_jacobian")

#: The planner's rules, by family: what each reads (the genrl-ir observation it is given) and
#: the action it returns.
RULES = {
    "rule_displacement": "goal frame (|w|, 0): the displacement (min(|w|, 1), 0) toward the "
                         "waypoint w, up to full speed",
    "rule_acceleration": "(w, v): full acceleration along w",
    "rule_jacobian": "(w, t1, t2, l1, l2, max_step): the Jacobian-transpose step of the "
                     "two-link arm toward w, as a fraction of max_step",
}


@dataclass(frozen=True)
class PolicyShape:
    """The architecture of an edge policy: ``obs_dim -> hidden... -> action_dim``."""

    obs_dim: int
    action_dim: int
    hidden: tuple[int, ...] = (30, 30)
    family: str = "mlp"

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.family not in FAMILIES:
            raise ValueError(f"PolicyShape.family must be one of {', '.join(FAMILIES)}, "
                             f"got {self.family!r}")
        for name, value in (("obs_dim", self.obs_dim), ("action_dim", self.action_dim)):
            if int(value) != value or value < 1:
                raise ValueError(f"PolicyShape.{name} must be a positive integer, got {value!r}")
        if any(h < 1 for h in self.hidden):
            raise ValueError(f"PolicyShape.hidden widths must be positive, got {self.hidden!r}")
        if self.is_rule:
            need = {"rule_jacobian": 7}.get(self.family, 2)
            if self.hidden or self.action_dim != 2 or self.obs_dim < need:
                raise ValueError(f"the rule {self.family} has no hidden layers, 2 actions and "
                                 f"at least {need} observations")

    @property
    def is_rule(self) -> bool:
        """A fixed rule of the planner (:data:`RULES`), not a network."""
        return self.family in RULES

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """Widths from input to output, e.g. ``(2, 30, 30, 2)``."""
        return (self.obs_dim, *self.hidden, self.action_dim)

    @property
    def has_biases(self) -> bool:
        return self.family not in ("odd", *RULES)

    @property
    def centered_inputs(self) -> bool:
        """Whether observations are centred before the network (not for the odd families,
        whose symmetry is about the zero observation)."""
        return self.family == "mlp"

    @property
    def layers(self) -> tuple[tuple[int, int, int], ...]:
        """Per layer ``(offset, out, in)``: ``W`` occupies ``[offset, offset + out*in)``,
        then ``b`` the next ``out`` entries (none in the ``odd`` family)."""
        if self.is_rule:
            return ()
        out, offset = [], 0
        sizes = self.layer_sizes
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            out.append((offset, fan_out, fan_in))
            offset += fan_out * fan_in + (fan_out if self.has_biases else 0)
        return tuple(out)

    @property
    def num_params(self) -> int:
        if self.is_rule:
            return 1   # the gain
        sizes = self.layer_sizes
        bias = 1 if self.has_biases else 0
        return sum(o * i + bias * o for i, o in zip(sizes[:-1], sizes[1:]))

    def bias_indices(self, which: str = "all") -> tuple[int, ...]:
        """Flat indices of the biases: ``all`` layers', or ``io`` (the first and the
        output layer's). Empty in the ``odd`` family."""
        if not self.has_biases:
            return ()
        layers = self.layers
        chosen = layers if which == "all" else (layers[0], layers[-1]) if len(layers) > 1 else layers
        if which not in ("all", "io"):
            raise ValueError(f"bias_indices: 'all' or 'io', got {which!r}")
        out: list[int] = []
        for offset, fan_out, fan_in in chosen:
            start = offset + fan_out * fan_in
            out.extend(range(start, start + fan_out))
        return tuple(out)

    # -- (un)flattening -------------------------------------------------------------

    def unflatten(self, params: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """``(..., P)`` -> per layer ``(W (..., out, in), b (..., out))`` (views, no copy)."""
        self._check_params(params)
        lead = params.shape[:-1]
        result = []
        for offset, fan_out, fan_in in self.layers:
            w = params[..., offset:offset + fan_out * fan_in].reshape(*lead, fan_out, fan_in)
            if self.has_biases:
                b = params[..., offset + fan_out * fan_in:offset + fan_out * fan_in + fan_out]
            else:
                b = params.new_zeros(*lead, fan_out)
            result.append((w, b))
        return result

    def flatten(self, layers: Sequence[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
        """Inverse of :meth:`unflatten`: per layer ``(W, b)`` with any common leading shape."""
        if len(layers) != len(self.layers):
            raise ValueError(f"expected {len(self.layers)} layers, got {len(layers)}")
        parts = []
        for (w, b), (_, fan_out, fan_in) in zip(layers, self.layers):
            if tuple(w.shape[-2:]) != (fan_out, fan_in) or b.shape[-1] != fan_out:
                raise ValueError(
                    f"layer shapes {tuple(w.shape)}, {tuple(b.shape)} do not match "
                    f"({fan_out}, {fan_in}) and ({fan_out},)")
            parts.append(w.reshape(*w.shape[:-2], fan_out * fan_in))
            if self.has_biases:
                parts.append(b)
        return torch.cat(parts, dim=-1)

    def init_params(self, generator: torch.Generator, dtype: torch.dtype = torch.float32,
                    scale: float = 1.0) -> torch.Tensor:
        """A seeded initial parameter vector ``(P,)``.

        Every weight and bias of a layer with fan-in ``n`` is drawn from
        ``U(-scale/sqrt(n), scale/sqrt(n))``, torch's default for ``nn.Linear``.
        (The ARS reference starts its *linear* policies at zero; an MLP started
        at zero has a flat landscape to first order, hence the random start.)
        """
        if self.is_rule:
            return torch.ones(1, dtype=dtype)
        parts = []
        for _, fan_out, fan_in in self.layers:
            bound = scale / math.sqrt(fan_in)
            n = fan_out * fan_in + (fan_out if self.has_biases else 0)
            parts.append((torch.rand(n, generator=generator, dtype=dtype) * 2 - 1) * bound)
        return torch.cat(parts)

    # -- evaluation -------------------------------------------------------------------

    def forward(self, params: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Actions of ``K`` policies on ``K x B`` observations.

        ``params``: ``(K, P)``; ``obs``: ``(K, B, obs_dim)`` (or ``(B, obs_dim)``,
        shared by all ``K``). Returns ``(K, B, action_dim)`` in ``[-1, 1]``.
        A single policy may be given as ``params (P,)`` with ``obs (B, obs_dim)``;
        the result is then ``(B, action_dim)``. The same as
        ``self.prepare(params)(obs)``; a caller that evaluates the same parameters on
        many batches (a rollout, step after step) prepares them once.
        """
        return self.prepare(params)(obs)

    def prepare(self, params: torch.Tensor, groups: int = 1) -> "PreparedPolicy":
        """``params (K, P)`` (or ``(P,)``) cut into the layer tensors :meth:`forward` multiplies
        by, once, for a caller that evaluates the same parameters on many batches (a
        rollout, step after step); see :class:`PreparedPolicy`.

        ``groups = m > 1``: policy ``k`` acts on ``m`` groups of rows, as ``K * m`` policies
        (each repeated ``m`` times, ``params.repeat_interleave(m, 0)``) would, each on its own
        group: the prepared policy takes ``obs (K, m * R, obs_dim)`` and returns, bit for bit,
        what the repeated policies give on ``obs.reshape(K * m, R, obs_dim)`` (a softmin over
        instances evaluates one candidate on every instance's rows)."""
        single = params.dim() == 1
        if single:
            params = params.unsqueeze(0)
        if params.dim() != 2:
            raise ValueError(f"params must be (K, P) or (P,), got {tuple(params.shape)}")
        if int(groups) != groups or groups < 1 or (single and groups > 1):
            raise ValueError(f"groups must be a positive integer (1 for one policy), got {groups!r}")
        self._check_params(params)
        if self.is_rule:
            return RulePolicy(self, params, single)
        return PreparedPolicy(self, params, single, int(groups))

    # -- plain data ---------------------------------------------------------------------

    def to_dict(self) -> dict:
        if self.is_rule:
            return {"kind": self.family, "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                    "hidden": [], "rule": RULES[self.family], "num_params": 1,
                    "layout": "one gain (1: the rule as written); nothing learned"}
        if self.family == "odd_relu":
            return {"kind": "odd_relu", "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                    "hidden": list(self.hidden), "hidden_activation": "relu",
                    "output_activation": "tanh(g(o) - g(-o))", "num_params": self.num_params,
                    "layout": "per layer: W (out, in) row-major, then b (out)"}
        if self.has_biases:
            return {"kind": "mlp", "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                    "hidden": list(self.hidden), "hidden_activation": "relu",
                    "output_activation": "tanh", "num_params": self.num_params,
                    "layout": "per layer: W (out, in) row-major, then b (out)"}
        return {"kind": self.family, "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "hidden": list(self.hidden), "hidden_activation": "tanh",
                "output_activation": "tanh", "num_params": self.num_params,
                "layout": "per layer: W (out, in) row-major; no biases"}

    @classmethod
    def from_dict(cls, data: Mapping) -> "PolicyShape":
        kind = data.get("kind", "mlp")
        if kind not in FAMILIES:
            raise ValueError(f"unknown policy kind {kind!r}")
        shape = cls(int(data["obs_dim"]), int(data["action_dim"]),
                    tuple(int(h) for h in data["hidden"]), family=kind)
        if "num_params" in data and int(data["num_params"]) != shape.num_params:
            raise ValueError(f"num_params {data['num_params']} does not match the architecture "
                             f"({shape.num_params})")
        return shape

    def _check_params(self, params: torch.Tensor) -> None:
        if params.shape[-1] != self.num_params:
            raise ValueError(f"expected {self.num_params} parameters in the last dimension, "
                             f"got {params.shape[-1]}")


#: torch's batched products (``bmm_out_or_baddbmm_`` in ATen) run their own scalar loop,
#: not BLAS, when ``in * rows * out`` is below this.
_SCALAR_LOOP_BELOW = 400
#: Up to this fan-in, :class:`PreparedPolicy` replaces that scalar loop by elementwise
#: products and sums in the loop's own order (the same bits, ~2x faster for car2d's 2 inputs).
_ELEMENTWISE_FAN_IN = 2
#: Where a contiguous ``W^T`` is tried for BLAS (faster than the transposed view): fan-in
#: <= 40, fan-out >= 12, >= 2 rows per policy. On the earlier rounds' machine every such
#: shape up to fan-out 256 and 2,000 rows gave the view's bits; on an AMD EPYC with AVX2
#: (the same torch and MKL) 2 rows did not. MKL picks its kernel by size, layout and CPU,
#: so the layout is used only where :func:`_blas_agrees` finds the view's bits on this
#: machine.
_CONTIGUOUS_FAN_IN_MAX, _CONTIGUOUS_FAN_OUT_MIN, _CONTIGUOUS_ROWS_MIN = 40, 12, 2

#: Grouped evaluation (``PolicyShape.prepare(groups=m)``) multiplies a layer by BLAS over all of
#: a policy's groups at once only for a contiguous ``W^T`` and a fan-in of at least 2 (with
#: fan-in 1 and one policy torch takes another path for one of them), and only where
#: :func:`_blas_agrees` finds that the rows' product gives each group's own bits.
_GROUPED_FAN_IN_MIN = 2

#: ``-0.0`` as float32 bits read as an int32.
_NEGATIVE_ZERO_BITS = -2 ** 31


def _has_negative_zero(t: torch.Tensor) -> bool:
    if t.dtype == torch.float32:   # one comparison of the bits
        return bool((t.view(torch.int32) == _NEGATIVE_ZERO_BITS).any())
    return bool((torch.signbit(t) & (t == 0)).any())


def _probes(k: int, rows: int, fan_in: int, num_params: int, dtype: torch.dtype):
    """The two random draws a layer's check runs on: ``k`` parameter vectors and
    ``(k, rows, fan_in)`` inputs, the second with zeros of both signs (where a kernel adds
    a product to +0 first), from a generator of their own, so no random stream moves:
    where two products run the same kernel the bits agree on every input, where they do
    not they differ on almost every random one, or in the sign of a zero."""
    g = torch.Generator().manual_seed(14)
    for zeros in (False, True):
        params = torch.randn(k, num_params, generator=g, dtype=dtype)
        h = torch.randn(k, rows, fan_in, generator=g, dtype=dtype)
        if zeros:
            for t in (params, h):
                t[t.abs() < 0.3] = 0.0
                t[(t > 0.3) & (t < 0.6)] = -0.0
        yield params, h


def _plain_layer(params: torch.Tensor, h: torch.Tensor, offset: int, fan_out: int, fan_in: int,
                 bias: bool, w: torch.Tensor | None = None) -> torch.Tensor:
    """The layer at ``offset`` as the flat layout reads: ``torch.baddbmm`` (``bmm`` without
    biases) on the transposed view of ``params`` (or on ``w``, another layout of it)."""
    end = offset + fan_out * fan_in
    if w is None:
        w = params[:, offset:end].reshape(params.shape[0], fan_out, fan_in).transpose(1, 2)
    return torch.baddbmm(params[:, end:end + fan_out].unsqueeze(1), h, w) if bias \
        else torch.bmm(h, w)


def _same_bits(a: torch.Tensor, b: torch.Tensor) -> bool:
    bits = torch.int32 if a.dtype == torch.float32 else torch.int64
    return torch.equal(a.reshape(-1).view(bits), b.reshape(-1).view(bits))


@functools.lru_cache(maxsize=1024)
def _blas_agrees(k: int, groups: int, rows: int, fan_in: int, fan_out: int, num_params: int,
                 offset: int, bias: bool, dtype: torch.dtype, threads: int) -> bool:
    """Whether BLAS on a contiguous ``W^T`` over all ``groups * rows`` rows of ``k``
    policies gives the bits of the plain products (the transposed view of the flat
    vector, on each group's own rows by the repeated policies) for a layer of these sizes
    at ``offset`` in ``num_params`` parameters, on this machine and thread count. Checked
    once per sizes on two random draws (:func:`_probes`)."""
    if dtype not in (torch.float32, torch.float64):
        return False
    for params, h in _probes(k, groups * rows, fan_in, num_params, dtype):
        end = offset + fan_out * fan_in
        w = params[:, offset:end].reshape(k, fan_out, fan_in).transpose(1, 2).contiguous()
        fast = _plain_layer(params, h, offset, fan_out, fan_in, bias, w)
        repeated = params.repeat_interleave(groups, 0) if groups > 1 else params
        plain = _plain_layer(repeated, h.reshape(k * groups, rows, fan_in), offset, fan_out,
                             fan_in, bias)
        if not _same_bits(fast, plain):
            return False
    return True


@functools.lru_cache(maxsize=64)
def _transpose_index(offset: int, fan_out: int, fan_in: int) -> torch.Tensor:
    """Flat indices of ``W^T`` (``(in, out)``, row-major) for a layer at ``offset``."""
    return offset + torch.arange(fan_out * fan_in).reshape(fan_out, fan_in).t().reshape(-1)


class RulePolicy:
    """A planner's fixed rule (:data:`RULES`) as a policy: ``K`` gains ``(K, 1)`` on
    observations ``(K, B, obs_dim)`` or ``(B, obs_dim)`` (one policy: ``(B, obs_dim)``),
    actions in [-1, 1]: the rule's action times the gain, clipped."""

    def __init__(self, shape: PolicyShape, params: torch.Tensor, single: bool):
        self.shape, self.params, self.single, self.k = shape, params, single, params.shape[0]

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        obs = torch.as_tensor(obs)
        if self.single:
            obs = obs.unsqueeze(0)
        elif obs.dim() == 2:
            obs = obs.unsqueeze(0).expand(self.k, -1, -1)
        if obs.dim() != 3 or obs.shape[0] != self.k or obs.shape[2] != self.shape.obs_dim:
            raise ValueError(f"obs must be (K={self.k}, B, obs_dim={self.shape.obs_dim}), "
                             f"got {tuple(obs.shape)}")
        h = obs.to(self.params.dtype)
        w = h[..., 0:2]
        if self.shape.family == "rule_displacement":
            out = torch.stack([h[..., 0].clamp(-1.0, 1.0), torch.zeros_like(h[..., 0])], dim=-1)
        elif self.shape.family == "rule_acceleration":
            out = w / w.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        else:  # rule_jacobian: (w, t1, t2, l1, l2, max_step)
            t1, t2, l1, l2, step = (h[..., k] for k in range(2, 7))
            s1, c1 = torch.sin(t1), torch.cos(t1)
            s12, c12 = torch.sin(t1 + t2), torch.cos(t1 + t2)
            # J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]; d = J^T w
            d1 = (-l1 * s1 - l2 * s12) * w[..., 0] + (l1 * c1 + l2 * c12) * w[..., 1]
            d2 = -l2 * s12 * w[..., 0] + l2 * c12 * w[..., 1]
            # the step along J^T w that best moves the end effector by w (Buss, 2004)
            jx = (-l1 * s1 - l2 * s12) * d1 - l2 * s12 * d2
            jy = (l1 * c1 + l2 * c12) * d1 + l2 * c12 * d2
            jj = jx * jx + jy * jy
            alpha = torch.where(jj > 1e-18, (w[..., 0] * jx + w[..., 1] * jy)
                                / jj.clamp_min(1e-18), torch.zeros_like(jj))
            out = torch.stack([alpha * d1, alpha * d2], dim=-1) / step.clamp_min(1e-12).unsqueeze(-1)
        out = (out * self.params[:, None, 0:1]).clamp(-1.0, 1.0)
        return out[0] if self.single else out


class PreparedPolicy:
    """``K`` edge policies with their layer tensors laid out for the batched products
    (:meth:`PolicyShape.prepare`); calling it on observations is :meth:`PolicyShape.forward`,
    bit for bit.

    Every layer is ``h (K, B, in) @ W^T (K, in, out) + b (K, 1, out)`` by
    ``torch.baddbmm`` (``torch.bmm`` without biases), as the flat layout reads, each
    layer in the layout that is fastest for the kernel torch picks (by size) and gives
    the same bits: for BLAS (``in * B * out >= 400``) a contiguous ``W^T`` (made once,
    on first use; ~2.5x faster than the transposed view of the flat vector for the
    30 x 30 layer) within ``_CONTIGUOUS_*`` wherever :func:`_blas_agrees` finds, on this
    machine, that BLAS gives it the view's bits, the view elsewhere; for torch's scalar
    loop the view (unit stride along ``in``), or, for fan-in <= 2, the loop's own
    arithmetic done elementwise: ``acc = 0; acc += h_k * w_k`` in order, then ``b + acc``.
    ``tests/learn/test_edge_policy.py`` checks the bits against the plain products.
    """

    __slots__ = ("shape", "k", "single", "groups", "params", "views", "biases", "_plans",
                 "_tensors", "_repeated", "_forwards")

    def __init__(self, shape: PolicyShape, params: torch.Tensor, single: bool, groups: int = 1):
        self.shape, self.params, self.single, self.groups = shape, params, single, groups
        self._repeated: PreparedPolicy | None = None   # the K * groups policies, when needed
        k = self.k = params.shape[0]
        views, biases = [], []
        for offset, fan_out, fan_in in shape.layers:
            w = params[:, offset:offset + fan_out * fan_in].reshape(k, fan_out, fan_in)
            views.append(w.transpose(1, 2))
            if shape.has_biases:
                end = offset + fan_out * fan_in
                biases.append(params[:, end:end + fan_out].unsqueeze(1))
            else:
                biases.append(None)
        self.views, self.biases = tuple(views), tuple(biases)
        self._plans: dict[int, tuple] = {}      # rows per policy -> one product per layer
        # obs shapes checked once -> the whole forward (a rollout calls it every step with
        # the same shape: the checks and the plan's lookup run on its first step only)
        self._forwards: dict[torch.Size, object] = {}
        self._tensors: dict[tuple, object] = {}  # the layouts made so far, by layer

    def _layout(self, index: int, kind: str):
        key = (index, kind)
        if key not in self._tensors:
            offset, fan_out, fan_in = self.shape.layers[index]
            if kind == "contiguous":
                w = self.params.index_select(1, _transpose_index(offset, fan_out, fan_in))
                self._tensors[key] = w.view(self.k, fan_in, fan_out)
            else:  # "rows": W^T's rows (K, 1, out), one per input
                view = self.views[index]
                self._tensors[key] = tuple(view[:, j:j + 1, :].contiguous() for j in range(fan_in))
        return self._tensors[key]

    def _kind(self, index: int, rows: int) -> str:
        """How layer ``index`` multiplies ``rows`` rows per policy: ``contiguous`` or ``view``
        (BLAS on that layout of ``W^T``), ``loop`` (torch's scalar loop) or ``elementwise``."""
        view = self.views[index]
        fan_in, fan_out = view.shape[1], view.shape[2]
        if fan_in * rows * fan_out >= _SCALAR_LOOP_BELOW:
            faster = (fan_in <= _CONTIGUOUS_FAN_IN_MAX and fan_out >= _CONTIGUOUS_FAN_OUT_MIN
                      and rows >= _CONTIGUOUS_ROWS_MIN)
            return "contiguous" if faster and self._blas_agrees(index, 1, rows) else "view"
        return "loop" if fan_in > _ELEMENTWISE_FAN_IN else "elementwise"

    def _blas_agrees(self, index: int, groups: int, rows: int) -> bool:
        offset, fan_out, fan_in = self.shape.layers[index]
        return _blas_agrees(self.k, groups, rows, fan_in, fan_out, self.shape.num_params, offset,
                            self.shape.has_biases, self.params.dtype, torch.get_num_threads())

    def _product(self, index: int, rows: int):
        """Layer ``index``'s ``h -> h @ W^T + b`` for ``rows`` rows per policy."""
        view, b = self.views[index], self.biases[index]
        fan_in = view.shape[1]
        kind = self._kind(index, rows)
        if kind == "contiguous":   # checked for contiguous rows: others take the view
            return self._contiguous_product(index)
        if kind != "elementwise":
            w = view
        else:
            w_rows = self._layout(index, "rows")
            # The loop starts from +0, so its sum is never -0 and is the sum from the first
            # product plus +0. With biases, ``b + sum`` is the same either way unless a bias
            # is -0 (``b + -0 = b`` for every other b), so the +0 is added only then.
            plus_zero = b is None or _has_negative_zero(b)

            def elementwise(h):
                acc = h[..., 0:1] * w_rows[0]
                for j in range(1, fan_in):
                    acc += h[..., j:j + 1] * w_rows[j]
                if plus_zero:
                    acc += 0.0
                return acc if b is None else acc.add_(b)
            return elementwise
        product = (lambda h: torch.bmm(h, w)) if b is None else (lambda h: torch.baddbmm(b, h, w))
        return product   # view: BLAS; loop: torch's scalar loop

    def _contiguous_product(self, index: int):
        """Layer ``index`` by BLAS on the contiguous ``W^T`` (made on first use: where the
        chain layer runs, never), on the transposed view for rows that are not contiguous."""
        view, b = self.views[index], self.biases[index]

        def blas(h):
            w = self._layout(index, "contiguous") if h.is_contiguous() else view
            return torch.bmm(h, w) if b is None else torch.baddbmm(b, h, w)
        return blas

    def _plan(self, rows: int) -> tuple:
        """The products of every layer for ``rows`` rows per policy (grouped: per group)."""
        plan = self._plans.get(rows)
        if plan is None:
            if self.groups == 1:
                plan = tuple(self._product(i, rows) for i in range(len(self.views)))
            else:
                plan = tuple(self._grouped_product(i, rows) for i in range(len(self.views)))
            self._plans[rows] = plan
        return plan

    def _repeated_policies(self) -> "PreparedPolicy":
        """The ``K * groups`` policies the grouped ones stand for (made on first use)."""
        if self._repeated is None:
            self._repeated = PreparedPolicy(self.shape, self.params.repeat_interleave(self.groups, 0),
                                            False)
        return self._repeated

    def _grouped_product(self, index: int, rows: int):
        """Layer ``index`` on ``(K, groups * rows, in)`` with the bits of each group's own
        product: on all the rows at once where that is the same (elementwise, or BLAS within
        ``_GROUPED_FAN_IN_MIN``), else group by group by the repeated policies (made on
        first use). BLAS over all rows was checked for contiguous rows: others go group by
        group."""
        kind = self._kind(index, rows)
        if kind == "elementwise":
            return self._product(index, rows)
        k, m = self.k, self.groups

        @functools.cache
        def product():
            return self._repeated_policies()._product(index, rows)

        def by_group(h):
            return product()(h.reshape(k * m, rows, h.shape[-1])).reshape(k, m * rows, -1)
        grouped = by_group
        if (kind == "contiguous" and self.views[index].shape[1] >= _GROUPED_FAN_IN_MIN
                and self._blas_agrees(index, m, rows)):
            together = self._contiguous_product(index)   # all rows at once, by BLAS itself
            grouped = lambda h: together(h) if h.is_contiguous() else by_group(h)  # noqa: E731
        return grouped

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        forward = self._forwards.get(obs.shape)
        if forward is not None and obs.dtype == self.params.dtype:
            return forward(obs)
        shape, k = self.shape, self.k
        if self.single:
            if obs.dim() != 2:
                raise ValueError(f"one policy (P,) needs obs of shape (B, obs_dim), got {tuple(obs.shape)}")
            obs = obs.unsqueeze(0)
        elif obs.dim() == 2:
            obs = obs.unsqueeze(0).expand(k, -1, -1)
        if obs.dim() != 3 or obs.shape[0] != k or obs.shape[2] != shape.obs_dim:
            raise ValueError(
                f"obs must be (K={k}, B, obs_dim={shape.obs_dim}), got {tuple(obs.shape)}")
        h = obs.to(self.params.dtype)
        rows = h.shape[1]
        if self.groups > 1:
            if rows % self.groups:
                raise ValueError(f"{rows} rows per policy are not {self.groups} groups of equal size")
            rows //= self.groups
            if shape.family == "odd_relu":   # its [h, -h] rows are per group: run the groups as policies
                out = self._repeated_policies()(h.reshape(k * self.groups, rows, -1))
                return out.reshape(k, self.groups * rows, -1)
        if shape.family == "odd_relu":
            n = h.shape[1]
            h = torch.cat([h, -h], dim=1)
            *hidden_layers, last = self._plan(2 * n)
            for product in hidden_layers:
                h = torch.relu_(product(h))
            h = last(h)
            h = torch.tanh(h[:, :n] - h[:, n:])
            return h[0] if self.single else h
        *hidden_layers, last = self._plan(rows)
        hidden = torch.relu_ if shape.has_biases else torch.tanh_   # on the products' own outputs

        def forward(h):
            for product in hidden_layers:
                h = hidden(product(h))
            return torch.tanh_(last(h))
        if not self.single and self.groups == 1 and obs.dtype == self.params.dtype:
            self._forwards[obs.shape] = forward
        h = forward(h)
        return h[0] if self.single else h


class ObsNormalizer:
    """Per-dimension running mean / standard deviation of observations.

    State: ``count`` (a 0-d float64 tensor), ``mean`` and ``m2`` (sum of squared
    deviations), both ``(dim,)`` float64. :meth:`update` merges a batch's own
    statistics in one vectorised step (Chan et al.): with batch count ``n_b``,
    mean ``mu_b`` and ``M2_b``, ``delta = mu_b - mu``,
    ``mu += delta * n_b / n``, ``M2 += M2_b + delta^2 * n_a * n_b / n``.

    ``std`` is the sample standard deviation (``M2 / (n - 1)``, as the ARS
    reference's RunningStat); it is 1 while fewer than two observations were
    seen, and a dimension whose variance is below ``min_var`` (a constant
    observation) gets std 1, so it is only centred and never blown up by a
    division by ~0. Normalising never changes the state: the statistics are
    frozen during evaluation and only :meth:`update` moves them.

    ``centered=False`` (the ``odd`` policy family) scales without centring:
    ``obs / rms`` with ``rms = sqrt(var + mean^2)``, so the zero observation stays
    zero and ``-obs`` maps to ``-(obs / rms)``.
    """

    def __init__(self, dim: int, min_var: float = 1e-8, centered: bool = True):
        if dim < 1:
            raise ValueError(f"ObsNormalizer dim must be positive, got {dim}")
        self.dim = int(dim)
        self.min_var = float(min_var)
        self.centered = bool(centered)
        self.count = torch.zeros((), dtype=torch.float64)
        self.mean = torch.zeros(self.dim, dtype=torch.float64)
        self.m2 = torch.zeros(self.dim, dtype=torch.float64)

    def update(self, batch: torch.Tensor) -> None:
        """Merge the observations ``(..., dim)`` of a batch (non-finite rows are ignored)."""
        x = torch.as_tensor(batch, dtype=torch.float64).reshape(-1, self.dim)
        # A finite mean means every entry is finite (a NaN or an inf makes its column's
        # NaN or inf): the usual batch is then used as it is, without the row mask and its
        # copy (a column whose sum overflows takes the masked path and keeps every row).
        mean_b = x.mean(dim=0) if x.shape[0] else None
        if mean_b is None or not np.isfinite(mean_b.numpy()).all():   # (numpy's test: faster)
            x = x[torch.isfinite(x).all(dim=1)]
            if x.shape[0] == 0:
                return
            mean_b = x.mean(dim=0)
        n_b = x.shape[0]
        deviations = torch.sub(x, mean_b)          # (x - mean_b) ** 2, squared in place
        m2_b = deviations.mul_(deviations).sum(dim=0)
        n_a = self.count
        n = n_a + n_b
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n_b / n)
        self.m2 = self.m2 + m2_b + delta ** 2 * (n_a * n_b / n)
        self.count = n

    def merge(self, other: "ObsNormalizer") -> None:
        """Merge another normaliser's statistics (e.g. from a parallel worker)."""
        if other.dim != self.dim:
            raise ValueError(f"cannot merge normalisers of dims {self.dim} and {other.dim}")
        if other.count == 0:
            return
        n_a, n_b = self.count, other.count
        n = n_a + n_b
        delta = other.mean - self.mean
        self.mean = self.mean + delta * (n_b / n)
        self.m2 = self.m2 + other.m2 + delta ** 2 * (n_a * n_b / n)
        self.count = n

    @property
    def std(self) -> torch.Tensor:
        """The divisor: the sample std (centred), or the root mean square (not centred)."""
        if self.count < 2:
            return torch.ones(self.dim, dtype=torch.float64)
        var = self.m2 / (self.count - 1)
        if not self.centered:
            var = var + self.mean ** 2
        return torch.where(var < self.min_var, torch.ones_like(var), var.sqrt())

    @property
    def offset(self) -> torch.Tensor:
        """What is subtracted: the mean (centred), or zero."""
        return self.mean if self.centered else torch.zeros_like(self.mean)

    def normalize(self, obs: torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """``(obs - offset) / std`` per dimension, in ``dtype``."""
        obs = torch.as_tensor(obs)
        return ((obs.to(torch.float64) - self.offset) / self.std).to(dtype)

    def frozen(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Copies of ``(offset, std)``: the statistics an evaluation uses."""
        return self.offset.clone(), self.std.clone()

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"count": self.count.clone(), "mean": self.mean.clone(), "m2": self.m2.clone()}

    @classmethod
    def from_state_dict(cls, state: Mapping[str, torch.Tensor], min_var: float = 1e-8,
                        centered: bool = True) -> "ObsNormalizer":
        mean = torch.as_tensor(state["mean"], dtype=torch.float64)
        norm = cls(mean.shape[0], min_var=min_var, centered=centered)
        norm.mean = mean.clone()
        norm.m2 = torch.as_tensor(state["m2"], dtype=torch.float64).clone()
        norm.count = torch.as_tensor(state["count"], dtype=torch.float64).reshape(()).clone()
        if norm.m2.shape != norm.mean.shape:
            raise ValueError("normaliser state: mean and m2 have different shapes")
        return norm

    def copy(self) -> "ObsNormalizer":
        """An independent copy (its own tensors; made directly, ARS copies one per
        iteration)."""
        other = object.__new__(ObsNormalizer)
        other.dim, other.min_var, other.centered = self.dim, self.min_var, self.centered
        other.count, other.mean, other.m2 = self.count.clone(), self.mean.clone(), self.m2.clone()
        return other


class EdgePolicy:
    """A runnable edge policy: architecture, one parameter vector, frozen normalisation.

    ``policy(obs)`` maps ``(B, obs_dim)`` (numpy or torch) to actions
    ``(B, action_dim)`` as a float32 tensor.
    """

    def __init__(self, shape: PolicyShape, params: torch.Tensor,
                 mean: torch.Tensor | None = None, std: torch.Tensor | None = None):
        params = torch.as_tensor(params, dtype=torch.float32)
        if params.shape != (shape.num_params,):
            raise ValueError(f"EdgePolicy params must be ({shape.num_params},), got {tuple(params.shape)}")
        self.shape = shape
        self.params = params.clone()
        self.mean = (torch.zeros(shape.obs_dim, dtype=torch.float64) if mean is None
                     else torch.as_tensor(mean, dtype=torch.float64).clone())
        self.std = (torch.ones(shape.obs_dim, dtype=torch.float64) if std is None
                    else torch.as_tensor(std, dtype=torch.float64).clone())

    def __call__(self, obs) -> torch.Tensor:
        x = torch.as_tensor(obs, dtype=torch.float64)
        squeeze = x.dim() == 1
        if squeeze:
            x = x.unsqueeze(0)
        x = ((x - self.mean) / self.std).to(torch.float32)
        with torch.no_grad():
            act = self.shape.forward(self.params, x)
        return act[0] if squeeze else act
