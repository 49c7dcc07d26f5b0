"""A trained policy's offloading ratio against bandwidth (the paper's Fig. 12 right).

The edge allocator's regression R(b) (``groundstation/regression.py``) is fitted on
exactly this: for each mean bandwidth, every trace is scaled to that mean and the policy
flies it in the numerical environment at a fixed edge allocation; the ratio is the share
of scheduler windows it ran on the edge. The CSV has the columns of
``groundstation/data/offload_regression.csv`` so ``scripts/fit_offload_regression.py``
can refit on it.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from a3d.scheduler.policies import Policy
from sim.traces.trace import BandwidthTrace
from train.scheduler.drone_sim import DroneSim, SimConfig
from train.scheduler.evaluate import run_episode, scenarios_for_trace
from train.scheduler.policy_config import DEFAULT_EPISODE_S
from train.scheduler.prediction_table import PredictionTable

# sqrt(2) steps from 0.25 to 11.3 Mbit/s, the grid of the shipped stand-in CSV
BANDWIDTH_GRID_MBIT_S: tuple[float, ...] = (
    0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.3,
)  # fmt: skip
COLUMNS = (
    "mean_bandwidth_mbit_s",
    "onboard_profile",
    "edge_profile",
    "edge_cores",
    "traces",
    "windows",
    "offloaded_windows",
    "offload_ratio",
    "offload_ratio_std",
)


def offload_ratio_rows(
    table: PredictionTable,
    sim: SimConfig,
    policy: Policy,
    traces: Sequence[BandwidthTrace],
    cores: Sequence[float] = (1.0, 2.0, 4.0),
    bandwidths: Sequence[float] = BANDWIDTH_GRID_MBIT_S,
    episode_s: float = DEFAULT_EPISODE_S,
) -> list[dict[str, object]]:
    drone = DroneSim(table, sim)
    rows: list[dict[str, object]] = []
    for b in bandwidths:
        scaled = [t.scaled(b / t.mean_mbit_s()) for t in traces if t.mean_mbit_s() > 0]
        for c in cores:
            per_trace: list[float] = []
            windows = offloaded = 0
            for t in scaled:
                steps = [
                    s
                    for scen in scenarios_for_trace(table, t, sim, episode_s, c)
                    for s in run_episode(drone, scen, policy, policy.name).steps
                ]
                k = sum(s.offload for s in steps)
                windows += len(steps)
                offloaded += k
                per_trace.append(k / len(steps))
            rows.append(
                {
                    "mean_bandwidth_mbit_s": b,
                    "onboard_profile": sim.latency.onboard.name,
                    "edge_profile": sim.latency.edge.name,
                    "edge_cores": c,
                    "traces": len(scaled),
                    "windows": windows,
                    "offloaded_windows": offloaded,
                    "offload_ratio": round(offloaded / windows, 6),
                    "offload_ratio_std": round(float(np.std(per_trace)), 6),
                }
            )
    return rows


def _cell(key: str, value: object) -> object:
    if isinstance(value, float):
        return f"{value:.6f}" if key.startswith("offload_ratio") else f"{value:g}"
    return value


def write_offload_csv(
    rows: Sequence[dict[str, object]], path: Path, comments: Sequence[str]
) -> None:
    """The CSV of ``groundstation/data/offload_regression.csv``: ``#`` comments, header, rows."""
    with path.open("w", newline="") as f:
        for c in comments:
            f.write(f"# {c}\n")
        w = csv.DictWriter(f, fieldnames=list(COLUMNS))
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(k, v) for k, v in r.items()})
