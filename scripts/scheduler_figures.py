"""Reproduce the paper's scheduler figures in the numerical environment (PNG + data).

    nice -n 10 .venv/bin/python scripts/scheduler_figures.py [--hsdpa DIR] [--out DIR]
        [--table PATH] [--policy-dir DIR] [--skip-multi] [--episodes N]

Writes into ``--out`` (default ``docs/figures``):

* ``qon_per_trace.png``: QoN of every policy on the held-out traces (synthetic B1..B4
  and, with ``--hsdpa``, the real HSDPA third the generator was not fitted on);
* ``latency_cdf.png`` / ``error_cdf.png``: end-to-end latency and steering error CDFs on
  the B3 level (the paper's Fig. 14g/h use its trace B3);
* ``training_curves.png``: validation QoN while training, A2C and DQN with and without
  EIE (from ``docs/figures/data/curve_*.csv``, written by ``train_scheduler.py``);
* ``multi_drone.png``: QoN against edge cores (4 drones) and against drones (12 cores)
  for the four allocators;
* ``offload_ratio.png`` and ``data/offload_ratio_a3d.csv``: the trained policy's
  offloading ratio against bandwidth (the allocator's regression is fitted on it);
* ``data/versus_fixed.json``: ``a3d`` and ``a3d-a2c`` against all 12 fixed actions and
  the oracle at 1, 2, 4 and 8 edge cores, synthetic and HSDPA held-out (the fixed rows
  and the oracle are cached in ``data/fixed_rows.json`` and recomputed when the table,
  the hardware or the traces change); the action shares per bandwidth level; the
  per-window diagnostics against the oracle (``data/diagnostics.json``);
* ``data/*.json``: every number behind the plots.

Flight distance against v_max needs closed-loop flights over seeds: that is the studies
runner's ``a3d study vmax`` (its own rows, figure and report), not this script.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from a3d.scheduler.mlp import MLPPolicy
from a3d.scheduler.policies import Policy, make_policy
from groundstation.regression import OffloadRegression, fit_log_regression, load_regression
from sim.traces import (
    BandwidthTrace,
    default_hsdpa_dir,
    heldout_traces,
    hsdpa_heldout,
    load_trace_dir,
)
from train.scheduler.compare import (
    action_shares,
    versus_fixed_markdown,
    versus_fixed_sets,
    window_diagnostics,
)
from train.scheduler.defaults import load_table, sim_config
from train.scheduler.drone_sim import SimConfig
from train.scheduler.evaluate import EpisodeRecord, evaluate
from train.scheduler.offload_ratio import (
    BANDWIDTH_GRID_MBIT_S,
    offload_ratio_rows,
    write_offload_csv,
)
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.settings import EVAL_POLICIES

ROOT = Path(__file__).resolve().parents[1]
POLICIES = EVAL_POLICIES  # the same rows as `a3d scheduler eval`
COLORS = {
    "a3d": "#d62728",
    "a3d-a2c": "#e377c2",
    "a3d-noeie": "#ff9896",
    "a3d-lat": "#9467bd",
    "dqn": "#8c564b",
    "local": "#1f77b4",
    "offload": "#2ca02c",
    "dynamic": "#ff7f0e",
    "oracle": "#7f7f7f",
}
LEVELS = ("b1", "b2", "b3", "b4")


def load_policies(
    names: Sequence[str], policy_dir: Path | None, table: PredictionTable, sim: SimConfig
) -> dict[str, Policy | None]:
    out: dict[str, Policy | None] = {}
    sizes = table.median_jpeg_bytes()
    for n in names:
        if n == "oracle":
            out[n] = None
        elif policy_dir is not None and (policy_dir / n / "policy.npz").is_file():
            out[n] = MLPPolicy.load(policy_dir / n / "policy.npz", n)
        else:
            out[n] = make_policy(n, latency=sim.latency, jpeg_sizes=sizes)
    return out


def _level(trace: str) -> str:
    return trace.split("_")[1] if trace.startswith("synth_") else "hsdpa"


def qon_per_trace_figure(
    rows: list[dict[str, Any]], hsdpa_rows: list[dict[str, Any]], path: Path
) -> dict[str, dict[str, float]]:
    groups = [*LEVELS] + (["hsdpa"] if hsdpa_rows else [])
    table: dict[str, dict[str, float]] = {}
    for p in POLICIES:
        table[p] = {}
        for g in groups:
            sel = [
                r["qon"] for r in rows + hsdpa_rows if r["policy"] == p and _level(r["trace"]) == g
            ]
            if sel:
                table[p][g] = float(np.mean(sel))
    fig, ax = plt.subplots(figsize=(8, 3.4))
    w = 0.8 / len(POLICIES)
    x = np.arange(len(groups))
    for i, p in enumerate(POLICIES):
        ax.bar(
            x + (i - len(POLICIES) / 2 + 0.5) * w,
            [table[p].get(g, 0) for g in groups],
            w,
            label=p,
            color=COLORS[p],
        )
    ax.set_xticks(x, [g.upper() if g != "hsdpa" else "HSDPA held-out" for g in groups])
    ax.set_ylabel("QoN")
    ax.set_ylim(0, 1)
    ax.set_title("QoN per bandwidth level (synthetic B1 richest .. B4 poorest)")
    ax.legend(ncol=4, fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return table


def cdf_figures(
    records: dict[tuple[str, str], list[EpisodeRecord]], level: str, out: Path
) -> dict[str, dict[str, float]]:
    stats: dict[str, dict[str, float]] = {}
    figs = {k: plt.subplots(figsize=(4.6, 3.2)) for k in ("latency", "error")}
    for p in POLICIES:
        recs = [
            r
            for (pol, trace), rs in records.items()
            if pol == p and _level(trace) == level
            for r in rs
        ]
        lat = np.array([x for r in recs for s in r.steps for x in s.latencies_s]) * 1e3
        err = np.array([x for r in recs for s in r.steps for x in s.errors_rad])
        if lat.size == 0:
            continue
        stats[p] = {
            "latency_ms_median": float(np.median(lat)),
            "latency_ms_p95": float(np.percentile(lat, 95)),
            "error_rad_median": float(np.median(err)),
            "error_within_eps": float(np.mean(err <= 0.13)),
        }
        for key, v in (("latency", lat), ("error", err)):
            xs = np.sort(v)
            figs[key][1].plot(xs, np.arange(1, xs.size + 1) / xs.size, label=p, color=COLORS[p])
    ax = figs["latency"][1]
    ax.set_xlabel("end-to-end latency (ms)")
    ax.set_xlim(0, 2000)
    ax = figs["error"][1]
    ax.set_xlabel("|steering - ground truth| (rad)")
    ax.set_xlim(0, 0.6)
    ax.axvline(0.13, color="k", ls=":", lw=0.8)
    for key, (fig, ax) in figs.items():
        ax.set_ylabel("CDF")
        ax.set_title(f"{key} CDF, level {level.upper()}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"{key}_cdf.png", dpi=110)
        plt.close(fig)
    return stats


def read_curve(path: Path) -> dict[str, list[float]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]} if rows else {}


def training_figure(data: Path, path: Path) -> dict[str, dict[str, float]]:
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    summary: dict[str, dict[str, float]] = {}
    styles = {
        "a3d-a2c": ("A2C + EIE", "#d62728", "-"),
        "dqn": ("DQN + EIE", "#1f77b4", "-"),
        "dqn-noeie": ("DQN w/o EIE", "#1f77b4", "--"),
    }
    for v, (label, color, ls) in styles.items():
        p = data / f"curve_{v}.csv"
        if not p.is_file():
            continue
        c = read_curve(p)
        ax.plot(np.array(c["timesteps"]) / 1e3, c["val_qon"], ls, color=color, label=label)
        summary[v] = {
            "final_val_qon": c["val_qon"][-1],
            "wall_s": c["wall_s"][-1],
            "timesteps": c["timesteps"][-1],
        }
    ax.set_xlabel("training steps (thousands)")
    ax.set_ylabel("validation QoN")
    ax.set_title("training curves (validation set, deterministic policy)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return summary


def multi_drone(
    table: PredictionTable,
    sim: SimConfig,
    policy: Policy,
    traces: list[BandwidthTrace],
    episodes: int,
    out: Path,
    reg: OffloadRegression,
    pool: Executor,
) -> dict[str, Any]:
    from train.scheduler.multi_drone import ALLOCATORS, fleet_study

    by_level = {_level(t.name): t for t in traces if t.name.endswith("_0")}
    four = [by_level[lv] for lv in LEVELS]  # B1..B4, as the paper's four drones
    res: dict[str, Any] = {"regression": reg.to_json(), "lambda": {}, "drones": {}}
    lambdas = [4, 6, 8, 10, 12]
    counts = [1, 2, 4, 6, 8, 10, 12, 15]
    jobs = {
        (a, "lambda", c): pool.submit(fleet_study, table, sim, policy, four, 4, c, a, reg, episodes)
        for a in ALLOCATORS
        for c in lambdas
    } | {
        (a, "drones", n): pool.submit(
            fleet_study, table, sim, policy, traces, n, 12.0, a, reg, episodes
        )
        for a in ALLOCATORS
        for n in counts
    }
    for a in ALLOCATORS:
        res["lambda"][a] = [
            {"cores": c, **_fleet_row(jobs[(a, "lambda", c)].result())} for c in lambdas
        ]
        res["drones"][a] = [
            {"drones": n, **_fleet_row(jobs[(a, "drones", n)].result())} for n in counts
        ]
        print(f"  multi-drone {a}: done", flush=True)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for a in ALLOCATORS:
        axes[0].plot(lambdas, [r["qon"] for r in res["lambda"][a]], "o-", label=a)
        axes[1].plot(counts, [r["qon"] for r in res["drones"][a]], "o-", label=a)
    axes[0].set_xlabel("edge cores (4 drones)")
    axes[1].set_xlabel("drones (12 edge cores)")
    for ax in axes:
        ax.set_ylabel("mean QoN")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "multi_drone.png", dpi=110)
    plt.close(fig)
    return res


def _fleet_row(r: Any) -> dict[str, float]:
    return {"qon": r.qon, "latency_ms_mean": r.latency_ms_mean, "offload_ratio": r.offload_ratio}


def offload_figure(rows: list[dict[str, Any]], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(4.6, 3.2))
    for c in sorted({float(r["edge_cores"]) for r in rows}):
        sel = [r for r in rows if float(r["edge_cores"]) == c]
        ax.semilogx(
            [r["mean_bandwidth_mbit_s"] for r in sel],
            [r["offload_ratio"] for r in sel],
            "o-",
            label=f"{c:g} cores",
        )
    ax.set_xlabel("mean bandwidth (Mbit/s)")
    ax.set_ylabel("offloading ratio")
    ax.set_title("trained a3d policy")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


VERSUS_CORES = (1.0, 2.0, 4.0, 8.0)
VERSUS_POLICIES = ("a3d", "a3d-a2c")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hsdpa", type=Path, default=default_hsdpa_dir())
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--table", type=Path)
    ap.add_argument("--policy-dir", type=Path)
    ap.add_argument("--skip-multi", action="store_true")
    ap.add_argument(
        "--regression",
        choices=("policy", "shipped"),
        default="policy",
        help="the allocator's R(b): fitted on the a3d policy's offloading ratio (default) "
        "or groundstation's shipped one",
    )
    ap.add_argument("--episodes", type=int, default=3, help="multi-drone episodes per point")
    ap.add_argument("--workers", type=int, default=2, help="evaluation processes")
    ns = ap.parse_args()
    out: Path = ns.out
    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    table = load_table(ns.table)
    sim = sim_config()
    policies = load_policies(POLICIES, ns.policy_dir, table, sim)
    synth = heldout_traces()
    print("evaluating on the synthetic held-out set", flush=True)
    pool = ProcessPoolExecutor(ns.workers)
    rows, records = evaluate(table, synth, policies, sim, workers=ns.workers)
    hsdpa_rows: list[dict[str, Any]] = []
    held: list[BandwidthTrace] = []
    if ns.hsdpa is not None:
        held = hsdpa_heldout(load_trace_dir(ns.hsdpa))
        print(f"evaluating on {len(held)} held-out HSDPA traces", flush=True)
        hsdpa_rows, _ = evaluate(table, held, policies, sim, workers=ns.workers)
    (data / "eval_synthetic.json").write_text(json.dumps(rows, indent=1) + "\n")
    (data / "eval_hsdpa.json").write_text(json.dumps(hsdpa_rows, indent=1) + "\n")
    results: dict[str, Any] = {
        "qon_per_level": qon_per_trace_figure(rows, hsdpa_rows, out / "qon_per_trace.png"),
        "b3_distributions": cdf_figures(records, "b3", out),
        "latency_per_level": {
            p: {
                lv: float(
                    np.mean(
                        [
                            r["latency_ms_mean"]
                            for r in rows
                            if r["policy"] == p and _level(r["trace"]) == lv
                        ]
                    )
                )
                for lv in LEVELS
            }
            for p in POLICIES
        },
        "training": training_figure(data, out / "training_curves.png"),
        "action_shares": {
            p: action_shares(records, p, _level) for p in ("a3d", "a3d-a2c", "a3d-noeie")
        },
    }
    print("against every fixed action, and the oracle's windows", flush=True)
    sets = {"synthetic": synth}
    if ns.hsdpa is not None:
        sets["hsdpa"] = held
    vs = versus_fixed_sets(
        table,
        sets,
        policies,
        sim,
        data / "fixed_rows.json",
        VERSUS_CORES,
        VERSUS_POLICIES,
        ns.workers,
    )
    (data / "versus_fixed.json").write_text(json.dumps(vs, indent=1) + "\n")
    results["versus_fixed"] = vs
    print(versus_fixed_markdown(vs, ["a3d", "a3d-a2c"]), flush=True)
    a3d_pol = policies["a3d"]
    assert a3d_pol is not None
    diag_jobs = {
        f"{c:g}": pool.submit(window_diagnostics, table, synth, a3d_pol, sim, c, _level)
        for c in (1.0, 4.0)
    }
    diag = {c: j.result() for c, j in diag_jobs.items()}
    (data / "diagnostics.json").write_text(json.dumps(diag, indent=1) + "\n")
    a3d = policies["a3d"]
    assert a3d is not None
    print("offloading ratio against bandwidth", flush=True)
    orows = [
        r
        for j in [
            pool.submit(offload_ratio_rows, table, sim, a3d, synth, bandwidths=(b,))
            for b in BANDWIDTH_GRID_MBIT_S
        ]
        for r in j.result()
    ]
    write_offload_csv(
        orows,
        data / "offload_ratio_a3d.csv",
        [
            "offloading ratio of the trained a3d scheduler (a3d/scheduler/data/a3d.npz) "
            "in the numerical environment",
            "procedure: scripts/scheduler_figures.py; the 8 synthetic held-out traces "
            "scaled to each mean bandwidth; the table's eval flights; consecutive 100 s "
            "episodes; ratio = windows run on the edge / windows",
            f"onboard profile {sim.latency.onboard.name}, edge profile "
            f"{sim.latency.edge.name}, RTT {sim.latency.rtt_s} s, offload deadline = "
            "onboard latency at the resolution, edge back-off 2 s after 2 timeouts",
        ],
    )
    offload_figure(orows, out / "offload_ratio.png")
    if not ns.skip_multi:
        print("multi-drone study", flush=True)
        # R(b) of the policy that flies, as the paper fits it (Sec. VI-A), and the
        # allocator's shipped one; the figure shows the one --regression names
        fitted = fit_log_regression(
            [float(str(r["mean_bandwidth_mbit_s"])) for r in orows],
            [float(str(r["offload_ratio"])) for r in orows],
            source="least squares on docs/figures/data/offload_ratio_a3d.csv",
        )
        regs = {"policy": fitted, "shipped": load_regression()}
        other = "shipped" if ns.regression == "policy" else "policy"
        results[f"multi_drone_{other}_regression"] = multi_drone(
            table, sim, a3d, synth, ns.episodes, out, regs[other], pool
        )
        results["multi_drone"] = multi_drone(
            table, sim, a3d, synth, ns.episodes, out, regs[ns.regression], pool
        )
    pool.shutdown()
    (data / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote figures and data into {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
