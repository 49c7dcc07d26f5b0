"""A single-resolution weight set for the serving tests: the original DroNet's network
(200 px, DroNet's crop) with heads that steer straight and see no collision.

Its trunk is randomly initialised (seeded), so its features depend on the frame; the
heads are fixed so that a flight on a straight road stays on it whatever the frame, and
the tests are about the pipeline (which resolution and crop each part runs), not about
how well it steers. The published weights would need h5py (the train extra).
"""

from __future__ import annotations

from pathlib import Path

import torch

from a3d.nav.dronet import DroNet

# The collision head's bias: sigmoid(-6) = 0.0025, so the drone flies at nearly v_max.
NO_COLLISION_BIAS = -6.0


def write_straight_dronet(out_dir: Path) -> Path:
    """Export the weight set into ``out_dir`` (ONNX and TorchScript at 200 px)."""
    from train.nav.export import export_weight_set

    torch.manual_seed(0)
    model = DroNet()
    with torch.no_grad():
        # A tiny steering weight keeps the output a (small) function of the frame, so a
        # wrong crop or resolution still shows up as a different steering.
        model.steering.weight.mul_(3e-2)
        model.steering.bias.zero_()
        model.collision.weight.zero_()
        model.collision.bias.fill_(NO_COLLISION_BIAS)
    return export_weight_set(model, out_dir, trained=False, info={"test": "straight DroNet"})
