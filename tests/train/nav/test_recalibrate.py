"""train.nav.recalibrate: precise BatchNorm statistics and a ridge steering head."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.nav.model import SPP_FEATURES, DroNetSPP
from train.nav.recalibrate import (
    LinearHead,
    recalibrate_batchnorm,
    ridge_head,
    spp_features,
    with_steering_head,
)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(20, 80),
    d=st.integers(1, 8),
)
def test_ridge_zero_recovers_an_exact_linear_head(seed: int, n: int, d: int) -> None:
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(n, d))
    w, b = rng.normal(size=d), float(rng.normal())
    head = ridge_head(f, f @ w + b, 0.0)
    np.testing.assert_allclose(f @ head.weight + head.bias, f @ w + b, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), ridge=st.floats(1e-4, 10.0))
def test_a_larger_ridge_shrinks_the_head_and_keeps_the_mean(seed: int, ridge: float) -> None:
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(60, 5))
    y = f @ rng.normal(size=5) + 0.3 + 0.1 * rng.normal(size=60)
    loose, tight = ridge_head(f, y, ridge), ridge_head(f, y, 10 * ridge)
    assert np.linalg.norm(tight.weight) <= np.linalg.norm(loose.weight) + 1e-12
    # The bias is not penalised: the mean prediction stays the mean target.
    for h in (loose, tight):
        assert float(np.mean(f @ h.weight + h.bias)) == pytest.approx(float(y.mean()))


def test_ridge_head_refuses_what_it_cannot_fit() -> None:
    with pytest.raises(ValueError, match="targets"):
        ridge_head(np.zeros((4, 2)), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="two samples"):
        ridge_head(np.zeros((1, 2)), np.zeros(1), 0.1)
    with pytest.raises(ValueError, match="ridge"):
        ridge_head(np.zeros((4, 2)), np.zeros(4), -1.0)


def _model() -> DroNetSPP:
    torch.manual_seed(0)
    return DroNetSPP().eval()


def test_a_new_steering_head_is_what_the_model_steers_with() -> None:
    model = _model()
    x = torch.rand(3, 1, 112, 112).numpy()
    rng = np.random.default_rng(1)
    head = LinearHead(rng.normal(size=SPP_FEATURES) * 1e-2, 0.25)
    new = with_steering_head(model, head)
    with torch.no_grad():
        steer, prob = new(torch.from_numpy(x))
        _, prob0 = model(torch.from_numpy(x))
    expected = spp_features(model, x) @ head.weight + head.bias
    np.testing.assert_allclose(steer[:, 0].numpy(), expected, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(prob, prob0)  # the collision head is untouched
    with pytest.raises(ValueError, match="features"):
        with_steering_head(model, LinearHead(np.zeros(3), 0.0))


def test_precise_batchnorm_holds_the_mean_over_the_batches() -> None:
    model = _model()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    gen = torch.Generator().manual_seed(2)
    batches = [torch.rand(4, 1, 112, 112, generator=gen) * (1 + i) for i in range(3)]
    new = recalibrate_batchnorm(model, batches)
    with torch.no_grad():  # the first BatchNorm reads the stem and max-pool's output
        inputs = [model.pool(model.stem(x)) for x in batches]
    first = new.blocks[0].bn1
    # Every batch weighs alike: the mean of the batches' means and (unbiased) variances.
    mean = torch.stack([i.mean(dim=(0, 2, 3)) for i in inputs]).mean(0)
    var = torch.stack([i.var(dim=(0, 2, 3), unbiased=True) for i in inputs]).mean(0)
    torch.testing.assert_close(first.running_mean, mean)
    torch.testing.assert_close(first.running_var, var)
    assert not new.training and first.momentum == pytest.approx(0.1)
    # The weights are the model's, and the model itself is unchanged.
    for name, value in new.state_dict().items():
        if "running" not in name and "num_batches" not in name:
            torch.testing.assert_close(value, before[name])
    for name, value in model.state_dict().items():
        torch.testing.assert_close(value, before[name])
    with pytest.raises(ValueError, match="no batches"):
        recalibrate_batchnorm(model, [])
