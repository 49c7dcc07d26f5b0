"""``a3d study NAME``: the paper's closed-loop flight experiments as reproducible sweeps.

Heavy imports (the flight, torch, Ray, matplotlib) happen inside the handler so that
``a3d --help`` stays fast and needs none of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from a3d.options.types import (
    CORES,
    COUNT,
    POSITIVE,
    POSITIVE_S,
    add_aliased,
    count,
    input_dir,
    name_or_text_file,
    non_empty,
    output_path,
    parsed_by,
)
from onboard.config import SPEED_M_S
from studies.grid import ALLOCATORS, STUDIES, StudyDef, StudyOptions


def _comma_list(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """One value, or the last release's comma list of them, each checked by ``kind``."""

    def parse(text: str) -> list[Any]:
        values = [kind(v.strip()) for v in text.split(",") if v.strip()]
        if not values:
            raise argparse.ArgumentTypeError(f"expected a value, got {text!r}")
        return values

    parse.__name__ = getattr(kind, "__name__", "value")
    return parse


ROUTE = name_or_text_file("route file")
_routes, _names = _comma_list(ROUTE), _comma_list(non_empty("name"))
_positives, _counts = _comma_list(POSITIVE), _comma_list(count(1, 15))

# study -> (option, help) of its swept values
SWEPT_OPTION = {
    "latency": ("--latency-s", "forced end-to-end latencies L [s]"),
    "vmax": ("--v-max", "v_max values [m/s]"),
    "bandwidth": ("--bandwidth-mbit", "constant link rates [Mbit/s]"),
    "epsilon": ("--epsilon", "epsilons [rad] the QoN is recomputed at"),
    "multi-drone": ("--edge-cores", "lambda: the edge cores the allocator divides"),
}


