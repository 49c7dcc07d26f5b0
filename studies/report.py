"""A study's short markdown report and its summary table as CSV. Pure text."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

from studies.summary import ROUTE_FLOWN_SHARE, CellSummary, DroneCell, RouteSetSummary


@dataclass(frozen=True)
class StudyFacts:
    """What the report says about how the study ran."""

    study: str
    command: str
    flights: int
    ok: int
    failed: int
    pending: int
    cpus: Mapping[str, int]  # CPU model name -> flights flown on it
    hosts: int
    figure: str | None  # file name, or None
    figure_note: str | None  # why there is no figure


def fmt_num(v: float | None, digits: int = 1) -> str:
    """A number for a table: "-" when it is undefined."""
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.{digits}f}"


def _x(c: CellSummary) -> str:
    return "-" if c.x is None else f"{c.x:g}"


def _nan(v: Any) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def summary_csv(cells: Sequence[CellSummary]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [f.name for f in fields(CellSummary)]
    w.writerow(names)
    for c in cells:
        d = asdict(c)
        w.writerow(
            ["" if isinstance(d[k], float) and not math.isfinite(d[k]) else d[k] for k in names]
        )
    return buf.getvalue()


def report_markdown(
    facts: StudyFacts,
    cells: Sequence[CellSummary],
    drones: Sequence[DroneCell] = (),
    failures: Sequence[Mapping[str, Any]] = (),
    notes: Sequence[str] = (),
    route_sets: Sequence[RouteSetSummary] = (),
) -> str:
    x_name = cells[0].x_name if cells else "x"
    if x_name == "none":  # the policies study sweeps nothing but the policies
        x_name = "swept"
    out = [
        f"# a3d study {facts.study}",
        "",
        f"`{facts.command}`",
        "",
        f"{facts.flights} flights in the grid: {facts.ok} flown, {facts.failed} failed, "
        f"{facts.pending} not flown. Flown on "
        + ", ".join(f"{name} ({n} flights)" for name, n in sorted(facts.cpus.items()))
        + (f", {facts.hosts} machines" if facts.hosts > 1 else "")
        + ".",
        "",
        "Each cell: mean over its flights (seeds, and traces where pooled) with the 95% "
        "Student-t interval; completed is the fraction of flights (of drones, in a "
        "multi-drone cell) that reached the route's end.",
        "",
        f"| route | policy | command law | {x_name} | n | completed | distance (m) | 95% CI "
        "| QoN | p50 latency (ms) | offload | failed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        out.append(
            f"| {c.route} | {c.policy} | {c.command_law} | {_x(c)} | {c.n} | "
            f"{fmt_num(c.completed_frac, 2)} | "
            f"{fmt_num(c.distance_m_mean)} | {fmt_num(c.distance_m_ci95_lo)} .. "
            f"{fmt_num(c.distance_m_ci95_hi)} | {fmt_num(c.qon_mean, 3)} | "
            f"{fmt_num(c.latency_ms_p50_mean, 0)} | {fmt_num(c.offload_ratio_mean, 2)} | "
            f"{c.failed} |"
        )
    if route_sets:
        out += [
            "",
            "Over the routes: the mean of the routes' completed shares, each route weighing "
            "the same, with a 95% bootstrap interval over the routes (a route's flights are "
            "not independent: a pilot flies a route on every seed or on none); flown: the "
            f"routes completed on >= {ROUTE_FLOWN_SHARE:.0%} of their flights.",
            "",
            f"| policy | command law | {x_name} | routes | flights | completed | "
            "95% CI (routes) | flown |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for rs in route_sets:
            x = "-" if rs.x is None else f"{rs.x:g}"
            out.append(
                f"| {rs.policy} | {rs.command_law} | {x} | {rs.routes} | {rs.flights} | "
                f"{fmt_num(rs.completed_frac, 2)} | {fmt_num(rs.completed_ci95_lo, 2)} .. "
                f"{fmt_num(rs.completed_ci95_hi, 2)} | {rs.routes_flown} of {rs.routes} |"
            )
    if drones:
        out += [
            "",
            "Per drone:",
            "",
            f"| route | allocator | {x_name} | drone | trace | n | completed | distance (m) "
            "| QoN | p50 latency (ms) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for d in drones:
            x = "-" if d.x is None else f"{d.x:g}"
            out.append(
                f"| {d.route} | {d.policy} | {x} | {d.drone_id} | {d.trace} | {d.n} | "
                f"{fmt_num(d.completed_frac, 2)} | {fmt_num(d.distance_m_mean)} | "
                f"{fmt_num(d.qon_mean, 3)} | "
                f"{fmt_num(d.latency_ms_p50_mean, 0)} |"
            )
    out.append("")
    if facts.figure:
        out += [f"![{facts.study}]({facts.figure})", ""]
    elif facts.figure_note:
        out += [f"No figure: {facts.figure_note}.", ""]
    for note in notes:
        out += [note, ""]
    if failures:
        out += ["Failed flights (a rerun flies them again):", ""]
        for r in failures:
            err = str(r.get("error") or "").splitlines()[0][:300] if r.get("error") else "?"
            out.append(
                f"* `{r['key']}` {r.get('route')} {r.get('policy')} x={r.get('x')} "
                f"seed {r.get('seed')}: {err}"
            )
        out.append("")
    out += [
        "Files: `rows.jsonl` (one row per flight, keyed by its spec), `summary.json` "
        "(the `--json` rows), `summary.csv`, `logs/` (every flight's log).",
        "",
    ]
    return "\n".join(out)
