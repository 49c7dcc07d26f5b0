"""Studies flown for real on a tiny grid: the local executor, resuming, crashed flights, and
the Ray executor against a local head node giving the same rows.

The grid is the latency study on the short test route (two latencies, one seed, flights
cut at a few seconds), so each flight takes seconds.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import pytest

from a3d.cli import main
from studies.executors import Finished, LocalExecutor, Started
from studies.grid import STUDIES, StudyOptions, expand, spec_dict
from studies.logs import flight_qon, read_decisions
from studies.run import run_study
from studies.store import ROWS_FILE, ResultStore
from studies.summary import JSON_KEYS
from studies.worker import FlightTask
from tests.hil.test_flight import ROUTE

TIME_LIMIT_S = 4.0
LATENCIES = (0.2, 0.4)
# What a flight's summary says about the flight, not about where or how fast it ran.
RUN_FIELDS = {"log_path", "spec"}


@pytest.fixture(scope="module")
def route_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("route") / "test_straight.json"
    path.write_text(json.dumps(ROUTE))
    return path


def _opts(routes: tuple[str, ...]) -> StudyOptions:
    from sim.flight.spec import FlightSpec

    base = FlightSpec(clock="virtual", time_limit_s=TIME_LIMIT_S)
    return StudyOptions(routes=routes, values=LATENCIES, seeds=1, base=base)


@pytest.fixture(scope="module")
def local(route_file: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """The tiny grid on the local executor, plus a route that does not exist (its flights
    fail) so that failures sit among good flights."""
    out = tmp_path_factory.mktemp("study") / "latency"
    missing = str(route_file.with_name("no_such_route.json"))
    result = run_study(
        STUDIES["latency"],
        _opts((str(route_file), missing)),
        out,
        LocalExecutor(2),
        quiet=True,
    )
    return out, result


def _flight(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row["summary"].items() if k not in RUN_FIELDS}


def test_local_executor_flies_the_grid(local: tuple[Path, Any], route_file: Path) -> None:
    out, result = local
    assert (result.flown, result.failed, result.skipped) == (4, 2, 0)
    rows = ResultStore(out).load()
    good = [r for r in rows.values() if r["route"] == str(route_file)]
    assert sorted(r["x"] for r in good) == list(LATENCIES)
    for r in good:
        s = r["summary"]
        assert r["status"] == "ok" and r["executor"] == "local" and r["cpu"]
        assert s["spec"]["forced_latency_s"] == r["x"] and s["decisions"] > 0
        assert r["x"] * 1e3 <= s["latency_ms_p50"] <= r["x"] * 1e3 + 40  # applied L after capture
        assert Path(s["log_path"]) == out / "logs" / f"{r['key']}.mcap"
        # the log's QoN at the flight's own epsilon is the summary's: the epsilon study's rule
        assert flight_qon(read_decisions(s["log_path"]), 0.13) == s["qon"]
    cells = json.loads((out / "summary.json").read_text())
    assert [tuple(c) for c in cells] == [JSON_KEYS] * 4
    by_route = {(c["route"], c["x"]): c for c in cells}
    assert by_route[(str(route_file), 0.2)]["n"] == 1
    assert by_route[(str(route_file.with_name("no_such_route.json")), 0.2)]["n"] == 0
    report = (out / "report.md").read_text()
    assert "4 flights in the grid: 2 flown, 2 failed" in report and "no_such_route" in report
    assert (out / "summary.csv").exists()


def test_a_failed_flight_is_a_row_with_its_error(local: tuple[Path, Any]) -> None:
    out, _ = local
    failed = [r for r in ResultStore(out).load().values() if r["status"] == "failed"]
    assert len(failed) == 2
    for r in failed:
        assert r["summary"] is None and "ConfigError" in r["error"]
        assert "no_such_route.json" in r["error"] and "Traceback" in r["traceback"]


def test_a_rerun_skips_finished_flights_and_a_killed_study_resumes(
    local: tuple[Path, Any], route_file: Path, tmp_path: Path
) -> None:
    src, _ = local
    out = tmp_path / "latency"
    shutil.copytree(src, out)
    before = ResultStore(out).load()
    # The same grid without the failing route: everything is finished already.
    again = run_study(STUDIES["latency"], _opts((str(route_file),)), out, LocalExecutor(1))
    assert (again.flown, again.skipped) == (0, 2)
    # Killed while writing: the last good row half written, the other flights not at all.
    rows_path = out / ROWS_FILE
    lines = [ln for ln in rows_path.read_text().splitlines() if json.loads(ln)["status"] == "ok"]
    rows_path.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    resumed = run_study(STUDIES["latency"], _opts((str(route_file),)), out, LocalExecutor(1))
    assert (resumed.flown, resumed.failed, resumed.skipped) == (1, 0, 1)
    after = ResultStore(out).load()
    for key, row in after.items():
        if row["status"] == "ok":
            assert _flight(row) == _flight(before[key])  # flown again: the same flight


def test_a_worker_that_dies_fails_only_its_flight(route_file: Path, tmp_path: Path) -> None:
    """SIGKILL the worker flying the first flight: that flight fails with the reason, and a
    new worker takes the next one (a flight whose weight set does not exist, so that it
    ends as soon as the worker is up)."""
    trials = expand(STUDIES["latency"], _opts((str(route_file),)))
    store = ResultStore(tmp_path)
    tasks = [FlightTask(t.key, spec_dict(t.spec), str(store.log_path(t.key))) for t in trials]
    tasks[1] = dataclasses.replace(tasks[1], spec={**tasks[1].spec, "weights": "/no/weights"})
    finished: dict[str, dict[str, Any]] = {}
    killed: list[int] = []
    for ev in LocalExecutor(1).run(tasks):
        if isinstance(ev, Started) and not killed:
            pid = int(ev.where.split()[1])
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        elif isinstance(ev, Finished):
            finished[ev.key] = ev.result
    first, second = (finished[t.key] for t in trials)
    assert first["status"] == "failed" and "died" in first["error"] and "-9" in first["error"]
    assert second["status"] == "failed" and "/no/weights" in second["error"]
    assert second["pid"] != killed[0]


def test_ray_executor_on_a_local_head_gives_the_same_rows(
    local: tuple[Path, Any], route_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if importlib.util.find_spec("ray") is None:  # not imported: the head comes first
        pytest.skip("needs the ray extra (make test installs it)")
    from studies.local_ray import local_ray_head

    src, _ = local
    out = tmp_path / "ray"
    with local_ray_head(cpus=2) as address:
        code = main(
            ["study", "latency", "--route", str(route_file), "--seeds", "1", "--latency-s",
             ",".join(map(str, LATENCIES)), "--time-limit-s", str(TIME_LIMIT_S), "--out",
             str(out), "--executor", "ray", "--ray-address", address, "--json", "--quiet"]
        )  # fmt: skip
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    local_cells = [c for c in json.loads((src / "summary.json").read_text())
                   if c["route"] == str(route_file)]  # fmt: skip
    assert printed == local_cells
    ray_rows, local_rows = ResultStore(out).load(), ResultStore(src).load()
    assert len(ray_rows) == 2
    for key, row in ray_rows.items():
        assert row["executor"] == "ray" and row["status"] == "ok"
        assert _flight(row) == _flight(local_rows[key])
