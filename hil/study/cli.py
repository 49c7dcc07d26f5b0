"""``a3d study NAME``: the paper's closed-loop flight experiments as reproducible sweeps.

Heavy imports (the flight, torch, Ray, matplotlib) happen inside the handler so that
``a3d --help`` stays fast and needs none of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.study.grid import ALLOCATORS, STUDIES, StudyDef, StudyOptions


def _list_of(kind: Callable[[str], Any], what: str) -> Callable[[str], tuple[Any, ...]]:
    def parse(text: str) -> tuple[Any, ...]:
        try:
            values = tuple(kind(v.strip()) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"expected at least one {what}")
        return values

    return parse


def _positive(text: str) -> float:
    v = float(text)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(text)
    return v


def _names(text: str) -> str:
    return text


_floats = _list_of(_positive, "positive numbers")
_ints = _list_of(int, "integers")
_strs = _list_of(_names, "names")

# study -> (option, dest, help) of its swept values
SWEPT_OPTION = {
    "latency": ("--latency-s", "forced end-to-end latencies L [s]"),
    "vmax": ("--v-max", "v_max values [m/s]"),
    "bandwidth": ("--bandwidth-mbit", "constant link rates [Mbit/s] (default the levels B1..B4)"),
    "epsilon": ("--epsilon", "epsilons [rad] the QoN is recomputed at"),
    "multi-drone": ("--edge-cores", "lambda: the edge cores the allocator divides"),
}


def _add_study(sub: argparse._SubParsersAction[Any], s: StudyDef) -> None:
    from a3d.scheduler.policies import POLICY_NAMES

    p = sub.add_parser(
        s.name,
        help=s.help,
        description=f"{s.help[0].upper()}{s.help[1:]}. Every flight is a virtual-time "
        "flight (`a3d hil run --clock virtual`); its row is kept in --out keyed by its spec, "
        "so a rerun flies only what is missing and a killed study resumes.",
    )
    add = p.add_argument
    add("--routes", type=_strs, default="campus", help="routes, names or files (%(default)s)")
    if s.name != "latency":
        add(
            "--policies",
            type=_strs,
            default=",".join(s.default_policies),
            help=f"scheduler policies, of {', '.join(POLICY_NAMES)} (%(default)s)"
            + ("; the drones' policy" if s.name == "multi-drone" else ""),
        )
    add("--seeds", type=int, default=10, help="seeds 0..N-1 per cell (%(default)s)")
    if s.name in SWEPT_OPTION:
        opt, what = SWEPT_OPTION[s.name]
        values = ",".join(f"{v:g}" for v in s.default_values)
        add(opt, dest="values", type=_floats, default=values, help=f"{what} (%(default)s)")
    if s.name == "multi-drone":
        add("--drones", type=_ints, default="4", help="N: drones flying at once (%(default)s)")
        add(
            "--allocators",
            type=_strs,
            default=",".join(ALLOCATORS),
            help="the edge's allocators (%(default)s)",
        )
    else:
        add("--edge-cores", type=_positive, default=4.0, help="lambda, the edge's cores (4)")
    if s.sweeps_traces:
        add(
            "--traces",
            type=_strs,
            default=None,
            help="bandwidth traces (file, synthetic:NAME, const:MBIT), several pooled into "
            "each cell (default: the flight's, synthetic:synth_b1_0)",
        )
    if s.name != "vmax":
        add("--v-max", type=_positive, default=3.0, help="v_max [m/s] (3)")
    if s.name not in ("latency", "multi-drone"):
        add("--action", default=None, help="the action of policy fixed, e.g. 448/edge-q60")
    if s.name != "latency":
        add("--device-profile", default="up_core", help="onboard device profile (%(default)s)")
    add("--edge-profile", default="paper_workstation", help="edge device profile (%(default)s)")
    add(
        "--time-limit",
        type=_positive,
        default=None,
        help="seconds of flight at most (default: 3x the route at v_max + 60)",
    )
    add("--weights", default=None, help="the navigation model's weight set folder")
    add("--out", type=Path, default=None, help=f"results directory (default studies/{s.name})")
    add(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local worker processes, or tasks on a Ray cluster (%(default)s)",
    )
    add("--workers", type=int, default=None, help="local worker processes (default: the cores)")
    add("--ray-address", default=None, help="HOST:PORT of a running Ray cluster")
    add("--json", action="store_true", help="print the summary rows as JSON")
    add("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_study, study=s.name)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "study",
        help="closed-loop studies: sweeps of virtual-time flights with 95%% intervals",
        description="The paper's flight experiments as grids of virtual-time flights over "
        "seeds, run on local worker processes or a Ray cluster; each writes its rows, "
        "summary, figure and report to --out.",
    )
    ssub = p.add_subparsers(dest="study_name", metavar="STUDY", required=True)
    for s in STUDIES.values():
        _add_study(ssub, s)


def _options(ns: argparse.Namespace) -> StudyOptions:
    from hil.scenario.spec import FlightSpec

    study = STUDIES[ns.study]
    base = FlightSpec(clock="virtual", time_limit_s=ns.time_limit, weights=ns.weights)
    base = dataclasses.replace(
        base,
        edge_profile=ns.edge_profile,
        **{"v_max_m_s": ns.v_max} if study.name != "vmax" else {},
        **{"edge_cores": ns.edge_cores} if study.name != "multi-drone" else {},
        **{"device_profile": ns.device_profile} if study.name != "latency" else {},
        **{"action": ns.action} if getattr(ns, "action", None) else {},
    )
    values = ns.values if study.name in SWEPT_OPTION else ()
    return StudyOptions(
        routes=ns.routes,
        policies=getattr(ns, "policies", ()) if study.name != "latency" else (),
        seeds=ns.seeds,
        values=() if study.name == "epsilon" else values,
        traces=getattr(ns, "traces", None) or (),
        allocators=getattr(ns, "allocators", ()),
        drones=getattr(ns, "drones", ()),
        base=base,
    )


def check_grid(opts: StudyOptions) -> None:
    """Fail at once on a name that would fail every flight of the study: its routes,
    policies and traces (a flight that fails for other reasons is a failed row)."""
    from a3d.errors import ConfigError
    from a3d.scheduler.policies import POLICY_NAMES
    from hil.link.trace_spec import resolve_trace
    from hil.world.route_io import load_route

    for route in opts.routes:
        load_route(route)
    for p in opts.policies:
        if p not in POLICY_NAMES:
            raise ConfigError(f"--policies: unknown policy {p!r}; known: {', '.join(POLICY_NAMES)}")
        if p == "fixed" and not opts.base.action:
            raise ConfigError("--policies fixed needs --action (e.g. 448/edge-q60)")
    for trace in opts.traces:
        resolve_trace(trace)


def _cmd_study(ns: argparse.Namespace) -> int:
    from hil.study.engines import make_engine
    from hil.study.report import fmt_num
    from hil.study.run import REPORT_MD, run_study

    study = STUDIES[ns.study]
    opts = _options(ns)
    check_grid(opts)
    engine = make_engine(ns.engine, ns.workers, ns.ray_address)
    out = ns.out or Path("studies") / study.name
    result = run_study(
        study,
        opts,
        out,
        engine,
        epsilons=ns.values if study.name == "epsilon" else (),
        command="a3d " + shlex.join(sys.argv[1:]),
        quiet=ns.quiet,
    )
    if ns.json:
        print(json.dumps([c.json_row() for c in result.cells], indent=1), flush=True)
        return 0
    for c in result.cells:
        x = "-" if c.x is None else f"{c.x:g}"
        print(
            f"{c.route} {c.policy} {c.x_name}={x}: n {c.n}, completed "
            f"{fmt_num(c.completed_frac, 2)}, distance {fmt_num(c.distance_m_mean)} m "
            f"[{fmt_num(c.distance_m_ci95_lo)}, {fmt_num(c.distance_m_ci95_hi)}], QoN "
            f"{fmt_num(c.qon_mean, 3)}, p50 {fmt_num(c.latency_ms_p50_mean, 0)} ms"
        )
    print(
        f"{result.flown} flights flown now ({result.failed} failed), {result.skipped} done "
        f"before; report: {out / REPORT_MD}"
    )
    return 0
