"""A study's results folder as a small database: one run at a time, rows that survive a
kill mid-write, one study and one grid per folder, bad rows named by their line."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from studies.store import (
    ROWS_FILE,
    STUDY_JSON,
    FolderIdentity,
    FolderMismatch,
    ResultStore,
    StoreBusy,
    row_problem,
)

LATENCY = FolderIdentity("latency", {"v_max_m_s": 3.0, "edge_cores": 4.0})
SUMMARY = {
    "completed": True,
    "distance_m": 12.5,
    "qon": 0.9,
    "latency_ms_p50": 150.0,
    "offload_ratio": 0.0,
    "log_path": "logs/k.mcap",
}


def _row(key: str, status: str = "ok", **kw: Any) -> dict[str, Any]:
    summary = dict(SUMMARY) if status == "ok" else None
    return {"key": key, "status": status, "summary": summary, **kw}


def test_a_torn_last_line_is_kept_aside_and_the_next_row_has_its_own_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Case 3: rows.jsonl ends in a fragment (a crash mid-write); the next run's rows
    must not be glued onto it."""
    rows = tmp_path / ROWS_FILE
    rows.write_text(json.dumps(_row("a")) + "\n" + '{"key": "428101b6')
    store = ResultStore(tmp_path)
    with caplog.at_level(logging.WARNING), store.opened(LATENCY):
        store.append(_row("428101b6"))
    assert rows.read_text().splitlines()[1] == json.dumps(_row("428101b6"), sort_keys=True)
    assert set(store.load()) == {"a", "428101b6"}
    assert (tmp_path / "rows.jsonl.torn").read_text() == '{"key": "428101b6\n'
    assert "cut short" in caplog.text and "rows.jsonl.torn" in caplog.text


def test_a_whole_row_without_its_newline_is_kept(tmp_path: Path) -> None:
    rows = tmp_path / ROWS_FILE
    rows.write_text(json.dumps(_row("a")))  # killed between the row and its newline
    store = ResultStore(tmp_path)
    with store.opened(LATENCY):
        store.append(_row("b"))
    assert set(store.load()) == {"a", "b"}
    assert not (tmp_path / "rows.jsonl.torn").exists()
    assert len(rows.read_text().splitlines()) == 2