def _add_list(
    p: argparse.ArgumentParser,
    flag: str,
    old: str | None,
    dest: str,
    kind: Callable[[str], list[Any]],
    help_text: str,
    shown: tuple[Any, ...] | None,
) -> None:
    """A list option: the flag repeated (a value may also be a comma list, as the last
    release's plural option, still accepted hidden)."""
    action = add_aliased(
        p, flag, (old,) if old else (), dest=dest, action="extend", type=kind, default=None,
        metavar=flag.lstrip("-").upper().replace("-", "_"), help=help_text + "; repeatable",
    )  # fmt: skip
    action.shown_default = shown  # type: ignore[attr-defined]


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
    _add_list(p, "--route", "--routes", "routes", _routes, "a route, name or file", ("campus",))
    if s.name != "latency":
        _add_list(
            p,
            "--policy",
            "--policies",
            "policies",
            _comma_list(_policy(POLICY_NAMES)),
            "a scheduler policy" + (", the drones'" if s.name == "multi-drone" else ""),
            s.default_policies,
        )
    add("--seeds", type=COUNT, default=10, help="seeds 0..N-1 per cell")
    if s.name in SWEPT_OPTION:
        opt, what = SWEPT_OPTION[s.name]
        _add_list(p, opt, None, "values", _positives, what, s.default_values)
    if s.name == "multi-drone":
        _add_list(p, "--drones", None, "drones", _counts, "N: drones flying at once", (4,))
        _add_list(
            p,
            "--allocator",
            "--allocators",
            "allocators",
            _comma_list(_choice(ALLOCATORS, "allocator")),
            "an edge allocator",
            ALLOCATORS,
        )
    else:
        add("--edge-cores", type=CORES, default=4.0, help="lambda, the edge's cores")
    if s.sweeps_traces:
        _add_list(
            p,
            "--trace",
            "--traces",
            "traces",
            _comma_list(name_or_text_file("trace file")),
            "a bandwidth trace (file, synthetic:NAME, const:MBIT), several pooled into each "
            "cell (default: the flight's, synthetic:synth_b1_0)",
            None,
        )
    if s.name != "vmax":
        add("--v-max", type=SPEED_M_S, default=3.0, help="v_max [m/s]")
    if s.name not in ("latency", "multi-drone"):
        add(
            "--action",
            default=None,
            type=parsed_by(_parse_action, "action"),
            help="the action of policy fixed, e.g. 448/edge-q60",
        )
    if s.name != "latency":
        add_aliased(
            p,
            "--onboard-profile",
            ("--device-profile",),
            dest="device_profile",
            metavar="PROFILE",
            default="up_core",
            type=name_or_text_file("onboard profile"),
            help="onboard device profile, name or file",
        )
    add(
        "--edge-profile",
        default="paper_workstation",
        type=name_or_text_file("edge profile"),
        help="edge device profile, name or file",
    )
    add_aliased(
        p,
        "--time-limit-s",
        ("--time-limit",),
        dest="time_limit",
        metavar="S",
        type=POSITIVE_S,
        default=None,
        help="flight time at most (default: 3x the route at v_max + 60)",
    )
    add("--weights", default=None, type=input_dir("weight set"), help="the weight set folder")
    add(
        "--pilot",
        default="model",
        type=parsed_by(_parse_pilot, "pilot"),
        help="who decides: the model, or label (label:K): each frame pose's steering label "
        "(times K) and collision label, a perfect perceiver; label:K,bias=B,noise=S adds a "
        "model's error (rad; corr=L correlates the noise over L m of road), near=N,far=F "
        "move the label's look-ahead points (m)",
    )
    add(
        "--out",
        type=output_path("results folder", folder=True),
        default=None,
        help=f"results folder (default: logs/studies/{s.name})",
    )
    add_aliased(
        p,
        "--executor",
        ("--engine",),
        dest="engine",
        choices=("local", "ray"),
        default="local",
        help="where the flights run: local worker processes, or tasks on a Ray cluster",
    )
    add("--workers", type=COUNT, default=None, help="local worker processes (default: the cores)")
    add("--ray-address", default=None, type=non_empty("address"), help="HOST:PORT of a Ray cluster")
    add("--json", action="store_true", help="print the summary rows as JSON")
    add("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_study, study=s.name)


def _policy(names: tuple[str, ...]) -> Callable[[str], str]:
    return _choice(names, "policy")


def _choice(names: tuple[str, ...], what: str) -> Callable[[str], str]:
    def check(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"unknown {what} {text!r}; known: {', '.join(names)}")
        return text

    check.__name__ = what
    return check


def _parse_pilot(text: str) -> Any:
    from sim.geometric_pilot import PilotSpec

    return PilotSpec.parse(text)


def _parse_action(text: str) -> Any:
    from a3d.scheduler.actions import Action

    return Action.parse(text)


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
    from sim.flight.spec import FlightSpec

    study = STUDIES[ns.study]
    weights = str(ns.weights) if ns.weights is not None else None
    base = FlightSpec(clock="virtual", time_limit_s=ns.time_limit, weights=weights, pilot=ns.pilot)
    base = dataclasses.replace(
        base,
        edge_profile=ns.edge_profile,
        **{"v_max_m_s": ns.v_max} if study.name != "vmax" else {},
        **{"edge_cores": ns.edge_cores} if study.name != "multi-drone" else {},
        **{"device_profile": ns.device_profile} if study.name != "latency" else {},
        **{"action": ns.action} if getattr(ns, "action", None) else {},
    )
    values = tuple(ns.values or study.default_values) if study.name in SWEPT_OPTION else ()
    return StudyOptions(
        routes=tuple(ns.routes or ("campus",)),
        policies=tuple(ns.policies or study.default_policies) if study.name != "latency" else (),
        seeds=ns.seeds,
        values=() if study.name == "epsilon" else values,
        traces=tuple(getattr(ns, "traces", None) or ()),
        allocators=tuple(getattr(ns, "allocators", None) or ALLOCATORS)
        if study.name == "multi-drone"
        else (),
        drones=tuple(getattr(ns, "drones", None) or (4,)) if study.name == "multi-drone" else (),
        base=base,
    )


def check_grid(opts: StudyOptions) -> None:
    """Fail at once on a name that would fail every flight of the study: its routes,
    policies and traces (a flight that fails for other reasons is a failed row)."""
    from a3d.errors import ConfigError
    from a3d.scheduler.policies import POLICY_NAMES
    from sim.traces.spec import resolve_trace
    from sim.world.route_io import load_route

    for route in opts.routes:
        load_route(route)
    for p in opts.policies:
        if p not in POLICY_NAMES:
            raise ConfigError(f"--policy: unknown policy {p!r}; known: {', '.join(POLICY_NAMES)}")
        if p == "fixed" and not opts.base.action:
            raise ConfigError("--policy fixed needs --action (e.g. 448/edge-q60)")
    for trace in opts.traces:
        resolve_trace(trace)


def _cmd_study(ns: argparse.Namespace) -> int:
    from studies.executors import make_engine
    from studies.report import fmt_num
    from studies.run import REPORT_MD, run_study
    from studies.summary import over_routes

    study = STUDIES[ns.study]
    opts = _options(ns)
    check_grid(opts)
    engine = make_engine(ns.engine, ns.workers, ns.ray_address)
    out = ns.out or Path("logs") / "studies" / study.name
    result = run_study(
        study,
        opts,
        out,
        engine,
        epsilons=tuple(ns.values or study.default_values) if study.name == "epsilon" else (),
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
    for rs in over_routes(result.cells):
        x = "-" if rs.x is None else f"{rs.x:g}"
        print(
            f"over {rs.routes} routes, {rs.policy} {rs.x_name}={x}: completed "
            f"{fmt_num(rs.completed_frac, 2)} [{fmt_num(rs.completed_ci95_lo, 2)}, "
            f"{fmt_num(rs.completed_ci95_hi, 2)}] (bootstrap over the routes), "
            f"{rs.routes_flown} of {rs.routes} routes flown"
        )
    print(
        f"{result.flown} flights flown now ({result.failed} failed), {result.skipped} done "
        f"before; report: {out / REPORT_MD}"
    )
    return 0
