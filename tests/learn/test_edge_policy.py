"""The flat-vector MLP edge policy and the per-dimension observation normaliser."""

import itertools

import numpy as np
import pytest
import torch

from spectrl_dsl.learn.policy import EdgePolicy, ObsNormalizer, PolicyShape


def reference_forward(shape: PolicyShape, params: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """One policy, one state at a time, with plain matrix-vector products."""
    layers = shape.unflatten(params)
    h = obs
    for index, (w, b) in enumerate(layers):
        h = w @ h + b
        h = torch.tanh(h) if index == len(layers) - 1 else torch.relu(h)
    return h


def test_parameter_count_and_layout():
    shape = PolicyShape(4, 2, (30, 30))
    assert shape.num_params == 4 * 30 + 30 + 30 * 30 + 30 + 30 * 2 + 2
    assert shape.layer_sizes == (4, 30, 30, 2)
    flat = torch.arange(shape.num_params, dtype=torch.float32)
    layers = shape.unflatten(flat)
    assert [tuple(w.shape) for w, _ in layers] == [(30, 4), (30, 30), (2, 30)]
    assert layers[0][0][0, 1].item() == 1  # row-major W first
    assert layers[0][1][0].item() == 120   # then the bias
    assert torch.equal(shape.flatten(layers), flat)


def test_batched_forward_matches_per_state_loop():
    shape = PolicyShape(3, 2, (8, 5))
    g = torch.Generator().manual_seed(1)
    params = torch.stack([shape.init_params(g, scale=3.0) for _ in range(4)])
    obs = torch.randn(4, 6, 3, generator=g)
    out = shape.forward(params, obs)
    assert out.shape == (4, 6, 2)
    for k in range(4):
        for b in range(6):
            torch.testing.assert_close(out[k, b], reference_forward(shape, params[k], obs[k, b]))
    assert out.abs().max() <= 1
    # Shared observations and a single policy.
    shared = shape.forward(params, obs[0])
    torch.testing.assert_close(shared[2], shape.forward(params[2], obs[0]))


def test_forward_rejects_bad_shapes():
    shape = PolicyShape(3, 2, (4, 4))
    with pytest.raises(ValueError, match="parameters"):
        shape.forward(torch.zeros(2, 5), torch.zeros(2, 1, 3))
    with pytest.raises(ValueError, match="obs"):
        shape.forward(torch.zeros(2, shape.num_params), torch.zeros(3, 1, 3))


def test_init_is_seeded_and_shape_round_trips():
    shape = PolicyShape(2, 2, (30, 30))
    a = shape.init_params(torch.Generator().manual_seed(5))
    b = shape.init_params(torch.Generator().manual_seed(5))
    assert torch.equal(a, b) and a.dtype == torch.float32
    assert PolicyShape.from_dict(shape.to_dict()) == shape


def test_normaliser_matches_numpy_per_dimension():
    rng = np.random.default_rng(0)
    data = rng.normal([1.0, -20.0, 300.0], [0.1, 5.0, 50.0], size=(500, 3))
    norm = ObsNormalizer(3)
    for chunk in np.array_split(data, 7):  # batches of unequal sizes
        norm.update(torch.from_numpy(chunk))
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(norm.std.numpy(), data.std(axis=0, ddof=1), rtol=1e-10)
    z = norm.normalize(torch.from_numpy(data), dtype=torch.float64).numpy()
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-10)
    np.testing.assert_allclose(z.std(axis=0, ddof=1), 1, atol=1e-10)


