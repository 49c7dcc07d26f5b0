"""experiments/scripts/recalibrate_model.py: a weight set's BatchNorm statistics or steering head
re-estimated on rendered training frames, exported as a weight set that loads."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch

from a3d.nav.artifacts import default_weights_dir, load_model, load_weight_set
from tests.script_module import load_script

TINY = ["--train-routes", "1", "--curvy-routes", "1", "--frames", "12", "--val-frames", "8"]


def _script():  # type: ignore[no-untyped-def]
    return load_script("recalibrate_model")


def _run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], *what: str
) -> tuple[dict[str, Any], Path]:
    out = tmp_path / "w"
    argv = [str(default_weights_dir()), "--out", str(out), *TINY, "--threads", "1", "--json"]
    assert _script().main([*argv, *what]) == 0
    return json.loads(capsys.readouterr().out), out


def test_steering_head_refit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report, out = _run(tmp_path, capsys, "--steering-ridge", "0.01")
    assert set(report["before"]) == set(report["after"]) == {"448", "224", "112"}
    assert report["after"] != report["before"]
    shipped, new = load_model(default_weights_dir()).state_dict(), load_model(out).state_dict()
    changed = {k for k in shipped if not torch.equal(shipped[k], new[k])}
    assert changed == {"steering.weight", "steering.bias"}
    info = load_weight_set(out).manifest["info"]["recalibrated"]
    assert info["steering_ridge"] == 0.01 and info["frames"] == 12


def test_batchnorm_statistics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, out = _run(tmp_path, capsys, "--batchnorm")
    shipped, new = load_model(default_weights_dir()).state_dict(), load_model(out).state_dict()
    changed = {k for k in shipped if not torch.equal(shipped[k], new[k])}
    assert changed and all("running_" in k or "num_batches" in k for k in changed)


def test_one_of_the_two_is_required(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        _script().main([str(default_weights_dir()), "--out", str(tmp_path / "w")])
