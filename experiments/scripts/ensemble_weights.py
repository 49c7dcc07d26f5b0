"""A weight set whose every graph runs several trained models and averages their outputs.

    .venv/bin/python experiments/scripts/ensemble_weights.py --member RUN_A --member RUN_B --out DIR
    .venv/bin/a3d study latency --route coastline --latency-s 0.1 --seeds 10 --weights DIR

A probe of the ensemble lead (experiments/2026-12-24-ensemble-of-seeds.md): the members'
steering and collision probability are averaged inside each ONNX graph (one per
resolution) and the TorchScript module, so every engine, study and flight runs the mean
as it would run one model. It costs the members' sum on board, so it is a measurement,
not a model to ship; it has no DroNetSPP state dict, so it cannot be fine-tuned, but its
members can be distilled (``a3d model train --teacher``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from a3d.nav.artifacts import (
    MANIFEST_FORMAT,
    STATE_DICT_NAME,
    TORCHSCRIPT_NAME,
    load_model,
    load_weight_set,
    onnx_name,
    sha256_hex,
    write_manifest,
)
from a3d.nav.model import count_macs
from a3d.nav.preprocess import RESOLUTIONS_PX
from a3d.options.types import input_dir, output_path
from train.nav.export import FixedSizeDroNet, fixed_onnx_bytes, torchscript_bytes


class MeanOfModels(nn.Module):
    """The members' mean steering and mean collision probability."""

    def __init__(self, members: list[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        steering: list[Tensor] = []
        collision: list[Tensor] = []
        for m in self.members:
            s, c = m(x)
            steering.append(s)
            collision.append(c)
        return torch.stack(steering).mean(0), torch.stack(collision).mean(0)


def ensemble_weights(members: list[Path], out: Path) -> dict[str, Any]:
    """Write the mean of ``members`` (weight set folders) into ``out``; its manifest."""
    if len(members) < 2:
        raise SystemExit(f"an ensemble needs at least 2 members, got {len(members)}")
    models = [load_model(m) for m in members]
    blobs = {
        onnx_name(r): fixed_onnx_bytes(MeanOfModels([FixedSizeDroNet(m, r) for m in models]), r)
        for r in RESOLUTIONS_PX
    }
    blobs[TORCHSCRIPT_NAME] = torchscript_bytes(MeanOfModels(models))
    out.mkdir(parents=True, exist_ok=True)
    for name, data in blobs.items():
        (out / name).write_bytes(data)
    manifest: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "model": f"mean of {len(models)} DroNet ResNet-8 + SPP(1, 2, 4), grayscale in [0, 1]",
        "trained": True,
        "resolutions_px": list(RESOLUTIONS_PX),
        "macs": {str(r): len(models) * count_macs(r) for r in RESOLUTIONS_PX},
        "parameters": sum(p.numel() for m in models for p in m.parameters()),
        "torch_version": torch.__version__,
        "files": {n: {"sha256": sha256_hex(d), "bytes": len(d)} for n, d in blobs.items()},
        "info": {
            "ensemble_of": [
                {
                    "path": str(m),
                    "state_sha256": load_weight_set(m).manifest["files"][STATE_DICT_NAME]["sha256"],
                }
                for m in members
            ]
        },
    }
    write_manifest(out, manifest)
    return manifest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--member",
        type=input_dir("weight set"),
        action="append",
        required=True,
        help="a trained weight set; repeat (at least 2)",
    )
    ap.add_argument(
        "--out", type=output_path("weight set", folder=True), required=True, help="new folder"
    )
    ns = ap.parse_args(argv)
    m = ensemble_weights([Path(p) for p in ns.member], Path(ns.out))
    print(f"{ns.out}: {m['model']}, {m['macs']['448']:,} MACs at 448 px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
