"""Algorithm 1 (network-aware allocation), its baselines and the share quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.allocator import (
    AllocatorKind,
    allocate,
    initial_shares,
    network_aware_shares,
    quantize_shares,
)
from groundstation.regression import OffloadRegression

H, L = 4.0, 0.8
REG = OffloadRegression(intercept=0.35, slope=0.24)


def test_hand_worked_example_with_surplus_to_theta() -> None:
    # lambda = 12, f = (0.9, 0.6, 0.3, 0.2, 0.2): sum f = 2.2.
    # Eq. 5: s = 12 f / 2.2 = (4.909, 3.273, 1.636, 1.091, 1.091).
    # Psi = {0}: S+ = 4.909 - 4 = 0.909; Phi = {} (all others >= 0.8): S- = 0.
    # Delta S = 0.909 to Theta = {1, 2, 3, 4} in proportion to f (sum 1.3):
    #   s1 = 3.273 + 0.909 * 0.6 / 1.3 = 3.692, s2 = 1.636 + 0.210 = 1.846,
    #   s3 = s4 = 1.091 + 0.140 = 1.231. Total 4 + 3.692 + 1.846 + 2 * 1.231 = 12.
    s = network_aware_shares([0.9, 0.6, 0.3, 0.2, 0.2], 12.0, H, L)
    np.testing.assert_allclose(s, [4.0, 48 / 13, 24 / 13, 16 / 13, 16 / 13], rtol=1e-12)
    assert s.sum() == pytest.approx(12.0)


def test_hand_worked_example_with_dropped_drones() -> None:
    # lambda = 4, f = (1, 0.5, 0.5, 0.25, 0.25): sum f = 2.5; s = 1.6 f = (1.6, 0.8, 0.8,
    # 0.4, 0.4). Psi = {}: S+ = 0. Phi = {3, 4}: S- = 2 * (0.8 - 0.4) = 0.8, both set to
    # 0.8 (total now 4.8). Delta S = -0.8 < 0: drop the least of Phi (a tie: the later
    # drone, index 4) -> S- = 0.8 - 0.8 = 0, Delta S = 0: nothing left to hand out.
    s = network_aware_shares([1.0, 0.5, 0.5, 0.25, 0.25], 4.0, H, L)
    np.testing.assert_allclose(s, [1.6, 0.8, 0.8, 0.8, 0.0])


def test_hand_worked_example_where_the_cap_binds() -> None:
    # lambda = 12, f = (6, 3.9, 0.5, 1.6)/12 -> s = (6, 3.9, 0.5, 1.6). Psi = {0}: S+ = 2;
    # Phi = {2}: S- = 0.3; Delta S = 1.7 to Theta = {1, 3} in proportion to f (3.9 : 1.6).
    # Literally: s1 = 3.9 + 1.7 * 3.9 / 5.5 = 5.105 > h. Capped: s1 stops at 4 (takes 0.1),
    # s3 takes the remaining 1.6: s3 = 3.2.
    f = np.array([6.0, 3.9, 0.5, 1.6]) / 12
    literal = network_aware_shares(f, 12.0, H, L, cap_surplus=False)
    np.testing.assert_allclose(literal, [4.0, 3.9 + 1.7 * 3.9 / 5.5, 0.8, 1.6 + 1.7 * 1.6 / 5.5])
    capped = network_aware_shares(f, 12.0, H, L)
    np.testing.assert_allclose(capped, [4.0, 4.0, 0.8, 3.2])


def test_many_equal_drones_drop_the_latest_joined() -> None:
    # 20 equal drones on 12 cores: 0.6 each < l. S- = 20 * 0.2 = 4, so 5 are dropped (4 /
    # 0.8), the last five to join; 15 keep l = 0.8 -> exactly 12 cores.
    s = network_aware_shares([0.5] * 20, 12.0, H, L)
    np.testing.assert_allclose(s, [0.8] * 15 + [0.0] * 5)


def test_nobody_offloads_gives_nothing() -> None:
    np.testing.assert_array_equal(network_aware_shares([0.0, 0.0], 12.0), [0.0, 0.0])
    assert network_aware_shares([], 12.0).size == 0


def test_baselines() -> None:
    b = [0.5, 2.0, 8.0]
    even = allocate("even", b, REG, 6.0)
    np.testing.assert_allclose(even.told_cores, [2, 2, 2])
    np.testing.assert_allclose(even.enforced_cores, [2, 2, 2])
    agn = allocate(AllocatorKind.AGNOSTIC, b, REG, 6.0)
    np.testing.assert_allclose(agn.told_cores, [6, 6, 6])  # each believes it owns lambda
    np.testing.assert_allclose(agn.enforced_cores, [2, 2, 2])
    nob = allocate("nobounds", b, REG, 6.0)
    f = REG.ratios(b)
    np.testing.assert_allclose(nob.told_cores, 6 * f / f.sum())
    a3d = allocate("a3d", b, REG, 6.0)
    np.testing.assert_allclose(a3d.told_cores, network_aware_shares(f, 6.0))


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="lower bound"):
        network_aware_shares([0.5], 4.0, upper_bound=1.0, lower_bound=2.0)
    with pytest.raises(ValueError, match="non-negative"):
        network_aware_shares([-0.1], 4.0)
    with pytest.raises(ValueError, match="NaN"):
        allocate("a3d", [math.nan], REG, 4.0)
    with pytest.raises(ValueError):
        allocate("fair", [1.0], REG, 4.0)


ratios = st.lists(st.floats(0.0, 1.0), min_size=1, max_size=40)
lambdas = st.floats(0.5, 64.0)


@settings(max_examples=300, deadline=None)
@given(ratios, lambdas)
def test_shares_never_exceed_lambda_and_respect_the_bounds(f: list[float], lam: float) -> None:
    s = network_aware_shares(f, lam, H, L)
    assert s.sum() <= lam + 1e-9
    for si in s:
        assert si == 0.0 or L - 1e-9 <= si <= H + 1e-9
    # A drone that would never offload (f = 0) gets nothing.
    assert not ((s > 0) & (np.asarray(f) == 0)).any()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(0.01, 50.0), min_size=2, max_size=20), lambdas, st.data())
def test_more_bandwidth_never_means_fewer_cores(
    b: list[float], lam: float, data: st.DataObject
) -> None:
    i = data.draw(st.integers(0, len(b) - 1))
    factor = data.draw(st.floats(1.0, 20.0))
    before = allocate("a3d", b, REG, lam).told_cores[i]
    more = list(b)
    more[i] *= factor
    after = allocate("a3d", more, REG, lam).told_cores[i]
    assert after >= before - 1e-9


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 30), st.floats(0.01, 50.0), lambdas)
def test_equal_inputs_get_equal_and_repeatable_shares(n: int, b: float, lam: float) -> None:
    a = allocate("a3d", [b] * n, REG, lam).told_cores
    again = allocate("a3d", [b] * n, REG, lam).told_cores
    np.testing.assert_array_equal(a, again)
    served = a[a > 0]
    if served.size:
        np.testing.assert_allclose(served, served[0])
        # Dropped drones are the last to join: the served ones are a prefix.
        assert (a[: served.size] > 0).all()


@settings(max_examples=200, deadline=None)
@given(ratios, lambdas)
def test_nobounds_is_the_initialisation(f: list[float], lam: float) -> None:
    s = initial_shares(f, lam)
    if sum(f) > 0:
        assert s.sum() == pytest.approx(lam)
        np.testing.assert_allclose(s * sum(f), lam * np.asarray(f), atol=1e-9)


def test_quantize_keeps_bounds_and_total() -> None:
    s = network_aware_shares([0.9, 0.6, 0.3, 0.2, 0.2], 12.0, H, L)
    q = quantize_shares(s, 12.0, 0.1, H)
    np.testing.assert_allclose(q, [4.0, 3.7, 1.9, 1.2, 1.2])  # largest remainders get the steps
    assert q.sum() == pytest.approx(12.0)


@settings(max_examples=300, deadline=None)
@given(ratios, lambdas)
def test_quantized_shares_are_whole_steps_within_bounds(f: list[float], lam: float) -> None:
    s = network_aware_shares(f, lam, H, L)
    q = quantize_shares(s, lam, 0.1, H)
    assert q.sum() <= lam + 1e-9
    np.testing.assert_allclose(q * 10, np.round(q * 10), atol=1e-9)
    for si, qi in zip(s, q, strict=True):
        assert (si == 0) == (qi == 0)
        assert abs(qi - si) < 0.1 + 1e-9
        assert qi == 0 or L - 1e-9 <= qi <= H + 1e-9