def test_normaliser_merge_state_and_frozen():
    rng = np.random.default_rng(1)
    a_data, b_data = rng.normal(size=(40, 2)), rng.normal(3, 2, size=(60, 2))
    a, b = ObsNormalizer(2), ObsNormalizer(2)
    a.update(torch.from_numpy(a_data))
    b.update(torch.from_numpy(b_data))
    a.merge(b)
    both = np.concatenate([a_data, b_data])
    np.testing.assert_allclose(a.mean.numpy(), both.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(a.std.numpy(), both.std(axis=0, ddof=1), rtol=1e-12)
    restored = ObsNormalizer.from_state_dict(a.state_dict())
    assert torch.equal(restored.mean, a.mean) and torch.equal(restored.std, a.std)
    mean, std = a.frozen()
    a.normalize(torch.ones(5, 2))
    assert torch.equal(mean, a.mean)  # normalising never moves the statistics
    a.update(torch.full((10, 2), 100.0))
    assert not torch.equal(mean, a.mean) and torch.equal(mean, restored.mean)


def test_normaliser_constant_dimension_and_empty():
    norm = ObsNormalizer(2)
    assert torch.equal(norm.std, torch.ones(2))
    norm.update(torch.tensor([[5.0, 1.0], [5.0, 2.0], [5.0, 3.0]]))
    assert norm.std[0] == 1 and norm.std[1] == 1  # constant dim: std 1, sample std of 1,2,3 is 1
    out = norm.normalize(torch.tensor([[5.0, 2.0]]))
    assert torch.equal(out, torch.zeros(1, 2))
    norm.update(torch.tensor([[float("nan"), 0.0]]))  # non-finite rows are ignored
    assert norm.count == 3


def _chan_reference(norm, batch):
    """Chan et al.'s merge written out (the rows of ``batch`` with a non-finite entry dropped)."""
    x = batch.reshape(-1, norm.dim)
    x = x[torch.isfinite(x).all(dim=1)]
    if x.shape[0] == 0:
        return norm.count, norm.mean, norm.m2
    mean_b = x.mean(dim=0)
    m2_b = ((x - mean_b) ** 2).sum(dim=0)
    n = norm.count + x.shape[0]
    delta = mean_b - norm.mean
    return (n, norm.mean + delta * (x.shape[0] / n),
            norm.m2 + m2_b + delta ** 2 * (norm.count * x.shape[0] / n))


def test_normaliser_update_is_chans_merge_bit_for_bit():
    """Batches with NaN and inf rows, empty ones, and a column whose sum overflows (every row
    finite: all are kept): the statistics are the written-out merge's, bit for bit."""
    rng = np.random.default_rng(4)
    for trial in range(60):
        dim = int(rng.integers(1, 7))
        norm = ObsNormalizer(dim, centered=bool(trial % 2))
        for _ in range(4):
            n = int(rng.integers(0, 200))
            x = rng.normal(rng.normal() * 10, rng.random() * 5 + 0.01, (n, dim))
            if n and trial % 3 == 0:
                x[rng.integers(0, n, size=3)] = np.nan
            if n and trial % 5 == 0:
                x[rng.integers(0, n), 0] = -np.inf
            if n > 3 and trial % 7 == 0:
                x[:, 0] = 1e308
            batch = torch.from_numpy(x)
            want = _chan_reference(norm, batch)
            norm.update(batch)
            for got, expected in zip((norm.count, norm.mean, norm.m2), want):
                assert torch.as_tensor(got).numpy().tobytes() == \
                    torch.as_tensor(expected).numpy().tobytes(), trial
    copied = norm.copy()
    assert torch.equal(copied.mean, norm.mean) and copied.mean is not norm.mean
    copied.update(torch.ones(3, norm.dim))
    assert not torch.equal(copied.count, norm.count)


def test_prepared_policy_forward_kept_per_shape():
    """A prepared policy reuses its forward for a shape it has seen; other shapes, dtypes,
    a single policy and grouped rows go through the checks again: the same outputs."""
    shape = PolicyShape(3, 2, (8, 8))
    params = 0.5 * torch.randn(4, shape.num_params, generator=torch.Generator().manual_seed(0))
    policy = shape.prepare(params)
    for rows in (5, 5, 1, 5, 7):
        obs = torch.randn(4, rows, 3, generator=torch.Generator().manual_seed(rows))
        want = shape.prepare(params)(obs)   # a fresh one: checks, plan and forward anew
        assert torch.equal(policy(obs), want)
    with pytest.raises(ValueError):
        policy(torch.randn(3, 5, 3))   # a shape never checked is refused, also after use
    with pytest.raises(ValueError):
        policy(torch.randn(4, 5, 2))
    assert torch.equal(policy(torch.ones(4, 5, 3, dtype=torch.float64)),
                       policy(torch.ones(4, 5, 3)))


def test_edge_policy_applies_frozen_normalisation():
    shape = PolicyShape(2, 1, (4, 4))
    params = shape.init_params(torch.Generator().manual_seed(0), scale=2.0)
    mean, std = torch.tensor([1.0, 2.0]), torch.tensor([2.0, 4.0])
    policy = EdgePolicy(shape, params, mean, std)
    obs = np.array([[3.0, 6.0], [1.0, 2.0]])
    expected = shape.forward(params, torch.tensor([[1.0, 1.0], [0.0, 0.0]]))
    torch.testing.assert_close(policy(obs), expected)
    torch.testing.assert_close(policy(obs[0]), expected[0])


def plain_products(shape: PolicyShape, params: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
    """The forward pass as written before issue 14: ``torch.baddbmm`` / ``torch.bmm`` on
    the transposed views of the flat vector, every layer, every call."""
    h = obs
    layers = shape.unflatten(params)
    if shape.family == "odd_relu":
        n = h.shape[1]
        h = torch.cat([h, -h], dim=1)
        for index, (w, b) in enumerate(layers):
            h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
            if index < len(layers) - 1:
                h = torch.relu(h)
        return torch.tanh(h[:, :n] - h[:, n:])
    hidden = torch.relu if shape.has_biases else torch.tanh
    for index, (w, b) in enumerate(layers):
        if shape.has_biases:
            h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
        else:
            h = torch.bmm(h, w.transpose(1, 2))
        h = torch.tanh(h) if index == len(layers) - 1 else hidden(h)
    return h


@pytest.mark.parametrize("family", ["mlp", "odd", "odd_relu"])
@pytest.mark.parametrize("obs_dim", [1, 2, 4, 6])
@pytest.mark.parametrize("rows", [1, 2, 5, 7, 100, 1000])
def test_issue14_prepared_forward_is_bit_identical_to_the_plain_products(family, obs_dim, rows):
    """Issue 14: the prepared layer tensors (contiguous W^T for BLAS, the elementwise form
    of torch's scalar loop for fan-in <= 2) change no bit of the actions, so artifacts trained before and
    after are byte-identical. Zeros (and -0) in the inputs and the parameters exercise the
    sign of zero of the elementwise sum (with and without biases that are -0, where the
    sum's +0 matters)."""
    g = torch.Generator().manual_seed(obs_dim * 1000 + rows)
    for (hidden, action_dim, k), negative_zeros in itertools.product(
            (((30, 30), 2, 7), ((16, 64), 1, 3), ((30, 30), 3, 2)), (False, True)):
        shape = PolicyShape(obs_dim, action_dim, hidden, family=family)
        params = torch.randn(k, shape.num_params, generator=g)
        params[params.abs() < 0.05] = 0.0
        if negative_zeros:
            params[(params > 0.05) & (params < 0.3)] = -0.0
        obs = torch.randn(k, rows, obs_dim, generator=g)
        obs[obs.abs() < 0.3] = 0.0
        obs[(obs > 0.3) & (obs < 0.4)] = -0.0
        expected = plain_products(shape, params, obs)
        prepared = shape.prepare(params)
        for _ in range(2):  # the contiguous copies are made on first use, then reused
            got = prepared(obs)
            assert torch.equal(got.view(torch.int32), expected.view(torch.int32))
        assert torch.equal(shape.forward(params, obs).view(torch.int32),
                           expected.view(torch.int32))
        # the first layer alone (a ReLU after it would hide the sign of a zero)
        w, b = shape.unflatten(params)[0]
        first = (torch.baddbmm(b.unsqueeze(1), obs, w.transpose(1, 2)) if shape.has_biases
                 else torch.bmm(obs, w.transpose(1, 2)))
        got = prepared._plan(rows)[0](obs)
        assert torch.equal(got.view(torch.int32), first.view(torch.int32))


@pytest.mark.parametrize("family", ["mlp", "odd", "odd_relu"])
@pytest.mark.parametrize("obs_dim", [1, 2, 3, 6])
@pytest.mark.parametrize("rows", [1, 2, 5, 20])
def test_grouped_forward_is_bit_identical_to_the_repeated_policies(family, obs_dim, rows):
    """``prepare(params, groups=m)`` on ``(K, m * R)`` rows gives the bits of the ``K * m``
    repeated policies on their own groups of ``R`` rows (what a softmin over instances
    evaluated before): every layer kind (elementwise, contiguous BLAS over all groups,
    torch's scalar loop and the transposed view group by group, the chain layer over all
    groups where it gives their bits), with zeros and -0."""
    g = torch.Generator().manual_seed(obs_dim * 100 + rows)
    for (hidden, action_dim, k), groups in itertools.product(
            (((30, 30), 2, 61), ((16, 64), 1, 3), ((30, 30), 3, 1)), (2, 6)):
        shape = PolicyShape(obs_dim, action_dim, hidden, family=family)
        params = torch.randn(k, shape.num_params, generator=g)
        params[(params > 0.05) & (params < 0.2)] = -0.0
        obs = torch.randn(k, groups * rows, obs_dim, generator=g) * 2
        obs[obs.abs() < 0.3] = 0.0
        repeated = shape.prepare(params.repeat_interleave(groups, 0))
        expected = repeated(obs.reshape(k * groups, rows, obs_dim))
        grouped = shape.prepare(params, groups=groups)
        for _ in range(2):
            got = grouped(obs).reshape(k * groups, rows, action_dim)
            assert torch.equal(got.view(torch.int32), expected.view(torch.int32))
    with pytest.raises(ValueError, match="groups"):
        shape.prepare(params, groups=0)
    with pytest.raises(ValueError, match="groups of equal size"):
        shape.prepare(params, groups=groups)(obs[:, :-1])


def test_a_blas_layout_is_used_only_where_this_machine_gives_the_plain_bits(monkeypatch):
    """MKL picks its kernel by size, layout and CPU (on an AMD EPYC with AVX2, 2 rows of a
    30-wide layer gave other bits for the contiguous W^T than for the view, where the
    earlier rounds' machine gave the same): the contiguous layout, and grouped rows in one
    product, are taken only where ``_blas_agrees`` checked them on this machine. Refused
    everywhere, the forward takes the view, group by group, with the plain bits."""
    from spectrl_dsl.learn import policy as policy_module

    checked = []

    def refuse(*key):
        checked.append(key)
        return False

    monkeypatch.setattr(policy_module, "_blas_agrees", refuse)
    g = torch.Generator().manual_seed(4)
    shape = PolicyShape(4, 2, (30, 30))
    params = torch.randn(61, shape.num_params, generator=g)
    prepared = shape.prepare(params)
    obs = torch.randn(61, 5, 4, generator=g)
    assert [prepared._kind(i, 5) for i in range(3)] == ["view", "view", "loop"]
    assert torch.equal(prepared(obs).view(torch.int32),
                       plain_products(shape, params, obs).view(torch.int32))
    grouped = shape.prepare(params, groups=6)
    obs = torch.randn(61, 30, 4, generator=g)
    repeated = shape.prepare(params.repeat_interleave(6, 0))(obs.reshape(366, 5, 4))
    assert torch.equal(grouped(obs).reshape(366, 5, 2).view(torch.int32),
                       repeated.view(torch.int32))
    # asked per layer, rows, groups, machine: (k, groups, rows, in, out, P, offset, ...)
    assert (61, 1, 5, 30, 30, shape.num_params, shape.layers[1][0], True, torch.float32,
            torch.get_num_threads()) in checked


def test_the_blas_check_moves_no_random_stream():
    from spectrl_dsl.learn.policy import _blas_agrees

    _blas_agrees.cache_clear()
    before = torch.get_rng_state()
    assert isinstance(_blas_agrees(61, 6, 5, 30, 30, 1082, 90, True, torch.float32, 1), bool)
    assert torch.equal(torch.get_rng_state(), before)
    assert _blas_agrees(3, 1, 5, 30, 30, 1082, 90, True, torch.float16, 1) is False


@pytest.mark.parametrize("family", ["mlp", "odd"])
def test_grouped_forward_of_rows_shared_by_the_policies(family):
    """Observations broadcast to the policies (a stride-0 view, as when every candidate
    starts from the same states): the bits of the repeated policies on their own groups,
    for BLAS layers too (checked only for contiguous rows, so these go group by group)."""
    g = torch.Generator().manual_seed(9)
    shape = PolicyShape(6, 2, (30, 30), family=family)
    params = torch.randn(61, shape.num_params, generator=g)
    obs = torch.randn(1, 30, 6, generator=g).expand(61, -1, -1)
    want = shape.prepare(params.repeat_interleave(6, 0))(obs.reshape(366, 5, 6))
    got = shape.prepare(params, groups=6)(obs).reshape(366, 5, 2)
    assert not obs.is_contiguous()
    assert torch.equal(got.view(torch.int32), want.view(torch.int32))
