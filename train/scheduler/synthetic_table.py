"""Small synthetic prediction tables, for tests and benchmarks of the environment only.

They are NOT results: the numbers they produce say nothing about the navigation model.
They have the structure the environment relies on - a ground-truth steering that turns
at a varying pace, errors that grow as resolution and JPEG quality fall and as the
scene gets harder, JPEG sizes that shrink with both - so that the tests can check the
simulator's mechanics and that a policy can learn something from the state.
"""

from __future__ import annotations

import numpy as np

from a3d.scheduler.actions import ACTIONS, N_ACTIONS
from train.scheduler.prediction_table import TRUTH_ACTION, PredictionTable

_RES_NOISE = {448: 0.02, 224: 0.06, 112: 0.16}  # rad, at unit difficulty
_Q_NOISE = {0: 0.0, 95: 0.0, 60: 0.03, 10: 0.12}
_BYTES = {(448, 95): 60_000, (448, 60): 22_000, (448, 10): 6_000}


def _smooth(rng: np.random.Generator, n: int, width: int) -> np.ndarray:
    x = rng.normal(size=n + 4 * width)
    k = np.exp(-0.5 * (np.arange(-2 * width, 2 * width + 1) / width) ** 2)
    y = np.convolve(x, k / k.sum(), mode="same")[2 * width : 2 * width + n]
    return (y / (y.std() + 1e-12)).astype(np.float64)


def make_synthetic_table(
    seed: int = 0,
    flights: int = 4,
    duration_s: float = 150.0,
    fps: float = 15.0,
    eval_flights: int = 1,
) -> PredictionTable:
    """``flights`` flights of ``duration_s`` at ``fps``; the last ``eval_flights`` are eval."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * fps)
    steer, coll, size = [], [], []
    for _ in range(flights):
        pace = 0.5 + 1.5 * (1 + np.tanh(_smooth(rng, n, int(8 * fps)))) / 2  # turn rate factor
        phase = np.cumsum(pace) / fps
        truth = 0.6 * np.sin(phase / 2.5) * (0.6 + 0.4 * np.tanh(_smooth(rng, n, int(4 * fps))))
        difficulty = 0.4 + 1.6 * (1 + np.tanh(_smooth(rng, n, int(5 * fps)))) / 2
        p_true = 1 / (1 + np.exp(-(2.0 * _smooth(rng, n, int(3 * fps)) - 1.5)))
        s = np.empty((n, N_ACTIONS))
        c = np.empty((n, N_ACTIONS))
        b = np.zeros((n, N_ACTIONS))
        texture = np.exp(0.25 * _smooth(rng, n, int(2 * fps)))
        for a in ACTIONS:
            sigma = _RES_NOISE[a.resolution_px] + _Q_NOISE[a.jpeg_quality]
            noise = _smooth(rng, n, 3) * sigma * difficulty
            s[:, a.index] = truth + noise
            c[:, a.index] = np.clip(p_true + 0.5 * noise, 0.0, 1.0)
            if a.offload:
                base = _BYTES[(448, a.jpeg_quality)] * (a.resolution_px / 448) ** 2
                b[:, a.index] = base * texture
        s[:, TRUTH_ACTION] = truth
        c[:, TRUTH_ACTION] = p_true
        steer.append(s)
        coll.append(c)
        size.append(b)
    starts = np.arange(flights + 1, dtype=np.int64) * n
    return PredictionTable(
        fps=fps,
        steering_rad=np.concatenate(steer).astype(np.float16),
        collision_prob=np.concatenate(coll).astype(np.float16),
        jpeg_bytes=np.concatenate(size).round().astype(np.uint32),
        flight_start=starts,
        flight_route=tuple(f"synthetic_{i}" for i in range(flights)),
        flight_split=tuple(
            "eval" if i >= flights - eval_flights else "train" for i in range(flights)
        ),
        flight_speed_m_s=tuple(3.0 for _ in range(flights)),
        meta={"synthetic": True, "seed": seed, "note": "test fixture, not a result"},
    )
