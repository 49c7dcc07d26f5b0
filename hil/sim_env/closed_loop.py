"""Closed-loop check: does a policy's open-loop gain show in flight distance?

The numerical environment is open loop (the recorded flights do not react to the
decisions). This flies policies in the HIL virtual-time mode
(:func:`hil.scenario.virtual_flight.run_virtual_flight`: the onboard app's own loop,
the real model on rendered frames, the mock autopilot's airframe) over several seeds;
seed ``i`` flies held-out trace ``i mod len(traces)``, and every policy flies the same
(seed, trace) pairs, so the difference between two policies is paired.
"""

from __future__ import annotations

import math
import statistics
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

# two-sided 95% quantiles of Student's t for 1..30 degrees of freedom
_T95 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip


def mean_ci95(xs: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% t-interval (NaN for fewer than two values)."""
    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, math.nan
    df = len(xs) - 1
    t = _T95[df - 1] if df <= len(_T95) else 1.96
    return m, t * statistics.stdev(xs) / math.sqrt(len(xs))


def fly(
    policy: str,
    seeds: Sequence[int],
    traces: Sequence[str],
    route: str,
    v_max_m_s: float,
    edge_cores: float,
    action: str | None = None,
) -> list[dict[str, Any]]:
    """One virtual-time flight per seed; each flight's summary (distance, QoN, end)."""
    from hil.scenario.spec import FlightSpec
    from hil.scenario.virtual_flight import run_virtual_flight

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in seeds:
            trace = traces[s % len(traces)]
            spec = FlightSpec(
                route=route,
                policy=policy,
                action=action,
                traces=(trace,),
                v_max_m_s=v_max_m_s,
                edge_cores=edge_cores,
                seed=s,
                clock="virtual",
                log=Path(tmp) / f"{s}.mcap",
            )
            r = run_virtual_flight(spec)
            out.append(
                {
                    "policy": policy if action is None else f"fixed:{action}",
                    "seed": s,
                    "trace": trace,
                    "distance_m": r.distance_m,
                    "completed": r.completed,
                    "qon": r.qon,
                    "latency_ms_p50": r.latency_ms_p50,
                    "offload_ratio": r.offload_ratio,
                    "end_reason": r.end_reason,
                }
            )
    return out


def summarize(runs: Sequence[dict[str, Any]], reference: str) -> dict[str, dict[str, float]]:
    """Per policy: mean distance and QoN with 95% intervals, finished flights, and the
    paired distance difference against ``reference`` (same seeds)."""
    by: dict[str, dict[int, dict[str, Any]]] = {}
    for r in runs:
        by.setdefault(r["policy"], {})[r["seed"]] = r
    ref = by.get(reference, {})
    out = {}
    for p, flights in by.items():
        d = [f["distance_m"] for f in flights.values()]
        q = [f["qon"] for f in flights.values() if math.isfinite(f["qon"])]
        dm, dh = mean_ci95(d)
        qm, qh = mean_ci95(q) if q else (math.nan, math.nan)
        row = {
            "flights": float(len(d)),
            "completed": float(sum(f["completed"] for f in flights.values())),
            "distance_m": dm,
            "distance_ci95_m": dh,
            "qon": qm,
            "qon_ci95": qh,
        }
        common = sorted(set(flights) & set(ref))
        if p != reference and len(common) >= 2:
            diff = [flights[s]["distance_m"] - ref[s]["distance_m"] for s in common]
            row["minus_reference_m"], row["minus_reference_ci95_m"] = mean_ci95(diff)
        out[p] = row
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hil.sim_env.closed_loop``: fly the policies, write the runs and the
    summary as JSON (one policy per process: ``--policies`` and ``--merge`` compose)."""
    import argparse
    import json
    import platform

    ap = argparse.ArgumentParser(description="closed-loop check over seeds (virtual time)")
    ap.add_argument("--policies", default="a3d,a3d-a2c,fixed:448/edge-q60")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--route", default="campus")
    ap.add_argument("--v-max", type=float, default=3.0)
    ap.add_argument("--edge-cores", type=float, default=4.0)
    ap.add_argument(
        "--traces",
        default=",".join(f"synthetic:synth_b{k}_0" for k in (1, 2, 3, 4)),
        help="seed i flies trace i mod their number",
    )
    ap.add_argument("--reference", default="a3d-a2c")
    ap.add_argument("--out", type=Path, required=True)
    ns = ap.parse_args(argv)
    old = json.loads(ns.out.read_text()) if ns.out.is_file() else {}
    runs: list[dict[str, Any]] = list(old.get("runs", []))
    for p in [x.strip() for x in ns.policies.split(",") if x.strip()]:
        name, action = ("fixed", p.removeprefix("fixed:")) if p.startswith("fixed:") else (p, None)
        runs = [r for r in runs if r["policy"] != p]
        runs += fly(
            name, range(ns.seeds), ns.traces.split(","), ns.route, ns.v_max, ns.edge_cores, action
        )
    out = {
        "route": ns.route,
        "v_max_m_s": ns.v_max,
        "edge_cores": ns.edge_cores,
        "traces": ns.traces.split(","),
        "cpu": platform.processor() or platform.machine(),
        "summary": summarize(runs, ns.reference),
        "runs": runs,
    }
    ns.out.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
