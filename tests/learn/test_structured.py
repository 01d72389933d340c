"""Structured kappa templates, the odd policy family, the unscaled normaliser and the
IR-informed observation (docs/algorithm.md, "Kappa templates" and "genrl-ir")."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spectrl_dsl.learn.kappa import KappaTemplate, kappa_penalty, structured_template
from spectrl_dsl.learn.policy import ObsNormalizer, PolicyShape


@pytest.mark.parametrize("structure", ["full", "io_biases", "biases"])
def test_structured_unroll_equals_the_closed_form(structure):
    """Free coordinates follow the linear template's closed form
    ``p_i = k1^i p_0 + k0 (k1^i - 1) / (k1 - 1)``; every other coordinate keeps the base value."""
    shape = PolicyShape(2, 2, (3, 4))
    template = structured_template(structure, 1, shape)
    gen = torch.Generator().manual_seed(0)
    base = torch.randn(shape.num_params, generator=gen, dtype=torch.float64)
    flat = template.flatten(template.identity(dtype=torch.float64))
    flat = flat + 0.1 * torch.randn(flat.shape, generator=gen, dtype=torch.float64)
    kappa = template.reshape(flat)
    out = template.unroll(base, kappa, [0, 1, 3, 6]).params[0]
    k0, k1 = kappa[0], kappa[1]
    for row, i in enumerate([0, 1, 3, 6]):
        closed = k1 ** i * base + k0 * (k1 ** i - 1) / (k1 - 1)
        closed = torch.where(k1 == 1, base + i * k0, closed)
        assert torch.allclose(out[row], closed, atol=1e-9)
    free = set(range(shape.num_params)) if template.free is None else set(template.free)
    fixed = [k for k in range(shape.num_params) if k not in free]
    assert torch.equal(out[:, fixed], base[fixed].expand(4, -1))
    if structure != "full":
        assert len(free) < shape.num_params
        moved = (out[-1] - base).abs() > 0
        assert set(torch.nonzero(moved).flatten().tolist()) <= free


def test_structures_pick_the_documented_coordinates():
    shape = PolicyShape(2, 3, (4, 5))   # layers 2->4, 4->5, 5->3
    io = structured_template("io_biases", 1, shape)
    biases = structured_template("biases", 1, shape)
    assert io.n_free == 4 + 3 and biases.n_free == 4 + 5 + 3
    assert io.flat_size == 2 * io.n_free
    # the first layer's biases follow its weights: indices 8..11
    assert io.free[:4] == (8, 9, 10, 11)
    assert structured_template("full", 1, shape).free is None
    assert structured_template("io_biases", 1, PolicyShape(2, 2, (4,), family="odd")) is None
    with pytest.raises(ValueError):
        structured_template("weights", 1, shape)


def test_flatten_reshape_round_trip_and_penalty_on_free_coordinates_only():
    shape = PolicyShape(2, 2, (3,))
    template = structured_template("biases", 1, shape)
    flat = torch.arange(template.flat_size, dtype=torch.float64) / 10
    assert torch.equal(template.flatten(template.reshape(flat)), flat)
    assert torch.equal(template.flatten(template.identity(dtype=torch.float64)),
                       template.flatten(template.reshape(template.flatten(template.identity(dtype=torch.float64)))))
    identity = template.flatten(template.identity(dtype=torch.float64))
    assert float(kappa_penalty(template, identity.unsqueeze(0), 1.0)[0]) == 0.0
    bumped = identity.clone()
    bumped[0] += 2.0
    assert float(kappa_penalty(template, bumped.unsqueeze(0), 0.5)[0]) == pytest.approx(2.0)


def test_odd_family_is_sign_symmetric_and_has_no_biases():
    shape = PolicyShape(3, 2, (8, 8), family="odd")
    assert shape.num_params == 3 * 8 + 8 * 8 + 8 * 2
    assert shape.bias_indices() == ()
    params = shape.init_params(torch.Generator().manual_seed(1))
    obs = torch.randn(5, 3, generator=torch.Generator().manual_seed(2))
    out = shape.forward(params, obs)
    assert torch.allclose(shape.forward(params, -obs), -out, atol=1e-6)
    assert torch.equal(shape.forward(params, torch.zeros(1, 3)), torch.zeros(1, 2))
    assert PolicyShape.from_dict(shape.to_dict()) == shape
    assert shape.to_dict()["kind"] == "odd"


def test_uncentred_normaliser_scales_by_the_root_mean_square():
    norm = ObsNormalizer(2, centered=False)
    data = torch.tensor([[1.0, -2.0], [3.0, -2.0], [5.0, -2.0]], dtype=torch.float64)
    norm.update(data)
    offset, scale = norm.frozen()
    assert torch.equal(offset, torch.zeros(2, dtype=torch.float64))
    var = data.var(dim=0, unbiased=True)
    assert torch.allclose(scale, (var + data.mean(dim=0) ** 2).sqrt())
    x = torch.tensor([[2.0, 1.0]], dtype=torch.float64)
    assert torch.allclose(norm.normalize(-x, torch.float64), -norm.normalize(x, torch.float64))
    copy = norm.copy()
    assert not copy.centered and torch.equal(copy.frozen()[1], scale)
