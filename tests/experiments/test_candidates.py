"""Candidate weight sets of the lab book (``experiments/weights/``, state dict and
manifest only: weights an experiment trained and did not ship) stay
exportable: ``a3d model export`` turns each into a full weight set that both engines
load and that agree with each other, carrying the road-pose head a candidate was trained
with (so fine-tuning the export goes on with it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from a3d.cli import main
from a3d.nav.artifacts import load_weight_set
from a3d.nav.engines import load_engine
from train.nav.checkpoint import ROAD_POSE_HEAD_NAME, load_road_pose_head

CANDIDATES = sorted(
    p for p in (Path(__file__).parents[2] / "experiments" / "weights").iterdir() if p.is_dir()
)


@pytest.mark.parametrize("candidate", CANDIDATES, ids=[p.name for p in CANDIDATES])
def test_candidate_exports_to_a_weight_set_both_engines_serve(
    candidate: Path, tmp_path: Path
) -> None:
    assert load_weight_set(candidate).trained  # checks the state dict's SHA-256
    out = tmp_path / "full"
    assert main(["model", "export", "--weights", str(candidate), "--out", str(out)]) == 0
    assert load_weight_set(out).trained
    head = load_road_pose_head(candidate)
    if (candidate / ROAD_POSE_HEAD_NAME).is_file():
        exported = load_road_pose_head(out)
        assert head is not None and exported is not None
        assert all(torch.equal(head[k], exported[k]) for k in head)
    frame = np.random.default_rng(0).integers(0, 256, (240, 320), dtype=np.uint8)
    onnx = load_engine("onnx", weights_dir=out).infer(frame, 224)
    ts = load_engine("torchscript", weights_dir=out).infer(frame, 224)
    assert np.isfinite(onnx.steering_rad) and 0.0 <= onnx.collision_prob <= 1.0
    assert abs(onnx.steering_rad - ts.steering_rad) < 1e-3
    assert abs(onnx.collision_prob - ts.collision_prob) < 1e-3
