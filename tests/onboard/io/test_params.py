"""``a3d params check|apply`` against the mock autopilot, as a user runs them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from a3d.errors import ConfigError
from firmware_params import Param, ParamType, format_params, load_params, parse_params, shipped_path
from hil.autopilot.process import MockAutopilotProcess
from onboard.io.flight.params import compare

pytestmark = pytest.mark.hil


def a3d(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "a3d.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_check_passes_on_the_shipped_file_and_fails_on_a_changed_one(tmp_path: Path) -> None:
    with MockAutopilotProcess() as mock:
        ok = a3d("params", "check", "--connect", mock.url, "--timeout-s", "20")
        assert ok.returncode == 0, ok.stdout + ok.stderr
        assert "parameters match" in ok.stdout
        changed = tmp_path / "changed.params"
        text = shipped_path().read_text()
        text = text.replace("MPC_XY_VEL_MAX\t5\t9", "MPC_XY_VEL_MAX\t6.5\t9")
        text = text.replace("COM_OBL_RC_ACT\t5\t6", "COM_OBL_RC_ACT\t0\t6")
        changed.write_text(text + "1\t1\tNOT_A_PX4_PARAM\t1\t6\n")
        bad = a3d(
            "params", "check", "--connect", mock.url, "--file", str(changed), "--timeout-s", "20"
        )
        assert bad.returncode == 1, bad.stdout + bad.stderr
        assert "MPC_XY_VEL_MAX: vehicle 5 (REAL32), file 6.5 (REAL32)" in bad.stdout
        assert "COM_OBL_RC_ACT: vehicle 5 (INT32), file 0 (INT32)" in bad.stdout
        assert "NOT_A_PX4_PARAM: missing on the vehicle" in bad.stdout
        assert "3 parameter(s) differ" in bad.stdout


def test_apply_writes_a_factory_vehicle_to_the_file() -> None:
    with MockAutopilotProcess("--factory-params") as mock:
        before = a3d("params", "check", "--connect", mock.url, "--timeout-s", "20")
        assert (
            before.returncode == 1 and "COM_OBL_RC_ACT: vehicle 0 (INT32), file 5" in before.stdout
        )
        applied = a3d("params", "apply", "--connect", mock.url, "--timeout-s", "20")
        assert applied.returncode == 0, applied.stdout + applied.stderr
        assert "wrote COM_OBL_RC_ACT" in applied.stdout and "0 still differ" in applied.stdout
        # The factory's companion link runs the Avoidance image's mode (9): A3D's Onboard
        # mode takes effect after a reboot, and apply says so (COM_* take effect at once).
        reboot = [ln for ln in applied.stdout.splitlines() if ln.startswith("reboot the autopilot")]
        assert len(reboot) == 1 and "MAV_1_MODE" in reboot[0], applied.stdout
        assert "COM_OBL_RC_ACT" not in reboot[0]
        after = a3d("params", "check", "--connect", mock.url, "--timeout-s", "20")
        assert after.returncode == 0, after.stdout + after.stderr


def test_user_errors_are_named_without_a_traceback(tmp_path: Path) -> None:
    broken = tmp_path / "broken.params"
    broken.write_text("# Vehicle-Id Component-Id Name Value Type\n1\t1\tCOM_OF_LOSS_T\tfast\t9\n")
    r = a3d(
        "params",
        "check",
        "--file",
        str(broken),
        "--connect",
        "udpin://127.0.0.1:1",
        "--timeout-s",
        "1",
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{broken}:2: 'fast' is not a valid REAL32 value" in r.stderr
    r = a3d("params", "check", "--connect", "udpin://127.0.0.1:1", "--timeout-s", "1")
    assert r.returncode == 2 and "no autopilot heartbeat" in r.stderr, r.stderr


def test_the_file_format_round_trips_and_compares_as_float32() -> None:
    params = load_params(shipped_path())
    assert all(p.comment for p in params[:3])  # every reason survives the parser
    again = parse_params(format_params(params), "again")
    assert [(p.name, p.value, p.type) for p in again] == [(p.name, p.value, p.type) for p in params]
    p = Param("X", 0.1, ParamType.REAL32)
    assert p.same_value(0.10000000149011612)  # what a vehicle reads back
    ints = {"A": 1}
    floats = {"B": 0.5}
    mism = compare(
        [Param("A", 1.0, ParamType.REAL32), Param("B", 0.5, ParamType.REAL32)], ints, floats
    )
    assert [m.param.name for m in mism] == ["A"]  # right value, wrong type


def test_the_vehicle_id_is_set_per_drone() -> None:
    with MockAutopilotProcess() as mock:  # instance 0: MAV_SYS_ID 1
        other = a3d("params", "check", "--connect", mock.url, "--timeout-s", "20", "--sys-id", "7")
        assert other.returncode == 1 and "MAV_SYS_ID: vehicle 1 (INT32), file 7" in other.stdout
        applied = a3d(
            "params", "apply", "--connect", mock.url, "--timeout-s", "20", "--sys-id", "7"
        )
        assert applied.returncode == 0, applied.stdout + applied.stderr
        assert "reboot the autopilot for these to take effect: MAV_SYS_ID" in applied.stdout
    bad = a3d("params", "check", "--sys-id", "0", "--connect", "udpin://127.0.0.1:1")
    assert bad.returncode == 2 and "--sys-id 0 must be within 1..250" in bad.stderr


def test_export_writes_the_file_for_another_vehicle(tmp_path: Path) -> None:
    out = tmp_path / "for3.params"
    r = a3d("params", "export", str(out), "--vehicle-id", "3")
    assert r.returncode == 0, r.stderr
    shipped, exported = load_params(shipped_path()), load_params(out)
    assert {p.vehicle_id for p in exported} == {3}  # what QGroundControl checks on load
    assert [(p.name, p.value, p.comment) for p in exported] == [
        (p.name, p.value, p.comment) for p in shipped
    ]
    bad = a3d("params", "export", str(out), "--vehicle-id", "300")
    assert bad.returncode == 2 and "vehicle id 300 must be within 1..250" in bad.stderr


def test_which_parameters_need_a_reboot() -> None:
    from firmware_params import needs_reboot

    for name in ("SYS_AUTOSTART", "MAV_1_CONFIG", "MAV_1_MODE", "MAV_1_RATE", "SER_TEL2_BAUD"):
        assert needs_reboot(name), name
    for name in ("MAV_SYS_ID", "BAT1_N_CELLS", "GPS_1_CONFIG"):
        assert needs_reboot(name), name
    for name in ("COM_OF_LOSS_T", "MPC_XY_VEL_MAX", "NAV_RCL_ACT", "SYS_AUTOCONFIG", "BAT_LOW_THR"):
        assert not needs_reboot(name), name
    # every line of the shipped file whose comment says so is one PX4 reboots for
    for p in load_params(shipped_path()):
        assert needs_reboot(p.name) == ("Reboot required" in p.comment), p.name


def test_a_file_with_no_parameters_is_refused(tmp_path: Path) -> None:
    for text in ("", "# Vehicle-Id Component-Id Name Value Type\n\n# only comments\n"):
        f = tmp_path / "nothing.params"
        f.write_text(text)
        with pytest.raises(ConfigError, match="holds no parameters"):
            load_params(f)
    assert parse_params("", "text") == []  # the text parser itself has no opinion
