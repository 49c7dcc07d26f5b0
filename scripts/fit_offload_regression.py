"""Fit the allocator's offloading-ratio regression R(b) (paper Sec. VI-A, Fig. 12 right).

    python scripts/fit_offload_regression.py            # = fit TRAINED_CSV (what ships)
    python scripts/fit_offload_regression.py fit obs.csv [--out r.json]
    python scripts/fit_offload_regression.py generate [--out obs.csv]   # the stand-in data

``fit`` takes any CSV with the columns ``mean_bandwidth_mbit_s`` and ``offload_ratio``
(lines starting with ``#`` are comments) and fits ``ratio = a + c ln(b)`` by least
squares. The shipped fit (``groundstation/data/offload_regression.json``) is, as in the
paper, fitted on the *trained* scheduler's behaviour: ``scripts/scheduler_figures.py``
runs the shipped A3D policy over bandwidth traces scaled to a sweep of mean bandwidths
and records the fraction of its tau windows that offloaded in
``docs/figures/data/offload_ratio_a3d.csv``; with no subcommand this script refits that.

``generate`` makes the stand-in data set (``groundstation/data/offload_regression.csv``)
that shipped before the scheduler was trained: the latency-optimal Dynamic rule (the
paper's baseline; ``a3d.scheduler.policies.DynamicPolicy``) decides each 5 s window
offload-or-local from the bandwidth measured over the previous window, over every real
HSDPA trace scaled to each mean bandwidth of a sweep, for two onboard computers (UP
Core, Jetson Nano) and several edge allocations on the paper's workstation profile. It
never touches the shipped fit.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from a3d.errors import A3DError, ConfigError  # noqa: E402
from a3d.timing import TAU_S  # noqa: E402
from groundstation.regression import fit_log_regression  # noqa: E402
from sim.traces import default_hsdpa_dir, hsdpa_missing_message  # noqa: E402
from train.scheduler.offload_ratio import COLUMNS  # noqa: E402

DATA = REPO / "groundstation" / "data"
DEFAULT_CSV = DATA / "offload_regression.csv"
DEFAULT_JSON = DATA / "offload_regression.json"
TRAINED_CSV = REPO / "docs" / "figures" / "data" / "offload_ratio_a3d.csv"
DEFAULT_BANDWIDTHS = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.3, 16.0)
DEFAULT_ONBOARD = ("up_core", "jetson_nano")
DEFAULT_EDGE_CORES = (1.0, 2.0, 4.0)


@dataclass(frozen=True)
class Observation:
    """The Dynamic rule on every trace at one mean bandwidth, onboard computer and share."""

    mean_bandwidth_mbit_s: float
    onboard_profile: str
    edge_profile: str
    edge_cores: float
    traces: int
    windows: int
    offloaded: int
    ratio_std: float  # of the per-trace offloading ratios

    @property
    def ratio(self) -> float:
        return self.offloaded / self.windows


def jpeg_bytes_448_q95() -> tuple[float, str]:
    """The expected 448 px JPEG-95 size: the scheduler's shipped table, else measured on
    renders of the campus route (grayscale, as the drone sends)."""
    try:
        from a3d.scheduler.jpeg_sizes import load_jpeg_sizes

        return load_jpeg_sizes()[(448, 95)], "a3d/scheduler/data/jpeg_sizes.json"
    except ConfigError:
        pass
    from a3d.nav.edge_view import edge_view
    from sim.world.camera import DronePose
    from sim.world.renderer import Renderer
    from sim.world.route_io import load_route

    route = load_route("campus")
    renderer = Renderer(route)
    sizes = []
    for s in np.linspace(5.0, route.length_m - 5.0, 30):
        p = route.centreline.pose_at(float(s))
        img = renderer.render(DronePose.level(p.north_m, p.east_m, p.heading_rad))
        sizes.append(edge_view(img, 448, 95).jpeg_bytes)
    return float(np.median(sizes)), "median of 30 campus-route renders (448 px gray, JPEG 95)"


def generate(
    traces_dir: Path,
    bandwidths: Sequence[float],
    onboard: Sequence[str],
    edge_profile: str,
    edge_cores: Sequence[float],
    jpeg_bytes: float,
) -> list[Observation]:
    from a3d.device_profile import load_edge_profile, load_onboard_profile
    from a3d.scheduler.latency import LatencyModel
    from a3d.scheduler.observation import SchedulerObservation
    from a3d.scheduler.policies import DynamicPolicy
    from sim.traces.loaders import load_trace_dir

    traces = [t for t in load_trace_dir(traces_dir) if t.mean_mbit_s() > 0]
    edge = load_edge_profile(edge_profile)
    out: list[Observation] = []
    for ob in onboard:
        policy = DynamicPolicy(LatencyModel(load_onboard_profile(ob), edge), jpeg_bytes)
        for target in bandwidths:
            # The bandwidth each window's decision sees: the mean over the window before
            # it (what the drone's profiler measured); traces loop.
            estimates = []
            for trace in traces:
                scaled = trace.scaled(target / trace.mean_mbit_s())
                n = max(1, math.floor(trace.duration_s / TAU_S))
                estimates.append(
                    [scaled.mean_between(k * TAU_S, (k + 1) * TAU_S) for k in range(n)]
                )
            for cores in edge_cores:
                per_trace = [
                    sum(
                        policy.act(
                            SchedulerObservation(bandwidth_mbit_s=b, edge_cores=cores)
                        ).offload
                        for b in est
                    )
                    for est in estimates
                ]
                windows = sum(len(e) for e in estimates)
                ratios = [k / len(e) for k, e in zip(per_trace, estimates, strict=True)]
                out.append(
                    Observation(
                        target,
                        ob,
                        edge.name,
                        cores,
                        len(traces),
                        windows,
                        sum(per_trace),
                        float(np.std(ratios)),
                    )
                )
    return out


def write_csv(path: Path, rows: Sequence[Observation], header: Sequence[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        for line in header:
            fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(
                [
                    f"{r.mean_bandwidth_mbit_s:g}",
                    r.onboard_profile,
                    r.edge_profile,
                    f"{r.edge_cores:g}",
                    r.traces,
                    r.windows,
                    r.offloaded,
                    f"{r.ratio:.6f}",
                    f"{r.ratio_std:.6f}",
                ]
            )


def read_csv(path: Path) -> tuple[list[float], list[float], list[str]]:
    """Bandwidths, ratios and the comment lines of an observation CSV."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    comments = [ln[1:].strip() for ln in text.splitlines() if ln.startswith("#")]
    data = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    reader = csv.DictReader(data)
    if not reader.fieldnames or not {"mean_bandwidth_mbit_s", "offload_ratio"} <= set(
        reader.fieldnames
    ):
        raise ConfigError(f"{path}: needs columns mean_bandwidth_mbit_s and offload_ratio")
    b, f = [], []
    n_comments = len(comments)
    for i, row in enumerate(reader, start=2 + n_comments):
        try:
            b.append(float(row["mean_bandwidth_mbit_s"]))
            f.append(float(row["offload_ratio"]))
        except (TypeError, ValueError):
            raise ConfigError(f"{path}:{i}: not numbers: {row}") from None
    return b, f, comments


