"""One end for every flight (issue 34, cases 8 and 11): the same kill gives the same exit
code and end reason in both clocks; SIGTERM to ``a3d hil run`` ends a flight as Ctrl-C
does (the summary printed, every child ended, the work folder removed); a work folder a
SIGKILLed runner left is removed by the next run, and only such a folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from a3d.flight_log import SUMMARY_METADATA, FlightLogReader
from a3d.safe_output import partial_path
from hil.scenario.runner import run_flight
from hil.scenario.work_dirs import PREFIX, remove_dead_work_dirs
from sim.flight.spec import ONBOARD_KILLED, FlightSpec
from tests.hil.test_flight import route_file  # noqa: F401 (a fixture)

pytestmark = pytest.mark.hil
A3D = [sys.executable, "-m", "a3d.cli"]


def _work_dirs(pid: int) -> list[Path]:
    return list(Path(tempfile.gettempdir()).glob(f"{PREFIX}{pid}-*"))


@pytest.mark.parametrize("clock", ["virtual", "real"])
def test_a_killed_onboard_app_ends_the_flight_alike_in_both_clocks(
    route_file: Path,  # noqa: F811
    tmp_path: Path,
    clock: str,
) -> None:
    log = tmp_path / f"{clock}.mcap"
    spec = FlightSpec(
        route=str(route_file),
        clock=clock,
        log=log,
        time_limit_s=30.0,
        kills=(("onboard", 4.0),),  # real time: moving by then
        extra_onboard_args=("--edge-warmup-s", "8"),
    )
    s = run_flight(spec)
    assert s.exit_code == 1, s.text()  # a fault, in both clocks
    assert s.end_reason == ONBOARD_KILLED, s.text()
    assert 3.5 < s.duration_s < 12 and s.distance_m > 0, s.text()
    # the app's log, never closed by it, became the whole final log
    assert not partial_path(log).exists()
    assert FlightLogReader(log).metadata[SUMMARY_METADATA]["end_reason"] == ONBOARD_KILLED
    assert not _work_dirs(os.getpid())


def _children_of(marker: str) -> list[int]:
    """Processes whose command line names ``marker`` (this flight's unique log path)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if marker in (p / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(p.name))
            except OSError:
                continue
    return out


def _wait_for(cond: object, timeout_s: float, what: str) -> None:
    assert callable(cond)
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


@pytest.mark.parametrize("clock", ["virtual", "real"])
def test_sigterm_ends_a_flight_as_ctrl_c_does(
    route_file: Path,  # noqa: F811
    tmp_path: Path,
    clock: str,
) -> None:
    log = tmp_path / f"term-{clock}.mcap"
    route = "campus" if clock == "virtual" else str(route_file)  # virtual: not over at once
    argv = [*A3D, "hil", "run", "--clock", clock, "--route", route, "--log", str(log),
            "--time-limit-s", "600", "--json"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the flight is under way once its log is being written
        _wait_for(lambda: partial_path(log).exists() or proc.poll() is not None, 180, "the log")
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        proc.send_signal(signal.SIGTERM)  # impatient: the second does not cut the landing short
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    summary = json.loads(out)
    assert summary["end_reason"] == "interrupted (SIGTERM)", err
    assert log.exists() and not partial_path(log).exists()  # the log closed whole
    assert not _children_of(str(log))  # the onboard app and every other part ended
    assert not _work_dirs(proc.pid)


def test_sigkill_leftovers_are_removed_by_the_next_run_and_only_those(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead_pid = int(dead.stdout)  # exited: no process has this pid (barring reuse)
    left = tmp_path / f"{PREFIX}{dead_pid}-abc"
    (left / "keys").mkdir(parents=True)
    (left / "map.json").write_text("{}")
    alive = tmp_path / f"{PREFIX}{os.getppid()}-def"  # a flight still flying
    alive.mkdir()
    old_style = tmp_path / f"{PREFIX}xyz"  # no pid in its name: not provably ours
    old_style.mkdir()
    other = tmp_path / f"a3d-review-{dead_pid}-x"
    other.mkdir()
    assert remove_dead_work_dirs(tmp_path) == [left]
    assert not left.exists() and alive.exists() and old_style.exists() and other.exists()


@pytest.mark.parametrize(("after_s", "code"), [(0.0, 3), (3.0, 0)])
def test_a_part_that_dies_at_the_start_fails_the_flight_in_one_line(
    route_file: Path,  # noqa: F811
    tmp_path: Path,
    after_s: float,
    code: int,
) -> None:
    """The autopilot dies at once (no drone log yet) or as the drone takes off (even with
    exit code 0): non-zero, and one line names it and what it said."""
    stand_in = tmp_path / "autopilot_dies.py"
    stand_in.write_text(
        "import sys, time\n"
        "import hil.scenario.runner as r\n"
        "real = r.a3d_command\n"
        "def command(*args):\n"
        "    if args[:2] != ('hil', 'autopilot'):\n"
        "        return real(*args)\n"
        f"    says = 'import time; time.sleep({after_s}); print(\"no port 14540\"); exit({code})'\n"
        "    return [sys.executable, '-c', says]\n"
        "r.a3d_command = command\n"
        "from a3d.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    log = tmp_path / "f.mcap"
    argv = [sys.executable, str(stand_in), "hil", "run", "--route", str(route_file),
            "--log", str(log), "--time-limit-s", "30"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(argv, capture_output=True, text=True, timeout=180, env=env)
    said = [line for line in (done.stdout + done.stderr).splitlines() if "d0-autopilot" in line]
    assert done.returncode != 0, done.stdout + done.stderr
    assert len(said) == 1, said
    assert f"d0-autopilot exited with code {code}: no port 14540" in said[0], said
    assert "Traceback" not in done.stderr, done.stderr
