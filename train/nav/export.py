"""Export a trained :class:`DroNetSPP` (or the original :class:`DroNet`) into a weight
set: state dict, TorchScript, ONNX.

TorchScript keeps the adaptive SPP and so serves every resolution from one file. ONNX
gets one static-shape graph per resolution: ONNX Runtime plans memory and picks its
blocked (NCHWc) kernels per shape, and the SPP windows are spelled out for that shape
(:class:`WindowedSpatialPyramidPool`), since adaptive pooling exports for one input size
only. The original DroNet has one input size (its flatten head) and exports as it is.
"""

from __future__ import annotations

import copy
import io
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn
from torch.jit import TracerWarning  # type: ignore[attr-defined]

from a3d.nav.artifacts import (
    ARCH_DRONET,
    ARCH_DRONET_SPP,
    MANIFEST_FORMAT,
    STATE_DICT_NAME,
    TORCHSCRIPT_NAME,
    onnx_name,
    sha256_hex,
    write_manifest,
)
from a3d.nav.dronet import DRONET_RESOLUTION_PX, DroNet, count_dronet_macs
from a3d.nav.model import DroNetSPP, WindowedSpatialPyramidPool, count_macs, feature_map_size
from a3d.nav.preprocess import CENTRE_SQUARE, DRONET_CROP, RESOLUTIONS_PX, check_crop

NavModel = DroNetSPP | DroNet
MODEL_TEXT = {
    ARCH_DRONET_SPP: "DroNet ResNet-8 + SPP(1, 2, 4), grayscale input in [0, 1]",
    ARCH_DRONET: "DroNet ResNet-8 + flatten and dense heads (the original, 200 x 200 "
    "grayscale input in [0, 1])",
}

ONNX_OPSET = 17
INPUT_NAME = "image"
OUTPUT_NAMES = ("steering_rad", "collision_prob")


class FixedSizeDroNet(nn.Module):
    """A copy of the model whose SPP has fixed windows for one input resolution."""

    def __init__(self, model: DroNetSPP, resolution_px: int) -> None:
        super().__init__()
        self.net = copy.deepcopy(model).eval()
        side = feature_map_size(resolution_px)
        self.net.spp = WindowedSpatialPyramidPool(side, side)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        out: tuple[Tensor, Tensor] = self.net(x)
        return out


def architecture_of(model: NavModel) -> str:
    return ARCH_DRONET if isinstance(model, DroNet) else ARCH_DRONET_SPP


def state_dict_bytes(model: nn.Module) -> bytes:
    buf = io.BytesIO()
    torch.save(model.state_dict(), buf)
    return buf.getvalue()


def torchscript_bytes(model: nn.Module) -> bytes:
    """``model`` (a DroNetSPP, or any module with its inputs and outputs) scripted."""
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.script(copy.deepcopy(model).eval())
        torch.jit.save(scripted, buf)
    return buf.getvalue()


def onnx_bytes(model: NavModel, resolution_px: int) -> bytes:
    if isinstance(model, DroNet):
        return fixed_onnx_bytes(copy.deepcopy(model), resolution_px)
    return fixed_onnx_bytes(FixedSizeDroNet(model, resolution_px), resolution_px)


def fixed_onnx_bytes(fixed: nn.Module, resolution_px: int) -> bytes:
    """A static-shape graph of ``fixed``, a module for ``resolution_px`` inputs only
    (its SPP windows spelled out, :class:`FixedSizeDroNet`)."""
    fixed = fixed.eval()
    example = torch.zeros(1, 1, resolution_px, resolution_px)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # The TorchScript-based exporter is the one that writes plain static graphs
        # quickly; torch marks it deprecated in favour of the dynamo exporter.
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        # The graph is for one input size: padding worked out from the input's shape
        # (the original DroNet's Keras padding) is meant to become a constant, and its
        # Pad node's reordered pads are folded by ONNX Runtime at load, not here.
        warnings.simplefilter("ignore", TracerWarning)
        warnings.filterwarnings("ignore", "Constant folding - Only steps=1", UserWarning)
        torch.onnx.export(
            fixed,
            (example,),
            buf,  # type: ignore[arg-type]  # torch writes to any binary file object
            input_names=[INPUT_NAME],
            output_names=list(OUTPUT_NAMES),
            opset_version=ONNX_OPSET,
            do_constant_folding=True,
            dynamo=False,
        )
    return buf.getvalue()


def export_weight_set(
    model: NavModel,
    out_dir: str | Path,
    *,
    trained: bool,
    info: dict[str, Any] | None = None,
    resolutions_px: tuple[int, ...] | None = None,
    crop: str | None = None,
) -> Path:
    """Write every file of a weight set and its manifest into ``out_dir``.

    ``resolutions_px`` and ``crop`` default to the network's: 112/224/448 px and the
    centre square for DroNet-SPP, 200 px and DroNet's crop for the original.
    """
    arch = architecture_of(model)
    original = arch == ARCH_DRONET
    if resolutions_px is None:
        resolutions_px = (DRONET_RESOLUTION_PX,) if original else RESOLUTIONS_PX
    if original and resolutions_px != (DRONET_RESOLUTION_PX,):
        raise ValueError(f"the original DroNet takes {DRONET_RESOLUTION_PX} px input only")
    crop = check_crop(crop or (DRONET_CROP if original else CENTRE_SQUARE))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = model.eval()
    blobs: dict[str, bytes] = {
        STATE_DICT_NAME: state_dict_bytes(model),
        TORCHSCRIPT_NAME: torchscript_bytes(model),
    }
    for r in resolutions_px:
        blobs[onnx_name(r)] = onnx_bytes(model, r)
    for name, data in blobs.items():
        (out / name).write_bytes(data)
    manifest: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "model": MODEL_TEXT[arch],
        "architecture": arch,
        "crop": crop,
        "trained": trained,
        "resolutions_px": list(resolutions_px),
        "macs": {
            str(r): (count_dronet_macs(r) if original else count_macs(r)) for r in resolutions_px
        },
        "parameters": sum(p.numel() for p in model.parameters()),
        "torch_version": torch.__version__,
        "onnx_opset": ONNX_OPSET,
        "files": {
            name: {"sha256": sha256_hex(data), "bytes": len(data)} for name, data in blobs.items()
        },
        "info": info or {},
    }
    write_manifest(out, manifest)
    return out
