"""Named trace sets: what the scheduler trains on and what it is evaluated on.

Training and evaluation never share a trace:

* the generator is fitted on two thirds of the HSDPA traces (:func:`hsdpa_split`); the
  remaining third is the real held-out set;
* training draws synthetic traces from seeds ``0 .. n-1`` at random link scales, the
  synthetic held-out set uses seeds from :data:`HELDOUT_SEED_BASE` up, at four fixed
  bandwidth levels (B1 richest .. B4 poorest, as the paper's four evaluation traces);
* the training mixture (:func:`training_mixture`) adds real traces of the fit side of
  the split, each at a few link scales: the generator's chain is a fit, the real links
  also have what it smooths away (long fades, plateaus, sudden recoveries).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim.traces.markov import MarkovTraceModel, load_model
from sim.traces.trace import BandwidthTrace

HELDOUT_SEED_BASE = 1_000_000
# Link scales of the held-out levels B1..B4 (the HSDPA traces average about 1.2 Mbit/s over
# time; their per-sample mean is higher because fast samples are short).
HELDOUT_LEVELS: tuple[tuple[str, float], ...] = (
    ("b1", 2.0),
    ("b2", 1.0),
    ("b3", 0.5),
    ("b4", 0.25),
)
HELDOUT_PER_LEVEL = 2
HELDOUT_DURATION_S = 300.0
# Training scales are log-uniform in this range, wider than the held-out levels: down
# to links of a few tens of kbit/s (a drone at the edge of WiFi range), where offloading
# 448 px loses to computing on board; a policy never shown them cannot learn that.
TRAIN_SCALE_RANGE = (0.02, 3.0)
TRAIN_DURATION_S = 600.0


def hsdpa_split(names: Sequence[str]) -> tuple[list[str], list[str]]:
    """(fit, held-out) names: every third trace in name order is held out."""
    ordered = sorted(names)
    held = [n for i, n in enumerate(ordered) if i % 3 == 2]
    fit = [n for i, n in enumerate(ordered) if i % 3 != 2]
    return fit, held


def hsdpa_heldout(real: Sequence[BandwidthTrace]) -> list[BandwidthTrace]:
    """The real held-out set: the held-out third of :func:`hsdpa_split`, in name order."""
    _, held = hsdpa_split([t.name for t in real])
    keep = set(held)
    return sorted((t for t in real if t.name in keep), key=lambda t: t.name)


def training_traces(
    n: int, model: MarkovTraceModel | None = None, duration_s: float = TRAIN_DURATION_S
) -> list[BandwidthTrace]:
    """``n`` synthetic training traces (seeds ``0 .. n-1``, log-uniform link scales)."""
    m = model or load_model()
    lo, hi = (math.log(v) for v in TRAIN_SCALE_RANGE)
    out = []
    for seed in range(n):
        scale = math.exp(np.random.default_rng([seed, 7]).uniform(lo, hi))
        out.append(m.generate(seed, duration_s, scale, name=f"train_{seed:04d}"))
    return out


def heldout_traces(model: MarkovTraceModel | None = None) -> list[BandwidthTrace]:
    """The shipped synthetic held-out set: levels B1..B4, two traces each, 300 s."""
    m = model or load_model()
    out = []
    for li, (level, scale) in enumerate(HELDOUT_LEVELS):
        for j in range(HELDOUT_PER_LEVEL):
            seed = HELDOUT_SEED_BASE + 100 * li + j
            out.append(m.generate(seed, HELDOUT_DURATION_S, scale, name=f"synth_{level}_{j}"))
    return out


# Each real training trace at these link scales: a nearly dead link (~0.06 Mbit/s on
# average), a poorer, the same and a richer one
REAL_TRAIN_SCALES: tuple[float, ...] = (0.05, 0.5, 1.0, 2.0)


def training_mixture(
    n_synthetic: int,
    real: Sequence[BandwidthTrace] = (),
    real_scales: Sequence[float] = REAL_TRAIN_SCALES,
    model: MarkovTraceModel | None = None,
) -> list[BandwidthTrace]:
    """The training traces: ``n_synthetic`` synthetic ones, then every real trace of the
    fit side of :func:`hsdpa_split` at each of ``real_scales`` (the held-out third of
    ``real`` is never used, whatever is passed)."""
    out = training_traces(n_synthetic, model) if n_synthetic > 0 else []
    fit, _ = hsdpa_split([t.name for t in real])
    keep = set(fit)
    for t in sorted((t for t in real if t.name in keep), key=lambda t: t.name):
        for k in real_scales:
            out.append(t if k == 1.0 else t.scaled(k, name=f"{t.name}_x{k:g}"))
    return out