def fit(csv_path: Path, json_path: Path) -> None:
    b, f, comments = read_csv(csv_path)
    try:
        rel = csv_path.resolve().relative_to(REPO)
    except ValueError:
        rel = csv_path
    source = f"least squares on {len(b)} observations in {rel}"
    if comments:
        source += ": " + comments[0]
    reg = fit_log_regression(b, f, source)
    json_path.write_text(json.dumps(reg.to_json(), indent=2) + "\n")
    print(
        f"R(b) = clip({reg.intercept:.4f} + {reg.slope:.4f} ln(b), 0, 1), "
        f"R^2 = {reg.r_squared:.3f}, n = {reg.samples} -> {json_path}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd")
    g = sub.add_parser("generate", help="observations of the Dynamic rule over HSDPA traces")
    g.add_argument("--traces", type=Path, default=default_hsdpa_dir())
    g.add_argument("--out", type=Path, default=DEFAULT_CSV)
    g.add_argument("--bandwidths", type=float, nargs="+", default=list(DEFAULT_BANDWIDTHS))
    g.add_argument("--onboard", nargs="+", default=list(DEFAULT_ONBOARD))
    g.add_argument("--edge-profile", default="paper_workstation")
    g.add_argument("--edge-cores", type=float, nargs="+", default=list(DEFAULT_EDGE_CORES))
    g.add_argument("--jpeg-bytes", type=float, help="448 px JPEG-95 size (default: measured)")
    fp = sub.add_parser("fit", help="fit R(b) to an observation CSV")
    fp.add_argument("csv", type=Path)
    fp.add_argument("--out", type=Path, default=DEFAULT_JSON)
    ns = parser.parse_args(argv)
    try:
        if ns.cmd is None:
            fit(TRAINED_CSV, DEFAULT_JSON)
        elif ns.cmd == "generate":
            if ns.traces is None:
                raise ConfigError(hsdpa_missing_message())
            jpeg, jpeg_src = (ns.jpeg_bytes, "given") if ns.jpeg_bytes else jpeg_bytes_448_q95()
            rows = generate(
                ns.traces, ns.bandwidths, ns.onboard, ns.edge_profile, ns.edge_cores, jpeg
            )
            header = [
                "STAND-IN DATA: offloading ratio of the latency-optimal Dynamic rule, not of "
                "the trained A3D scheduler (re-fit on the trained policy's behaviour)",
                f"procedure: scripts/fit_offload_regression.py generate; every trace in "
                f"{ns.traces} ({rows[0].traces if rows else 0} HSDPA traces) scaled to each "
                "mean bandwidth; one decision per 5 s window "
                "from the mean bandwidth of the window before (looped trace); offload iff "
                "RTT + JPEG/bandwidth + edge latency < onboard latency at 448 px "
                "(a3d.scheduler DynamicPolicy, LatencyModel RTT)",
                f"onboard profiles {', '.join(ns.onboard)}; edge profile {ns.edge_profile} at "
                f"{', '.join(f'{c:g}' for c in ns.edge_cores)} allocated cores; 448 px JPEG-95 of "
                f"{jpeg:.0f} bytes ({jpeg_src})",
                "one row per (bandwidth, onboard, cores), pooled over the traces: "
                "offload_ratio = offloaded_windows / windows; offload_ratio_std = std of "
                "the per-trace ratios",
            ]
            write_csv(ns.out, rows, header)
            print(f"{len(rows)} observations -> {ns.out}")
        else:
            fit(ns.csv, ns.out)
    except A3DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
