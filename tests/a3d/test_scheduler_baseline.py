"""The learned scheduler's cores baseline: fitted per band, applied on every decision."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from a3d.scheduler.actions import N_ACTIONS
from a3d.scheduler.baseline import (
    DEFAULT_CORES_UPPER,
    FIRST_WINDOW_COLUMN,
    CoresBaseline,
    fit_baseline,
)
from a3d.scheduler.mlp import MLPPolicy
from a3d.scheduler.observation import OBS_DIM, SchedulerObservation, encode


def _policy(seed: int, baseline: CoresBaseline | None) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    dims = [OBS_DIM, 16, N_ACTIONS]
    layers = [
        (
            rng.normal(size=(a, b)).astype(np.float32) / math.sqrt(a),
            rng.normal(size=b).astype(np.float32),
        )
        for a, b in itertools.pairwise(dims)
    ]
    return MLPPolicy("test", layers, "tanh", "eie", {}, baseline)


def _baseline(margin: float, seed: int = 0) -> CoresBaseline:
    rng = np.random.default_rng(seed)
    acts = tuple(int(a) for a in rng.integers(0, N_ACTIONS, len(DEFAULT_CORES_UPPER)))
    return CoresBaseline(DEFAULT_CORES_UPPER, acts, margin)


def _obs(cores: float, rng: np.random.Generator, last_action: int | None = None) -> np.ndarray:
    o = SchedulerObservation(
        complexity=float(rng.uniform(0, 0.4)),
        dynamics=float(rng.uniform(0, 0.4)),
        bandwidth_mbit_s=float(rng.uniform(0.05, 5)),
        edge_cores=cores,
        bandwidth_history_mbit_s=(float(rng.uniform(0.05, 5)),),
        link_age_s=float(rng.uniform(0, 10)),
        last_action=int(rng.integers(-1, N_ACTIONS)) if last_action is None else last_action,
        last_decisions=int(rng.integers(-1, 60)),
        last_transfers=int(rng.integers(-1, 60)),
    )
    return encode(o, "eie")


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(1, 400))
def test_each_band_takes_its_best_action_on_average(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    rewards = rng.uniform(0.5, 1.0, size=(n, N_ACTIONS)).astype(np.float32)
    # allocations as the training episodes draw them: some none, the rest log-uniform
    cores = np.where(
        rng.random(n) < 0.2, 0.0, np.exp(rng.uniform(math.log(0.5), math.log(12.0), n))
    ).astype(np.float32)
    base = fit_baseline(rewards, cores, 0.01)
    band = np.searchsorted(np.asarray(DEFAULT_CORES_UPPER), cores, side="left")
    seen = sorted(set(band.tolist()))
    for k in range(len(DEFAULT_CORES_UPPER)):
        if k in seen:
            assert base.actions[k] == int(np.argmax(rewards[band == k].mean(axis=0)))
        else:  # an empty band: the nearest lower band's action, else the first seen one
            lower = [j for j in seen if j < k]
            assert base.actions[k] == base.actions[lower[-1] if lower else seen[0]]
    assert base.margin == 0.01


def test_an_allocation_on_a_bound_is_in_the_band_it_closes() -> None:
    """Bounds are inclusive, and the encoded (float32) feature lands in the same band
    as the allocation in cores."""
    # band k takes action k mod 12: one band off is another action
    n = len(DEFAULT_CORES_UPPER)
    base = CoresBaseline(DEFAULT_CORES_UPPER, tuple(k % N_ACTIONS for k in range(n)), 0.0)
    rng = np.random.default_rng(3)
    cores = [0.0, 1e-3, 1.0, 2.0, 4.0, 8.0, 12.0, 1e4, *DEFAULT_CORES_UPPER[:-1]]
    xs = np.stack([_obs(c, rng) for c in cores])
    want = np.searchsorted(np.asarray(DEFAULT_CORES_UPPER), cores, side="left")
    assert [base.band_action(x) for x in xs] == (want % N_ACTIONS).tolist()
    assert base.band_actions(xs).tolist() == (want % N_ACTIONS).tolist()
    # the evaluation's edge sizes are well inside their bands
    assert want[:8].tolist() == [0, 1, 5, 8, 11, 14, 15, 15]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    margin=st.sampled_from([0.0, 0.01, 0.1, 0.5, math.inf]),
)
def test_the_network_overrides_the_band_only_beyond_the_margin(seed: int, margin: float) -> None:
    base = _baseline(margin, seed)
    pol = _policy(seed, base)
    plain = pol.with_baseline(None)
    rng = np.random.default_rng(seed)
    cores = np.where(rng.random(32) < 0.2, 0.0, rng.uniform(0.3, 15.0, 32))
    xs = np.stack([_obs(float(c), rng) for c in cores])
    xs[:2] = [_obs(float(c), rng, last_action=-1) for c in cores[:2]]  # two take-offs
    q = plain.outputs(xs)
    got = pol.act_batch(xs)
    first = xs[:, FIRST_WINDOW_COLUMN] == 0.0  # take-off: no previous window
    for x, qi, g, f in zip(xs, q, got, first, strict=True):
        a, b = int(np.argmax(qi)), base.band_action(x)
        if f:  # a state training never shows: the band's action
            assert g == b == pol.act_index(x)
            continue
        if abs(qi[a] - qi[b] - margin) < 1e-4:  # on the margin within float rounding
            continue
        assert g == (a if qi[a] - qi[b] > margin else b)
        assert pol.act_index(x) == g  # the in-place decision is the batch one
    if margin == math.inf:
        assert got.tolist() == base.band_actions(xs).tolist()
    if margin == 0.0:  # margin 0: the plain network, after take-off
        assert got[~first].tolist() == plain.act_batch(xs[~first]).tolist()


def test_take_off_is_the_first_window_and_only_it() -> None:
    """The take-off test reads the last window's resolution: 0 without one, > 0 after
    any action (also on board, whose JPEG quality feature is 0)."""
    for a in range(-1, N_ACTIONS):
        x = encode(SchedulerObservation(last_action=a), "eie")
        assert (x[FIRST_WINDOW_COLUMN] == 0.0) == (a == -1)


def test_the_baseline_survives_files_pickles_and_copies(tmp_path: Path) -> None:
    pol = _policy(1, _baseline(math.inf, 1))
    pol.save(tmp_path / "p.npz")
    x = np.stack([_obs(c, np.random.default_rng(4)) for c in (0.0, 1.0, 3.0, 9.0)])
    for other in (
        MLPPolicy.load(tmp_path / "p.npz"),
        pickle.loads(pickle.dumps(pol)),
        copy.deepcopy(pol),
    ):
        assert other.baseline == pol.baseline
        assert other.act_batch(x).tolist() == pol.act_batch(x).tolist()
    # a policy without one saves and loads without one
    _policy(1, None).save(tmp_path / "q.npz")
    assert MLPPolicy.load(tmp_path / "q.npz").baseline is None


def test_a_bad_baseline_is_a_clear_error(tmp_path: Path) -> None:
    up = DEFAULT_CORES_UPPER
    with pytest.raises(ConfigError, match="bands but"):
        CoresBaseline(up, (0,), 0.0)
    with pytest.raises(ConfigError, match="must rise and end at inf"):
        CoresBaseline((1.0, 2.0), (0, 0), 0.0)
    with pytest.raises(ConfigError, match="must rise"):
        CoresBaseline((2.0, 1.0, math.inf), (0, 0, 0), 0.0)
    with pytest.raises(ConfigError, match="outside"):
        CoresBaseline((0.0, math.inf), (0, N_ACTIONS), 0.0)
    for bad in (-0.1, math.nan):
        with pytest.raises(ConfigError, match="margin"):
            CoresBaseline((0.0, math.inf), (0, 2), bad)
    with pytest.raises(ConfigError, match="no labelled rows"):
        fit_baseline(np.zeros((0, N_ACTIONS), np.float32), np.zeros(0, np.float32), 0.0)
    # an edited policy file names itself
    _policy(2, _baseline(0.01, 2)).save(tmp_path / "p.npz")
    with np.load(tmp_path / "p.npz") as z:
        arrays = dict(z.items())
    arrays["baseline_actions"] = arrays["baseline_actions"][:3]
    np.savez(tmp_path / "p.npz", **arrays)
    with pytest.raises(ConfigError, match=r"p\.npz: bad cores baseline"):
        MLPPolicy.load(tmp_path / "p.npz")


def test_with_margin_keeps_the_bands() -> None:
    base = _baseline(0.0)
    other = base.with_margin(0.02)
    assert dataclasses.replace(other, margin=0.0) == base and other.margin == 0.02
