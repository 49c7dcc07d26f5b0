"""The model: DroNet's trunk, SPP shapes, one model for every size, MAC counts."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.nav.model import (
    SPP_FEATURES,
    DroNetSPP,
    PreActResidualBlock,
    SpatialPyramidPool,
    WindowedSpatialPyramidPool,
    adaptive_windows,
    count_macs,
    feature_map_size,
)
from a3d.nav.preprocess import RESOLUTIONS_PX


@pytest.fixture(scope="module")
def model() -> DroNetSPP:
    torch.manual_seed(0)
    return DroNetSPP().eval()


@pytest.mark.parametrize(("resolution", "side"), [(112, 4), (224, 7), (448, 14)])
def test_trunk_and_spp_shapes(model: DroNetSPP, resolution: int, side: int) -> None:
    x = torch.rand(2, 1, resolution, resolution)
    with torch.no_grad():
        trunk = model.blocks(model.pool(model.stem(x)))
        feats = model.features(x)
    assert trunk.shape == (2, 128, side, side)
    assert feature_map_size(resolution) == side
    assert feats.shape == (2, SPP_FEATURES) == (2, 128 * 21)


def test_one_model_serves_every_resolution(model: DroNetSPP) -> None:
    with torch.no_grad():
        for r in RESOLUTIONS_PX:
            steer, coll = model(torch.rand(3, 1, r, r))
            assert steer.shape == coll.shape == (3, 1)
            assert torch.all((coll > 0) & (coll < 1))


def test_dronet_stem_and_blocks_match_the_reference_layout(model: DroNetSPP) -> None:
    assert model.stem.kernel_size == (5, 5) and model.stem.stride == (2, 2)
    assert model.stem.out_channels == 32
    assert model.pool.kernel_size == 3 and model.pool.stride == 2
    blocks = [b for b in model.blocks if isinstance(b, PreActResidualBlock)]
    widths = [(b.conv1.in_channels, b.conv2.out_channels) for b in blocks]
    assert widths == [(32, 32), (32, 64), (64, 128)]
    for b in blocks:
        assert b.conv1.stride == (2, 2) and b.conv2.stride == (1, 1)
        assert b.shortcut.kernel_size == (1, 1) and b.shortcut.stride == (2, 2)


def test_adaptive_windows_hand_worked() -> None:
    assert adaptive_windows(14, 4) == [(0, 4), (3, 7), (7, 11), (10, 14)]
    assert adaptive_windows(7, 4) == [(0, 2), (1, 4), (3, 6), (5, 7)]
    assert adaptive_windows(4, 4) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert adaptive_windows(7, 1) == [(0, 7)]


@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 20), w=st.integers(1, 20), seed=st.integers(0, 2**16))
def test_windowed_spp_equals_adaptive_max_pool(h: int, w: int, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(2, 3, h, w, generator=g)
    assert torch.equal(WindowedSpatialPyramidPool(h, w)(x), SpatialPyramidPool()(x))


def test_mac_counts() -> None:
    # Hand count at 448: stem 224^2*32*25; block k at s^2: s^2*co*(ci*9 + co*9 + ci).
    stem = 224 * 224 * 32 * 25
    b1 = 56 * 56 * 32 * (32 * 9 + 32 * 9 + 32)
    b2 = 28 * 28 * 64 * (32 * 9 + 64 * 9 + 32)
    b3 = 14 * 14 * 128 * (64 * 9 + 128 * 9 + 64)
    assert count_macs(448) == stem + b1 + b2 + b3 + 2 * SPP_FEATURES
    assert 190e6 < count_macs(448) < 192e6
    assert count_macs(224) < count_macs(448) / 3.5
    assert count_macs(112) < count_macs(224) / 3.5
