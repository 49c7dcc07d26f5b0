"""Running a study: fly the grid's missing flights on an executor, then summarise.

The shell around the pure parts (grid, summary, report): it reads and appends the
results store, drives the executor and its progress bar, reads the logs the epsilon and
multi-drone studies need, and writes the summary, figure and report.
"""

from __future__ import annotations

import contextlib
import json
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import InputError
from a3d.extras import missing
from a3d.progress import progress_bar
from a3d.safe_output import write_atomic
from studies.executors import Executor, Finished, Started
from studies.figure import study_figure
from studies.grid import StudyDef, StudyOptions, Trial, expand, grid_identity, spec_dict
from studies.logs import pooled_decisions, qon_at_epsilons
from studies.report import StudyFacts, report_markdown, summary_csv
from studies.store import FolderIdentity, ResultStore
from studies.summary import CellSummary, over_routes, per_drone, summarise
from studies.worker import FlightTask

log = logging.getLogger(__name__)

SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"
REPORT_MD = "report.md"


@dataclass(frozen=True)
class StudyResult:
    cells: list[CellSummary]
    out_dir: Path
    flown: int  # flights flown by this run
    failed: int  # of them, failed
    skipped: int  # finished before this run


def make_row(trial: Trial, ev: Finished, executor: str) -> dict[str, Any]:
    """The results store's row of a flight: its cell, its spec and its result."""
    return {
        **ev.result,
        "key": trial.key,
        "study": trial.study,
        "route": trial.route,
        "policy": trial.policy,
        "command_law": trial.command_law,
        "x_name": trial.x_name,
        "x": trial.x,
        "seed": trial.seed,
        "spec": spec_dict(trial.spec),
        "executor": executor,
        "round_trip_s": round(ev.round_trip_s, 3),
    }


@dataclass(frozen=True)
class Flown:
    rows: dict[str, dict[str, Any]]  # every row of the store by key
    flown: int
    failed: int
    skipped: int  # finished before


def fly_missing(
    trials: list[Trial], store: ResultStore, executor: Executor, *, desc: str, quiet: bool = False
) -> Flown:
    """Fly every trial without a finished row, appending each result as it comes."""
    rows = store.load()
    todo = {t.key: t for t in trials if rows.get(t.key, {}).get("status") != "ok"}
    tasks = [FlightTask(k, spec_dict(t.spec), str(store.log_path(k))) for k, t in todo.items()]
    running = failed = flown = 0
    if not tasks:
        return Flown(rows, 0, 0, len(trials))
    with (
        progress_bar(
            len(trials), desc, unit="flight", quiet=quiet, initial=len(trials) - len(todo)
        ) as bar,
        contextlib.closing(executor.run(tasks)) as events,
    ):
        bar.set_postfix(running=0, failed=0)
        for ev in events:
            if isinstance(ev, Started):
                running += 1
            else:
                running -= 1
                flown += 1
                row = make_row(todo[ev.key], ev, executor.name)
                store.append(row)
                rows[ev.key] = row
                if row["status"] != "ok":
                    failed += 1
                    log.warning("flight %s failed: %s", ev.key, row.get("error"))
                bar.update(1)
            bar.set_postfix(running=running, failed=failed)
    return Flown(rows, flown, failed, len(trials) - len(todo))


def _read_logs(what: str, fn: Any, *args: Any) -> Any:
    try:
        return fn(*args)
    except OSError as exc:
        raise InputError(
            f"{what}: cannot read a flight's log ({exc}); on a Ray cluster of several "
            "machines --out must be on a filesystem every node shares"
        ) from None


STUDY_NOTES = {
    "epsilon": "Epsilon changes only the post-flight analysis (QoN is recomputed from each "
    "flight's `/analysis/truth` messages); the flights, hence their distances, are the "
    "same at every epsilon (the scheduler was trained at 0.13 rad).",
    "vmax": "Cells pool their traces: n counts seeds x traces.",
    "multi-drone": "The policy column is the edge's allocator; x_name names the swept "
    "quantity and the one held fixed. Each flight is one sample (the mean over its drones); "
    "completed counts drones.",
}


def run_study(
    study: StudyDef,
    opts: StudyOptions,
    out_dir: Path,
    executor: Executor,
    *,
    epsilons: tuple[float, ...] = (),
    command: str = "",
    quiet: bool = False,
) -> StudyResult:
    trials = expand(study, opts)
    if study.name == "epsilon":
        epsilons = epsilons or study.default_values
    store = ResultStore(out_dir)
    identity = FolderIdentity(study.name, grid_identity(study, opts))
    with store.opened(identity, {"command": command, "flights": len(trials)}):
        flown = fly_missing(trials, store, executor, desc=f"study {study.name}", quiet=quiet)
        return _summarise(study, trials, flown, out_dir, epsilons, command)


