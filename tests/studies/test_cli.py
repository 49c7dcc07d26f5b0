"""Every built-in study from its one command, on a tiny grid of the short test route:
rows, summary, figure and report. Whole studies: slow (``pytest -m slow``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a3d.cli import main
from studies.store import ResultStore
from studies.summary import JSON_KEYS
from tests.hil.test_flight import ROUTE

pytestmark = pytest.mark.slow

COMMON = ["--seeds", "2", "--time-limit-s", "6", "--workers", "2", "--quiet", "--json"]


@pytest.fixture(scope="module")
def route_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("route") / "test_straight.json"
    path.write_text(json.dumps(ROUTE))
    return path


@pytest.mark.parametrize(
    ("study", "args", "cells"),
    [
        ("latency", ["--latency-s", "0.1,0.6"], 2),
        ("vmax", ["--policy", "a3d,local", "--v-max", "1.5,4.5"], 4),
        ("bandwidth", ["--policy", "offload", "--bandwidth-mbit", "2.3,0.3"], 2),
        ("epsilon", ["--policy", "a3d", "--epsilon", "0.05,0.13,0.3"], 3),
        ("multi-drone", ["--edge-cores", "2,4", "--drones", "2", "--allocator", "a3d,even"], 4),
        ("policies", ["--policy", "a3d,dynamic"], 2),
    ],
)
def test_each_study_writes_rows_summary_figure_and_report(
    study: str,
    args: list[str],
    cells: int,
    route_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / study
    argv = ["study", study, "--route", str(route_file), *args, *COMMON, "--out", str(out)]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert len(printed) == cells and all(tuple(r) == JSON_KEYS for r in printed)
    assert all(r["study"] == study and r["n"] == 2 for r in printed)
    assert json.loads((out / "summary.json").read_text()) == printed
    rows = ResultStore(out).load()
    assert rows and all(r["status"] == "ok" for r in rows.values())
    assert (out / f"{study}.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert f"# a3d study {study}" in report and f"![{study}]({study}.png)" in report
    if study == "epsilon":
        # the same flights at every epsilon: one distance, QoN not falling with epsilon
        assert len({r["distance_m_mean"] for r in printed}) == 1
        qons = [r["qon_mean"] for r in sorted(printed, key=lambda r: r["x"])]
        assert qons == sorted(qons) and len(rows) == 2
    if study == "multi-drone":
        assert "Per drone:" in report and "| d1 |" in report
    # one command again: nothing left to fly, the same summary
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == printed


def test_vmax_rows_carry_the_command_law_each_cell_flown_under_each(
    route_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "laws"
    argv = ["study", "vmax", "--routes", str(route_file), "--policies", "local", "--v-max", "2",
            "--command-law", "pursuit,dronet", *COMMON, "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert sorted(r["command_law"] for r in printed) == ["dronet", "pursuit"]
    rows = ResultStore(out).load().values()
    assert sorted(r["command_law"] for r in rows) == ["dronet"] * 2 + ["pursuit"] * 2
    assert {r["summary"]["command_law"] for r in rows} == {"dronet", "pursuit"}
    assert "| local | pursuit |" in (out / "report.md").read_text()
