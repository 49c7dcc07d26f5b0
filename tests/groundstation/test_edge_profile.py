"""``a3d edge profile``: latency against cores through the real serving container."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from a3d.device_profile import load_edge_profile
from groundstation.controller import cgroup_unavailable_reason
from groundstation.latency_profile import core_grid

REPO = Path(__file__).resolve().parents[2]
REASON = cgroup_unavailable_reason()


def test_core_grid() -> None:
    assert core_grid(0.5, 2.0, 0.1, True)[:3] == [0.5, 0.6, 0.7]
    assert core_grid(0.5, 2.0, 0.1, True)[-1] == 2.0
    assert len(core_grid(0.5, 2.0, 0.1, True)) == 16
    assert core_grid(0.5, 2.0, 0.1, False) == [1.0, 2.0]  # threads only: whole cores


@pytest.mark.hil
@pytest.mark.skipif(
    REASON is not None, reason=f"cgroup v1/v2 cpu controller not writable: {REASON}"
)
def test_profile_command_writes_a_loadable_profile(tmp_path: Path) -> None:
    out = tmp_path / "edge.json"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "a3d.cli",
            "edge",
            "profile",
            "-o",
            str(out),
            "--name",
            "desk",
            "--engine",
            "onnx",
            "--cores-min",
            "0.3",
            "--cores-max",
            "0.9",
            "--step",
            "0.6",
            "--per-point-s",
            "0.6",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    prof = load_edge_profile(out)
    assert prof.name == "desk" and prof.cores == (0.3, 0.9)
    assert set(prof.latency_s) == {448, 224, 112}
    assert all(0 < t < 10 for ts in prof.latency_s.values() for t in ts)
    assert all(len(ts) == 2 for ts in prof.latency_s.values())
    # Not asserted: that 0.3 cores is slower than 0.9. On a loaded machine both points
    # are bound by contention, not by the quota (a ratio of 1.2 was seen with two
    # training runs alongside); that a quota throttles is tested on the kernel's own
    # counter (tests/groundstation/test_cgroups.py), and the profile's numbers belong
    # to a benchmark, not a unit test.
    assert "cgroup" in prof.source and "mean inference time" in prof.source