@pytest.mark.parametrize(
    ("line", "says"),
    [
        ({"key": "k", "status": "ok"}, "an 'ok' row without a summary"),
        ({"key": "k", "status": "ok", "summary": {"completed": True}}, "summary has no"),
        ({"key": "k", "status": "done"}, "status 'done'"),
        ({"status": "ok"}, "no key"),
        ({**_row("k"), "summary": {**SUMMARY, "qon": "high"}}, "summary.qon is not a number"),
        (
            {**_row("k"), "summary": {**SUMMARY, "drones": [{"drone_id": "d0"}]}},
            "summary.drones[0] has no",
        ),
        ([1, 2], "not a JSON object"),
    ],
)
def test_a_bad_row_is_named_by_its_line_and_flown_again(
    line: Any, says: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Case 10 (the study part): a hand-edited row is a warning naming its line, never a
    KeyError after the study has flown; its flight counts as not flown."""
    (tmp_path / ROWS_FILE).write_text(json.dumps(_row("a")) + "\n" + json.dumps(line) + "\n")
    with caplog.at_level(logging.WARNING):
        rows = ResultStore(tmp_path).load()
    assert set(rows) == {"a"}
    assert f"{ROWS_FILE}:2: not a study row ({says}" in caplog.text
    assert row_problem(line) is not None


def test_a_second_run_on_the_folder_is_refused_naming_the_holder(tmp_path: Path) -> None:
    """Case 4, in one process: the folder's lock is held while a run writes it."""
    first = ResultStore(tmp_path)
    busy = rf"another study run \(pid {os.getpid()}\)"
    second = ResultStore(tmp_path)
    with first.opened(LATENCY), pytest.raises(StoreBusy, match=busy), second.opened(LATENCY):
        pass
    with ResultStore(tmp_path).opened(LATENCY):  # released when the run ends
        pass


@pytest.mark.parametrize(
    ("theirs", "says"),
    [
        (FolderIdentity("policies", LATENCY.grid), "holds the policies study's flights"),
        (FolderIdentity("latency", {**LATENCY.grid, "v_max_m_s": 4.5}), "v_max_m_s=4.5 there"),
        (FolderIdentity("latency", {**LATENCY.grid, "pilot": "label"}), 'pilot="label" there'),
    ],
)
def test_a_folder_belongs_to_one_study_and_one_grid(
    theirs: FolderIdentity, says: str, tmp_path: Path
) -> None:
    """Case 5: another study (or another grid) into the folder is refused, naming the
    difference, and nothing of the folder changes."""
    store = ResultStore(tmp_path)
    with store.opened(theirs, {"command": "a3d study theirs"}):
        store.append(_row("theirs"))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with pytest.raises(FolderMismatch, match=says), store.opened(LATENCY):
        pass
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_a_folder_that_no_study_made_is_refused(tmp_path: Path) -> None:
    (tmp_path / "thesis.tex").write_text("years of work")
    not_ours = r"not a study's results folder .*thesis.tex"
    with pytest.raises(FolderMismatch, match=not_ours), ResultStore(tmp_path).opened(LATENCY):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


def test_a_folder_of_an_older_a3d_is_adopted(tmp_path: Path) -> None:
    (tmp_path / STUDY_JSON).write_text(json.dumps({"study": "latency", "flights": 2}))
    (tmp_path / ROWS_FILE).write_text(json.dumps(_row("a")) + "\n")
    with ResultStore(tmp_path).opened(LATENCY, {"flights": 3}):
        pass
    held = json.loads((tmp_path / STUDY_JSON).read_text())
    assert held == {"study": "latency", "grid": dict(LATENCY.grid), "flights": 3}


# -- crash safety, with real processes -----------------------------------------------------

_APPENDER = """
import json, sys
from pathlib import Path
from studies.store import FolderIdentity, ResultStore
store = ResultStore(Path(sys.argv[1]))
with store.opened(FolderIdentity("latency", {"v_max_m_s": 3.0, "edge_cores": 4.0})):
    print("locked", flush=True)
    n = int(sys.argv[2])
    for i in range(n):
        if i == n // 2 and sys.argv[3] == "pause":
            print("half", flush=True)
            sys.stdin.readline()  # hold the folder, half written, until told to go on
        row = {"key": f"k{i}", "status": "failed", "summary": None, "error": "x" * 50_000}
        store.append(row)
        print(f"k{i}", flush=True)  # appended: synced before this line
"""


def _appender(out: Path, n: int, pause: bool = False) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", _APPENDER, str(out), str(n), "pause" if pause else "run"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_a_sigkill_mid_append_loses_no_appended_row_and_doubles_none(tmp_path: Path) -> None:
    """Rows of 50 kB appended as fast as they go, the writer SIGKILLed after its 20th:
    every row it reported appended is there once, the file's complete lines all parse,
    and the next run appends on a line of its own."""
    proc = _appender(tmp_path, 10_000)
    assert proc.stdout is not None
    reported = []
    for line in proc.stdout:
        if line.startswith("k"):
            reported.append(line.strip())
            if len(reported) == 20:
                os.kill(proc.pid, signal.SIGKILL)
                break
    proc.wait(30)
    reported += [line.strip() for line in proc.stdout if line.startswith("k")]
    assert proc.returncode == -signal.SIGKILL
    raw = (tmp_path / ROWS_FILE).read_bytes()
    keys = [json.loads(x)["key"] for x in raw.split(b"\n")[:-1]]
    assert len(keys) == len(set(keys))  # none doubled
    assert set(reported) <= set(keys)  # none lost that was reported appended
    store = ResultStore(tmp_path)
    with store.opened(LATENCY):
        store.append(_row("after"))
    rows = store.load()
    assert set(reported) | {"after"} <= set(rows)
    lines = (tmp_path / ROWS_FILE).read_text().splitlines()
    assert all(json.loads(x) for x in lines) and len(lines) == len(rows)


def test_two_concurrent_runs_one_writes_the_other_is_refused_with_its_pid(tmp_path: Path) -> None:
    first = _appender(tmp_path, 200, pause=True)
    assert first.stdout is not None
    assert [first.stdout.readline().strip() for _ in range(102)][-1] == "half"
    second = _appender(tmp_path, 200)
    _, err = second.communicate(timeout=60)
    assert second.returncode != 0
    assert f"another study run (pid {first.pid})" in err
    first.communicate("go on\n", timeout=120)
    assert first.returncode == 0
    keys = [json.loads(x)["key"] for x in (tmp_path / ROWS_FILE).read_text().splitlines()]
    assert keys == [f"k{i}" for i in range(200)]  # each once, none lost


def test_the_lock_is_released_when_its_holder_is_killed(tmp_path: Path) -> None:
    holder = _appender(tmp_path, 100_000)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
    holder.kill()
    holder.wait(30)
    deadline = time.monotonic() + 10
    while True:
        try:
            with ResultStore(tmp_path).opened(LATENCY):
                break
        except StoreBusy:  # the kernel drops the flock as the process goes
            assert time.monotonic() < deadline
            time.sleep(0.05)


def test_the_study_cli_refuses_a_folder_in_use(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Case 4 through ``a3d study``: the second run exits 2 at once naming the pid."""
    from a3d.cli import main
    from a3d.options.settings import build
    from studies.grid import STUDIES, grid_identity
    from studies.settings import StudySettings

    argv = ["study", "latency", "--latency-s", "0.2", "--seeds", "1", "--out", str(tmp_path)]
    from a3d.cli import build_parser

    ns = build_parser().parse_args(argv)
    opts = build(StudySettings, ns).options(STUDIES["latency"])  # the command line's grid
    identity = FolderIdentity("latency", grid_identity(STUDIES["latency"], opts))
    with ResultStore(tmp_path).opened(identity):
        t0 = time.monotonic()
        assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"pid {os.getpid()}" in err and len(err.splitlines()) == 1
    assert time.monotonic() - t0 < 30
    assert not (tmp_path / ROWS_FILE).exists()
