"""Fit the imperfect perceiver to a model: its steering error along real flights, as a
bias, a spread and a correlation length.

    .venv/bin/python experiments/scripts/error_correlation.py LOG_OR_STUDY_DIR... [--json]

For every decision of each flight log (an `a3d hil run` or `a3d study` flight; a study
folder stands for the logs in its ``logs/``), the decision's steering beside the
geometric label at the pose its frame was captured from (train.nav.flight_labels, what `a3d
model flight-check` compares), fitted as ``prediction = K x label + B + noise``: one
gain K for all flights (under 1: the model under-steers; fitted in the bends, where a
gain decides a flight), a bias B per flight (what the
look gives the model, plus the slow part of the noise a flight cannot tell from it),
and the noise's spread and autocorrelation against the distance flown between two
decisions. The correlation length is where the pooled autocorrelation falls to 1/e. The
printed ``--pilot label:K,noise=S,corr=L`` flies the geometric pilot with that error
(docs/hil.md), so a study can ask what such a model would do at other latencies or on
other routes. Numbers in experiments/2026-12-24-fitted-perceiver.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError

LAG_EDGES_M = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
GAIN_FROM_RAD = 0.2


def flight_logs(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted((p / "logs").glob("*.mcap")) or sorted(p.glob("*.mcap"))
            if not found:
                raise ConfigError(f"{p}: no flight logs (*.mcap) in it or in its logs/")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise ConfigError(f"{p}: no such flight log or study folder")
    return out


def autocorrelation(
    flights: list[tuple[np.ndarray, np.ndarray]], edges: tuple[float, ...] = LAG_EDGES_M
) -> list[dict[str, float]]:
    """The pooled autocorrelation of each flight's demeaned error by the distance between
    two of its decisions, per ``edges`` bin: ``(s_m, error_rad)`` per flight."""
    num = np.zeros(len(edges) - 1)
    cnt = np.zeros(len(edges) - 1)
    sq = 0.0
    n = 0
    for s, e in flights:
        e = e - e.mean()
        sq += float(np.sum(e * e))
        n += len(e)
        for k in range(1, len(e)):
            ds = np.abs(s[k:] - s[:-k])
            if ds.min() >= edges[-1]:
                break
            idx = np.digitize(ds, edges) - 1
            ok = (idx >= 0) & (idx < len(num))
            np.add.at(num, idx[ok], (e[k:] * e[:-k])[ok])
            np.add.at(cnt, idx[ok], 1)
    var = sq / max(n, 1)
    rows = []
    for (lo, hi), c, v in zip(itertools.pairwise(edges), cnt, num, strict=True):
        if c:
            rows.append({"lo_m": lo, "hi_m": hi, "pairs": int(c), "rho": float(v / c / var)})
    return rows


def correlation_length_m(rows: list[dict[str, float]]) -> float:
    """Where the autocorrelation falls to 1/e, between the bins' mid-points (log-linear);
    the last mid-point when it never does, 0 when the first bin is already below."""
    target = math.exp(-1.0)
    mids = [(0.5 * (r["lo_m"] + r["hi_m"]), r["rho"]) for r in rows]
    if not mids or mids[0][1] <= target:
        return 0.0
    for (x0, r0), (x1, r1) in itertools.pairwise(mids):
        if r1 <= target:
            if r1 <= 0.0:
                return x0 + (x1 - x0) * (r0 - target) / (r0 - r1)
            t = (math.log(r0) - math.log(target)) / (math.log(r0) - math.log(r1))
            return x0 + t * (x1 - x0)
    return mids[-1][0]


def fit_gain(flights: list[tuple[np.ndarray, np.ndarray]], min_label_rad: float = 0.0) -> float:
    """The slope K of prediction on label with an intercept per flight (the look's bias
    is its own, the under-steer the model's), from the decisions whose |label| is at
    least ``min_label_rad``: ``(label_rad, prediction_rad)`` per flight."""
    num = den = 0.0
    for x_all, y_all in flights:
        keep = np.abs(x_all) >= min_label_rad
        if keep.sum() < 2:
            continue
        x, y = x_all[keep], y_all[keep]
        dx = x - x.mean()
        num += float(np.sum(dx * (y - y.mean())))
        den += float(np.sum(dx * dx))
    return num / den if den > 0.0 else 1.0


def main(argv: list[str] | None = None) -> int:
    from train.nav.flight_labels import decisions_vs_labels

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", type=Path, nargs="+", help="flight logs or study folders")
    ap.add_argument(
        "--gain-from-rad",
        type=float,
        default=GAIN_FROM_RAD,
        help="fit the gain on decisions with |label| at least this (default: "
        f"{GAIN_FROM_RAD}, the bends; on straights the label's small centring asks are "
        "where a model's look-dependent cues dominate, and they would set the gain)",
    )
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ns = ap.parse_args(argv)
    try:
        flights = [d for d in map(decisions_vs_labels, flight_logs(ns.paths)) if len(d) >= 3]
    except ConfigError as exc:
        print(f"error_correlation: {exc}", file=sys.stderr)
        return 2
    if not flights:
        print("error_correlation: no flight with 3 decisions or more", file=sys.stderr)
        return 2
    gain = fit_gain([(d.label_rad, d.prediction_rad) for d in flights], ns.gain_from_rad)
    per: list[dict[str, Any]] = []
    series = []
    for d in flights:
        e = d.prediction_rad - gain * d.label_rad
        bias = float(e.mean())
        series.append((d.s_m, e))
        per.append(
            {
                "route": d.route.name,
                "decisions": len(d),
                "distance_m": round(float(d.s_m[-1] - d.s_m[0]), 1),
                "bias_rad": round(bias, 4),
                "spread_rad": round(float(e.std()), 4),
                "rmse_rad": round(float(np.sqrt(np.mean(d.error_rad**2))), 4),
            }
        )
    rows = autocorrelation(series)
    length = correlation_length_m(rows)
    w = np.array([f["decisions"] for f in per], dtype=float)
    spread = float(np.sqrt(np.average([f["spread_rad"] ** 2 for f in per], weights=w)))
    biases = np.array([f["bias_rad"] for f in per])
    summary = {
        "flights": len(per),
        "gain": round(gain, 3),
        "spread_rad": round(spread, 4),
        "bias_rad_mean": round(float(biases.mean()), 4),
        "bias_rad_rms": round(float(np.sqrt(np.mean(biases**2))), 4),
        "correlation_length_m": round(length, 2),
        "pilot": f"label:{gain:.2f},noise={spread:.3f},corr={length:.1f}",
    }
    if ns.json:
        json.dump({"summary": summary, "flights": per, "autocorrelation": rows}, sys.stdout)
        print()
        return 0
    print(
        f"prediction = {gain:.2f} x label (fitted where |label| >= {ns.gain_from_rad:g} rad) "
        "+ a bias per flight + noise\n\n"
        "| route | decisions | distance m | RMSE rad | bias rad | spread rad |\n"
        "|---|---|---|---|---|---|"
    )
    for f in per:
        print(
            f"| {f['route']} | {f['decisions']} | {f['distance_m']} | {f['rmse_rad']:.3f} "
            f"| {f['bias_rad']:+.3f} | {f['spread_rad']:.3f} |"
        )
    print("\n| distance between decisions m | pairs | autocorrelation |")
    print("|---|---|---|")
    for r in rows:
        print(f"| {r['lo_m']:g}-{r['hi_m']:g} | {r['pairs']} | {r['rho']:.2f} |")
    print(
        f"\n{summary['flights']} flights: gain {gain:.2f}, spread {spread:.3f} rad, bias "
        f"{biases.mean():+.3f} rad mean, {summary['bias_rad_rms']:.3f} rms over flights; "
        f"correlation length {length:.1f} m\n--pilot {summary['pilot']} (add bias=B for "
        "one look's bias)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
