"""A study's rows summarised per cell: means, 95% intervals, completion. Pure.

A cell is (route, policy, x): its flights are its seeds (and, where a study pools them,
its traces). Flights that failed, or have not flown yet, do not count in ``n``; they are
counted apart. A multi-drone flight is one sample of each metric (the mean over its
drones, as its summary has it), and its completion counts per drone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from studies.grid import Trial
from studies.stats import bootstrap_mean_ci, mean_ci

# A route counts as flown when at least this share of its flights completed it (the
# model card's closed-loop targets: >= 9 of 10 seeds, >= 80% on routes of other looks).
ROUTE_FLOWN_SHARE = 0.8

# The keys of a summary row as ``a3d study ... --json`` prints them, in this order.
JSON_KEYS = (
    "study",
    "route",
    "policy",
    "command_law",
    "x_name",
    "x",
    "n",
    "completed_frac",
    "distance_m_mean",
    "distance_m_ci95_lo",
    "distance_m_ci95_hi",
    "qon_mean",
    "latency_ms_p50_mean",
)


@dataclass(frozen=True)
class CellSummary:
    study: str
    route: str
    policy: str
    command_law: str
    x_name: str
    x: float | None
    n: int  # flights that flew (status ok)
    completed_frac: float
    distance_m_mean: float
    distance_m_ci95_lo: float
    distance_m_ci95_hi: float
    qon_mean: float
    latency_ms_p50_mean: float
    # Beyond the --json row (summary.csv, the report):
    flights: int  # flights of the cell in the grid
    failed: int
    qon_ci95_lo: float
    qon_ci95_hi: float
    offload_ratio_mean: float

    def json_row(self) -> dict[str, Any]:
        """The --json row: exactly :data:`JSON_KEYS`, NaN as None."""
        d = asdict(self)
        return {k: _finite_or_none(d[k]) for k in JSON_KEYS}


def _finite_or_none(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _num(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def completion(summary: Mapping[str, Any]) -> tuple[int, int]:
    """(completed, flown) counting drones: a multi-drone flight counts each of them."""
    drones = summary.get("drones") or []
    if drones:
        return sum(bool(d["completed"]) for d in drones), len(drones)
    return int(bool(summary["completed"])), 1


def cell_of(t: Trial, x: float | None) -> tuple[str, str, str, str, float | None]:
    return (t.route, t.policy, t.command_law, t.x_name, x)


def summarise(
    study: str,
    trials: Sequence[Trial],
    rows: Mapping[str, Mapping[str, Any]],
    *,
    epsilons: Sequence[float] = (),
    qon_at: Mapping[str, Mapping[float, float]] | None = None,
) -> list[CellSummary]:
    """One summary per cell, in the grid's order.

    For the epsilon study (``epsilons`` given) every flight counts in one cell per
    epsilon, its QoN at that epsilon taken from ``qon_at[key][epsilon]`` (recomputed from
    its log); everything else about a flight is the same at every epsilon.
    """
    cells: dict[tuple[str, str, str, str, float | None], list[Trial]] = {}
    for t in trials:
        for x in epsilons or (t.x,):
            cells.setdefault(cell_of(t, x), []).append(t)
    out: list[CellSummary] = []
    for (route, policy, law, x_name, x), members in cells.items():
        ok = [(t, rows[t.key]) for t in members if rows.get(t.key, {}).get("status") == "ok"]
        failed = sum(rows.get(t.key, {}).get("status") == "failed" for t in members)
        sums = [r["summary"] for _, r in ok]
        done = [completion(s) for s in sums]
        flown = sum(f for _, f in done)
        if epsilons:
            assert qon_at is not None and x is not None
            qons = [qon_at[t.key][x] for t, _ in ok]
        else:
            qons = [_num(s["qon"]) for s in sums]
        dist = mean_ci(_num(s["distance_m"]) for s in sums)
        qon = mean_ci(qons)
        out.append(
            CellSummary(
                study=study,
                route=route,
                policy=policy,
                command_law=law,
                x_name=x_name,
                x=x,
                n=len(ok),
                completed_frac=sum(c for c, _ in done) / flown if flown else math.nan,
                distance_m_mean=dist.mean,
                distance_m_ci95_lo=dist.lo,
                distance_m_ci95_hi=dist.hi,
                qon_mean=qon.mean,
                latency_ms_p50_mean=mean_ci(_num(s["latency_ms_p50"]) for s in sums).mean,
                flights=len(members),
                failed=failed,
                qon_ci95_lo=qon.lo,
                qon_ci95_hi=qon.hi,
                offload_ratio_mean=mean_ci(_num(s["offload_ratio"]) for s in sums).mean,
            )
        )
    return out


@dataclass(frozen=True)
class DroneCell:
    """One drone of a multi-drone cell over its seeds."""

    route: str
    policy: str
    command_law: str
    x_name: str
    x: float | None
    drone_id: str
    trace: str
    n: int
    completed_frac: float
    distance_m_mean: float
    qon_mean: float
    latency_ms_p50_mean: float


def per_drone(trials: Sequence[Trial], rows: Mapping[str, Mapping[str, Any]]) -> list[DroneCell]:
    """Each drone of each multi-drone cell: its mean distance, QoN and latency."""
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for t in trials:
        row = rows.get(t.key, {})
        if row.get("status") != "ok":
            continue
        for d in row["summary"].get("drones") or []:
            groups.setdefault((*cell_of(t, t.x), d["drone_id"], d["trace"]), []).append(d)
    out = []
    for (route, policy, law, x_name, x, drone_id, trace), ds in groups.items():
        out.append(
            DroneCell(
                route,
                policy,
                law,
                x_name,
                x,
                drone_id,
                trace,
                n=len(ds),
                completed_frac=sum(bool(d["completed"]) for d in ds) / len(ds),
                distance_m_mean=mean_ci(_num(d["distance_m"]) for d in ds).mean,
                qon_mean=mean_ci(_num(d["qon"]) for d in ds).mean,
                latency_ms_p50_mean=mean_ci(_num(d["latency_ms_p50"]) for d in ds).mean,
            )
        )
    return out


@dataclass(frozen=True)
class RouteSetSummary:
    """One (policy, x) over every route of the study: each route weighs the same."""

    policy: str
    command_law: str
    x_name: str
    x: float | None
    routes: int  # routes with flown flights
    flights: int
    completed_frac: float  # mean over the routes of each route's completed share
    completed_ci95_lo: float  # percentile bootstrap over the routes
    completed_ci95_hi: float
    routes_flown: int  # routes completed on >= ROUTE_FLOWN_SHARE of their flights


def over_routes(cells: Sequence[CellSummary]) -> list[RouteSetSummary]:
    """Each (policy, x) of a study of two or more routes, pooled over its routes, in the
    order the cells come; none for a one-route study."""
    groups: dict[tuple[str, str, str, float | None], list[CellSummary]] = {}
    for c in cells:
        if c.n > 0 and math.isfinite(c.completed_frac):
            groups.setdefault((c.policy, c.command_law, c.x_name, c.x), []).append(c)
    out: list[RouteSetSummary] = []
    for (policy, law, x_name, x), members in groups.items():
        if len({c.route for c in members}) < 2:
            continue
        shares = [c.completed_frac for c in members]
        ci = bootstrap_mean_ci(shares)
        out.append(
            RouteSetSummary(
                policy=policy,
                command_law=law,
                x_name=x_name,
                x=x,
                routes=len(members),
                flights=sum(c.n for c in members),
                completed_frac=ci.mean,
                completed_ci95_lo=ci.lo,
                completed_ci95_hi=ci.hi,
                routes_flown=sum(share >= ROUTE_FLOWN_SHARE - 1e-9 for share in shares),
            )
        )
    return out
