"""The named parent weight sets of ``train/nav/weights/`` (what a recipe fine-tunes when
no ``--from-weights`` is given) are whole: every file matches its manifest, the state
dict is the one that shipped, and the ONNX graphs the rollouts fly compute what the
state dict does."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from a3d.nav.artifacts import STATE_DICT_NAME, load_model, load_weight_set, onnx_name
from a3d.nav.engines import load_engine
from train.nav.recipe import PRESETS, V2_WEIGHTS

# Model v2's state dict as a3d/nav/weights shipped it from 2026-12-13 to 2026-12-22.
V2_STATE_SHA256 = "3c67cc0628e3ae5b1bcfe312d1266ee9a2eca843cbc0adad73d937185cce84e5"


def test_model_v2_is_whole_and_the_shipped_recipes_parent() -> None:
    ws = load_weight_set(V2_WEIGHTS)
    assert ws.trained
    served = [onnx_name(r) for r in (112, 224, 448)]
    assert sorted(ws.verify()) == sorted([STATE_DICT_NAME, *served])  # sizes and SHA-256
    assert ws.manifest["files"][STATE_DICT_NAME]["sha256"] == V2_STATE_SHA256
    assert ws.manifest["info"]["artifact"]["name"] == "model v2"
    assert PRESETS["shipped"].parent == V2_WEIGHTS
    PRESETS["shipped"].check_start(None)  # the default start needs nothing else


@pytest.mark.parametrize("resolution", [112, 224, 448])
def test_model_v2s_onnx_graphs_compute_what_its_state_dict_does(resolution: int) -> None:
    model = load_model(V2_WEIGHTS)
    engine = load_engine("onnx", threads=1, weights_dir=V2_WEIGHTS)
    frames = np.random.default_rng(resolution).integers(0, 256, (3, resolution, resolution))
    for frame in frames.astype(np.uint8):
        out = engine.infer_resized(frame)
        with torch.no_grad():
            x = torch.from_numpy(frame.astype(np.float32) / 255.0)[None, None]
            steer, coll = model(x)
        assert abs(out.steering_rad - float(steer)) < 1e-4
        assert abs(out.collision_prob - float(coll)) < 1e-4
