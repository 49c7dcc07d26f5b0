"""``a3d profile`` times the shipped model here and writes a profile the flights load."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a3d.cli import main
from a3d.device_profile import load_onboard_profile


def test_profile_writes_an_onboard_profile_the_flights_load(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "desk.json"
    argv = ["profile", "--out", str(out), "--name", "desk", "--engine", "onnx", "--runs", "3"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert all(f"{res} px: median" in printed for res in (448, 224, 112))
    prof = load_onboard_profile(out)
    assert prof.name == "desk"
    lat = prof.latency_s
    assert set(lat) == {448, 224, 112} and all(v > 0 for v in lat.values())
    assert "measured by `a3d profile`" in json.loads(out.read_text())["source"]


def test_profile_refuses_a_missing_folder_before_timing_anything(tmp_path: Path) -> None:
    assert main(["profile", "--out", str(tmp_path / "no" / "such" / "p.json")]) == 2
