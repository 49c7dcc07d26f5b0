"""Benchmark: steps per second of the numerical scheduler environment on one core.

    .venv/bin/python bench/bench_env.py [--seconds 3] [--rounds 5] [--table PATH] [--json out.json]

Target: >= 5,000 env steps/s (one step = one 5 s scheduler window simulated frame by
frame). Measured side by side in each round: the Gymnasium env under random actions,
the same env under the cheapest (448 onboard) and the busiest (112 px, JPEG 10 to the
edge) action, and the raw simulator step without the Gymnasium wrapper. Medians over the
rounds are reported with the load average: on a shared machine the numbers are only as
quiet as the machine.

The table is the shipped prediction table if the package has one, else a synthetic one
of the same frame rate (said so in the output).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from a3d.scheduler.actions import ACTIONS, LOCAL_448, Action
from sim.traces import training_traces
from train.scheduler.defaults import load_table, shipped_table_path
from train.scheduler.env import SchedulerEnv
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.synthetic_table import make_synthetic_table


def _rate(fn: Callable[[], None], seconds: float) -> float:
    n = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(50):
            fn()
        n += 50
        now = time.perf_counter()
        if now >= deadline:
            return n / (now - t0)


def _env_stepper(env: SchedulerEnv, pick: Callable[[], int]) -> Callable[[], None]:
    env.reset(seed=0)

    def step() -> None:
        _, _, _, trunc, _ = env.step(pick())
        if trunc:
            env.reset()

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--seconds", type=float, default=3.0, help="per case per round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--table", help="prediction table (default: shipped, else synthetic)")
    ap.add_argument("--json", help="write the results here")
    ns = ap.parse_args()
    table: PredictionTable
    if ns.table or shipped_table_path().is_file():
        table = load_table(ns.table)
        what = ns.table or "shipped prediction table"
    else:
        table = make_synthetic_table(0, flights=6, duration_s=400.0, fps=15.0)
        what = "SYNTHETIC table (no shipped table yet)"
    traces = training_traces(16)
    rng = np.random.default_rng(0)
    busiest = Action(112, True, 10).index
    env = SchedulerEnv(table, traces)
    sim_env = SchedulerEnv(table, traces)
    sim_env.reset(seed=1)

    def raw_step() -> None:
        sim = sim_env.sim
        if sim.frames_left_s() < 2 * sim.config.window_s + 1:
            sim_env.reset()
        sim.step(int(rng.integers(len(ACTIONS))), 4.0)

    cases: dict[str, Callable[[], None]] = {
        "env, random actions": _env_stepper(env, lambda: int(rng.integers(len(ACTIONS)))),
        "env, 448 onboard": _env_stepper(SchedulerEnv(table, traces), lambda: LOCAL_448.index),
        "env, 112/edge-q10": _env_stepper(SchedulerEnv(table, traces), lambda: busiest),
        "simulator step only": raw_step,
    }
    load0 = os.getloadavg()
    results: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(ns.rounds):
        for name, fn in cases.items():
            results[name].append(_rate(fn, ns.seconds))
    load1 = os.getloadavg()
    print(f"table: {what} ({table.n_frames} frames at {table.fps:g} fps)")
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f} (2 cores)")
    out: dict[str, Any] = {"table": str(what), "load_before": load0[0], "load_after": load1[0]}
    for name, rates in results.items():
        med = statistics.median(rates)
        print(
            f"  {name:<22} median {med:>8.0f} steps/s  (min {min(rates):.0f}, max {max(rates):.0f})"
        )
        out[name] = {"median_steps_s": med, "rounds": rates}
    target = statistics.median(results["env, random actions"])
    print(
        f"target >= 5000 steps/s: {'met' if target >= 5000 else 'NOT met'} ({target / 5000:.2f}x)"
    )
    if ns.json:
        with open(ns.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
