"""Running a study: fly the grid's missing flights on an engine, then summarise.

The shell around the pure parts (grid, summary, report): it reads and appends the
results store, drives the engine and its progress bar, reads the logs the epsilon and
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
from studies.executors import Engine, Finished, Started
from studies.figure import study_figure
from studies.grid import StudyDef, StudyOptions, Trial, expand, spec_dict
from studies.logs import pooled_decisions, qon_at_epsilons
from studies.report import StudyFacts, report_markdown, summary_csv
from studies.store import ResultStore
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


def make_row(trial: Trial, ev: Finished, engine: str) -> dict[str, Any]:
    """The results store's row of a flight: its cell, its spec and its result."""
    return {
        **ev.result,
        "key": trial.key,
        "study": trial.study,
        "route": trial.route,
        "policy": trial.policy,
        "x_name": trial.x_name,
        "x": trial.x,
        "seed": trial.seed,
        "spec": spec_dict(trial.spec),
        "engine": engine,
        "round_trip_s": round(ev.round_trip_s, 3),
    }


@dataclass(frozen=True)
class Flown:
    rows: dict[str, dict[str, Any]]  # every row of the store by key
    flown: int
    failed: int
    skipped: int  # finished before


def fly_missing(
    trials: list[Trial], store: ResultStore, engine: Engine, *, desc: str, quiet: bool = False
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
        contextlib.closing(engine.run(tasks)) as events,
    ):
        bar.set_postfix(running=0, failed=0)
        for ev in events:
            if isinstance(ev, Started):
                running += 1
            else:
                running -= 1
                flown += 1
                row = make_row(todo[ev.key], ev, engine.name)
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
    engine: Engine,
    *,
    epsilons: tuple[float, ...] = (),
    command: str = "",
    quiet: bool = False,
) -> StudyResult:
    trials = expand(study, opts)
    if study.name == "epsilon":
        epsilons = epsilons or study.default_values
    store = ResultStore(out_dir)
    store.prepare()
    (out_dir / "study.json").write_text(
        json.dumps({"study": study.name, "command": command, "flights": len(trials)}, indent=1)
        + "\n"
    )
    flown = fly_missing(trials, store, engine, desc=f"study {study.name}", quiet=quiet)
    rows = flown.rows
    ok = [t for t in trials if rows.get(t.key, {}).get("status") == "ok"]
    qon_at = None
    if epsilons:
        qon_at = {
            t.key: _read_logs(t.key, qon_at_epsilons, rows[t.key]["summary"], epsilons) for t in ok
        }
    cells = summarise(study.name, trials, rows, epsilons=epsilons, qon_at=qon_at)
    (out_dir / SUMMARY_JSON).write_text(json.dumps([c.json_row() for c in cells], indent=1) + "\n")
    (out_dir / SUMMARY_CSV).write_text(summary_csv(cells))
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
    (out_dir / REPORT_MD).write_text(report)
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
