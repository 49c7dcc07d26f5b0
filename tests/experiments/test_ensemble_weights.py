"""experiments/scripts/ensemble_weights.py: one weight set that runs the mean of several models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from a3d.nav.artifacts import default_weights_dir, load_weight_set
from a3d.nav.engines import load_engine
from a3d.nav.model import DroNetSPP
from tests.script_module import load_script
from train.nav.export import export_weight_set


def test_the_ensemble_answers_the_mean_of_its_members(tmp_path: Path) -> None:
    torch.manual_seed(7)
    other = export_weight_set(DroNetSPP(), tmp_path / "other", trained=False)
    shipped = Path(str(default_weights_dir()))
    out = tmp_path / "mean"
    argv = ["--member", str(shipped), "--member", str(other), "--out", str(out)]
    assert load_script("ensemble_weights").main(argv) == 0
    assert load_weight_set(out).verify()  # every file as its manifest says
    members = load_weight_set(out).manifest["info"]["ensemble_of"]
    assert [Path(m["path"]) for m in members] == [shipped, other]
    image = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    for kind in ("onnx", "torchscript"):
        engines = [load_engine(kind, 1, w) for w in (shipped, other, out)]
        for r in (112, 224, 448):
            a, b, mean = (e.infer(image, r) for e in engines)
            assert a.steering_rad != pytest.approx(b.steering_rad, abs=1e-3)  # they differ
            assert mean.steering_rad == pytest.approx(
                (a.steering_rad + b.steering_rad) / 2, abs=1e-4
            )
            assert mean.collision_prob == pytest.approx(
                (a.collision_prob + b.collision_prob) / 2, abs=1e-4
            )
        for e in engines:
            e.close()


def test_one_member_is_not_an_ensemble(tmp_path: Path) -> None:
    argv = ["--member", str(default_weights_dir()), "--out", str(tmp_path / "m")]
    with pytest.raises(SystemExit, match="at least 2 members"):
        load_script("ensemble_weights").main(argv)