def _summarise(
    study: StudyDef,
    trials: list[Trial],
    flown: Flown,
    out_dir: Path,
    epsilons: tuple[float, ...],
    command: str,
) -> StudyResult:
    """The summary, figure and report of the flown grid (each file replaced whole)."""
    rows = flown.rows
    ok = [t for t in trials if rows.get(t.key, {}).get("status") == "ok"]
    qon_at = None
    if epsilons:
        qon_at = {
            t.key: _read_logs(t.key, qon_at_epsilons, rows[t.key]["summary"], epsilons) for t in ok
        }
    cells = summarise(study.name, trials, rows, epsilons=epsilons, qon_at=qon_at)
    write_atomic(out_dir / SUMMARY_JSON, json.dumps([c.json_row() for c in cells], indent=1) + "\n")
    write_atomic(out_dir / SUMMARY_CSV, summary_csv(cells))
    drones = per_drone(trials, rows) if study.name == "multi-drone" else []
    figure_note = missing("matplotlib")
    figure = None
    if figure_note is None and cells:
        cdfs = _multi_drone_cdfs(trials, rows) if study.name == "multi-drone" else None
        figure = study_figure(study.name, cells, out_dir / f"{study.name}.png", cdfs).name
    elif figure_note:
        log.warning("no figure: %s", figure_note)
    flown_rows = [rows[t.key] for t in trials if t.key in rows]
    facts = StudyFacts(
        study=study.name,
        command=command,
        flights=len(trials),
        ok=len(ok),
        failed=sum(r["status"] == "failed" for r in flown_rows),
        pending=len(trials) - len(flown_rows),
        cpus=Counter(str(r.get("cpu", "unknown CPU")) for r in flown_rows),
        hosts=len({r.get("host") for r in flown_rows if r.get("host")}),
        figure=figure,
        figure_note=figure_note,
    )
    notes = [STUDY_NOTES[study.name]] if study.name in STUDY_NOTES else []
    failures = [r for r in flown_rows if r["status"] == "failed"]
    report = report_markdown(facts, cells, drones, failures, notes, over_routes(cells))
    write_atomic(out_dir / REPORT_MD, report)
    return StudyResult(cells, out_dir, flown.flown, flown.failed, flown.skipped)


def _multi_drone_cdfs(
    trials: list[Trial], rows: dict[str, dict[str, Any]]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per allocator, every drone's decisions in the grid's most crowded cell (the fewest
    cores, or the most drones)."""

    def crowding(t: Trial) -> float:
        x = t.x or 0.0
        return x if t.x_name.startswith("drones") else -x

    first = max((t for t in trials if t.x is not None), key=crowding, default=None)
    if first is None:
        return {}
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for label in dict.fromkeys(t.policy for t in trials):
        sel = [
            rows[t.key]["summary"]
            for t in trials
            if (t.policy, t.x_name, t.x) == (label, first.x_name, first.x)
            and rows.get(t.key, {}).get("status") == "ok"
        ]
        name, _, fixed = first.x_name.partition("@")
        where = f"{name}={first.x:g}" + (f", {fixed}" if fixed else "")
        out[f"{label} ({where})"] = _read_logs(label, pooled_decisions, sel)
    return out


def result_text(result: StudyResult, *, as_json: bool = False) -> str:
    """What ``a3d study`` prints when the study is done: a line per cell and per policy
    over the routes, and what was flown now (with ``as_json``: the cells' rows)."""
    from studies.report import fmt_num

    if as_json:
        return json.dumps([c.json_row() for c in result.cells], indent=1)
    lines = []
    for c in result.cells:
        x = "-" if c.x is None else f"{c.x:g}"
        lines.append(
            f"{c.route} {c.policy} {c.x_name}={x}: n {c.n}, completed "
            f"{fmt_num(c.completed_frac, 2)}, distance {fmt_num(c.distance_m_mean)} m "
            f"[{fmt_num(c.distance_m_ci95_lo)}, {fmt_num(c.distance_m_ci95_hi)}], QoN "
            f"{fmt_num(c.qon_mean, 3)}, p50 {fmt_num(c.latency_ms_p50_mean, 0)} ms"
        )
    for rs in over_routes(result.cells):
        x = "-" if rs.x is None else f"{rs.x:g}"
        lines.append(
            f"over {rs.routes} routes, {rs.policy} {rs.x_name}={x}: completed "
            f"{fmt_num(rs.completed_frac, 2)} [{fmt_num(rs.completed_ci95_lo, 2)}, "
            f"{fmt_num(rs.completed_ci95_hi, 2)}] (bootstrap over the routes), "
            f"{rs.routes_flown} of {rs.routes} routes flown"
        )
    lines.append(
        f"{result.flown} flights flown now ({result.failed} failed), {result.skipped} done "
        f"before; report: {result.out_dir / REPORT_MD}"
    )
    return "\n".join(lines)
