"""What a prediction table says about the navigation model, at zero latency.

Two facts decide what the scheduler can gain: how far each action's output is from the
truth column (448 px / JPEG 95) of the same frame, and how fast that truth moves (how
often it is still within epsilon some time later). ``scripts/make_prediction_table.py``
prints both after building a table, or for an existing one with ``--summary``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from a3d.qon import EPSILON_RAD
from a3d.scheduler.actions import ACTIONS, Action
from train.scheduler.prediction_table import PredictionTable

DEFAULT_LAGS_S = (0.2, 0.35, 0.7, 1.4)


@dataclass(frozen=True)
class ActionAgreement:
    action: Action
    median_error_rad: float  # |output - truth| of the same frame
    within_epsilon: float  # share of frames with that error <= epsilon
    median_jpeg_bytes: float | None  # None on board


def action_agreement(
    table: PredictionTable, epsilon_rad: float = EPSILON_RAD
) -> list[ActionAgreement]:
    """Every action against the truth column of the same frame, over all frames."""
    st = table.steering_rad.astype(np.float64)
    err = np.abs(st - table.truth_rad[:, None])
    sizes = table.median_jpeg_bytes()
    return [
        ActionAgreement(
            a,
            float(np.median(err[:, a.index])),
            float(np.mean(err[:, a.index] <= epsilon_rad)),
            sizes.get((a.resolution_px, a.jpeg_quality)),
        )
        for a in ACTIONS
    ]


def truth_persistence(
    table: PredictionTable,
    lags_s: Sequence[float] = DEFAULT_LAGS_S,
    epsilon_rad: float = EPSILON_RAD,
) -> dict[float, float]:
    """Share of frames whose truth is within epsilon of the truth ``lag`` later, within
    a flight (what a decision that late would still get right)."""
    out = {}
    for lag in lags_s:
        k = round(lag * table.fps)
        hits = total = 0
        for f in range(table.n_flights):
            a, b = table.flight_frames(f)
            t = table.truth_rad[a:b]
            if t.size > k:
                hits += int(np.sum(np.abs(t[k:] - t[: t.size - k]) <= epsilon_rad))
                total += t.size - k
        out[lag] = hits / total if total else float("nan")
    return out


def summary_markdown(table: PredictionTable, epsilon_rad: float = EPSILON_RAD) -> str:
    rows = [
        "| action | median error (rad) | within epsilon | median JPEG bytes |",
        "|---|---|---|---|",
    ]
    for r in action_agreement(table, epsilon_rad):
        size = "-" if r.median_jpeg_bytes is None else f"{r.median_jpeg_bytes:,.0f}"
        rows.append(
            f"| {r.action.label} | {r.median_error_rad:.3f} | {r.within_epsilon:.3f} | {size} |"
        )
    truth = table.truth_rad
    lags = truth_persistence(table, epsilon_rad=epsilon_rad)
    rows += [
        "",
        f"epsilon = {epsilon_rad:g} rad; truth (448/q95) std {np.std(truth):.3f} rad, "
        f"95th percentile |truth| {np.percentile(np.abs(truth), 95):.3f} rad; within "
        "epsilon of itself "
        + ", ".join(f"{lag:g} s later on {share:.1%}" for lag, share in lags.items())
        + " of frames",
    ]
    return "\n".join(rows)
