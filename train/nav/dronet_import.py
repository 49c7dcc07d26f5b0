"""DroNet's published Keras weights (``model_weights.h5``) -> a weight set, and its trunk
-> the start of a DroNet-SPP.

The h5 holds one group per Keras layer; a layer's ``weight_names`` attribute names its
arrays. The port (:class:`a3d.nav.dronet.DroNet`) takes them with three conversions:
kernels HWIO -> OIHW, the dense rows from Keras's channels-last flatten (HWC) to the
channel-major one, and the steering head negated (and scaled by ``steering_scale``):
DroNet's positive steering is a turn to the left, as in the Udacity data it learnt it
from; the project's is to the right. Its unit is the Udacity car's steering-wheel angle
in radians, which the authors' controller flies as a yaw command clipped to [-1, 1]; the
import keeps that number as the heading change in radians unless told to scale it.

The published weights ship with the package (:func:`shipped_h5`, MIT licence beside them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from a3d.errors import ConfigError
from a3d.nav.artifacts import MANIFEST_NAME, sha256_hex
from a3d.nav.dronet import DRONET_FEATURE_SIDE, KERAS_BN_EPSILON, DroNet
from a3d.nav.model import BLOCK_FILTERS

PUBLISHED_SHA256 = "7e9ddfaeb96e86fd874891ad3a691fb2f83e3a59dedbbe8a21b4ca63d35b090c"
SOURCE = (
    "DroNet (Loquercio et al., RA-L 2018), weights from uzh-rpg/rpg_public_dronet, MIT "
    "licence, copyright 2018 Robotics and Perception Group"
)
TRAINED_ON = (
    "real images only: steering from the Udacity driving dataset (a car's camera and "
    "steering wheel), collision from a bicycle-mounted camera in Zurich"
)
BLOCKS = len(BLOCK_FILTERS)
TORCH_BN_EPSILON = 1e-5  # nn.BatchNorm2d's default, DroNet-SPP's
F32 = npt.NDArray[np.float32]


def shipped_dir() -> Traversable:
    """The folder of the published weights, their graph, licence and attribution."""
    return resources.files("train.nav").joinpath("third_party/dronet")


def shipped_h5() -> Traversable:
    return shipped_dir().joinpath("model_weights.h5")


def keras_layer_names() -> dict[str, str]:
    """Keras layer -> this project's parameter prefix (DroNet's ``resnet8`` numbering:
    per block, BN, conv 3x3/2, BN, conv 3x3, then the 1x1 shortcut)."""
    names = {"conv2d_1": "stem", "dense_1": "steering", "dense_2": "collision"}
    for i in range(BLOCKS):
        names[f"batch_normalization_{2 * i + 1}"] = f"blocks.{i}.bn1"
        names[f"conv2d_{3 * i + 2}"] = f"blocks.{i}.conv1"
        names[f"batch_normalization_{2 * i + 2}"] = f"blocks.{i}.bn2"
        names[f"conv2d_{3 * i + 3}"] = f"blocks.{i}.conv2"
        names[f"conv2d_{3 * i + 4}"] = f"blocks.{i}.shortcut"
    return names


def read_bytes(path: str | Path | Traversable) -> bytes:
    try:
        return Path(path).read_bytes() if isinstance(path, str | Path) else path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"DroNet weights {path} cannot be read: {exc}") from exc


def read_keras_h5(data: bytes, path: object = "h5") -> dict[str, dict[str, F32]]:
    """Every weighted layer of a Keras 2 HDF5 weights file (its bytes; ``path`` names it
    in errors): layer -> {array name -> array} (``kernel``, ``bias``, ``gamma``,
    ``beta``, ``moving_mean``, ``moving_variance``)."""
    import io

    import h5py

    layers: dict[str, dict[str, F32]] = {}
    try:
        with h5py.File(io.BytesIO(data), "r") as f:
            for layer in f:
                stored = f[layer].attrs.get("weight_names", [])
                names = [n.decode() if isinstance(n, bytes) else str(n) for n in stored]
                arrays = {}
                for n in names:
                    short = n.rsplit("/", 1)[-1].removesuffix(":0")
                    arrays[short] = np.asarray(f[layer][n], np.float32)
                if arrays:
                    layers[str(layer)] = arrays
    except OSError as exc:
        raise ConfigError(f"DroNet weights {path}: not a Keras HDF5 weights file ({exc})") from exc
    return layers


def _expect(
    path: object, layer: str, arrays: Mapping[str, F32], name: str, shape: tuple[int, ...]
) -> F32:
    a = arrays.get(name)
    if a is None or a.shape != shape:
        got = "nothing" if a is None else str(a.shape)
        raise ConfigError(
            f"DroNet weights {path}: {layer}/{name} should be {shape}, got {got} "
            "(not DroNet's resnet8 weights?)"
        )
    return a


def dronet_state_dict(
    layers: Mapping[str, Mapping[str, F32]], steering_scale: float = 1.0, path: object = "h5"
) -> dict[str, Tensor]:
    """The state dict of :class:`~a3d.nav.dronet.DroNet` from the h5's layers, with the
    conversions of the module docstring. A missing layer or a wrong shape is a
    ConfigError naming it."""
    model = DroNet()
    expected = model.state_dict()
    state: dict[str, Tensor] = {}
    for layer, prefix in keras_layer_names().items():
        arrays = layers.get(layer)
        if arrays is None:
            raise ConfigError(f"DroNet weights {path}: no layer {layer!r}")
        if prefix in ("steering", "collision"):
            k = _expect(path, layer, arrays, "kernel", (expected[f"{prefix}.weight"].shape[1], 1))
            side, ch = DRONET_FEATURE_SIDE, BLOCK_FILTERS[-1]
            # Keras flattens (h, w, c); the port flattens (c, h, w).
            w = k[:, 0].reshape(side, side, ch).transpose(2, 0, 1).reshape(1, -1)
            b = _expect(path, layer, arrays, "bias", (1,))
            sign = -steering_scale if prefix == "steering" else 1.0
            state[f"{prefix}.weight"] = torch.from_numpy(np.ascontiguousarray(sign * w))
            state[f"{prefix}.bias"] = torch.from_numpy(sign * b)
        elif layer.startswith("conv2d"):
            o, i, kh, kw = expected[f"{prefix}.weight"].shape
            k = _expect(path, layer, arrays, "kernel", (kh, kw, i, o))
            state[f"{prefix}.weight"] = torch.from_numpy(
                np.ascontiguousarray(k.transpose(3, 2, 0, 1))
            )
            state[f"{prefix}.bias"] = torch.from_numpy(_expect(path, layer, arrays, "bias", (o,)))
        else:
            (c,) = expected[f"{prefix}.weight"].shape
            for keras, ours in (
                ("gamma", "weight"),
                ("beta", "bias"),
                ("moving_mean", "running_mean"),
                ("moving_variance", "running_var"),
            ):
                state[f"{prefix}.{ours}"] = torch.from_numpy(
                    _expect(path, layer, arrays, keras, (c,))
                )
            state[f"{prefix}.num_batches_tracked"] = torch.tensor(0)
    model.load_state_dict(state)  # every key, every shape: a bug here fails loudly
    return state


def load_dronet(
    path: str | Path | Traversable | None = None, steering_scale: float = 1.0
) -> tuple[DroNet, dict[str, Any]]:
    """The port of an h5 (default: the shipped published weights), in eval mode, and
    what to record about it in a manifest."""
    src = shipped_h5() if path is None else path
    data = read_bytes(src)
    layers = read_keras_h5(data, src)
    model = DroNet()
    model.load_state_dict(dronet_state_dict(layers, steering_scale, src))
    sha = sha256_hex(data)
    info: dict[str, Any] = {
        "source": SOURCE if sha == PUBLISHED_SHA256 else f"a DroNet h5 ({src})",
        "h5_sha256": sha,
        "published_weights": sha == PUBLISHED_SHA256,
        "trained_on": TRAINED_ON if sha == PUBLISHED_SHA256 else "unknown (not the published h5)",
        "steering": (
            f"steering_rad = -{steering_scale:g} x DroNet's output (DroNet: positive = left, "
            "in the Udacity car's steering-wheel radians; the project: positive = right)"
        ),
        "steering_scale": steering_scale,
        "preprocessing": (
            "DroNet's: the frame resized to 320 x 240, grayscale, 200 x 200 cut centred "
            "across and from the bottom, pixels / 255"
        ),
        "port": (
            "Keras 'same' padding at stride 2 as TensorFlow pads it (bottom/right first), "
            f"BatchNorm epsilon {KERAS_BN_EPSILON:g}, kernels HWIO -> OIHW, dense rows HWC -> CHW"
        ),
    }
    return model.eval(), info


def spp_trunk_state(dronet_state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    """DroNet's trunk (10 convolutions, 6 batch norms) as DroNet-SPP parameters: the keys
    are the same; the heads are left out (DroNet-SPP's read other features).

    DroNet-SPP's BatchNorm has PyTorch's epsilon (1e-5); the moving variances take the
    difference, so each norm computes what Keras's did. DroNet-SPP pads its stride-2
    convolutions symmetrically: at even sizes its sampling grid sits one pixel from
    Keras's, which fine-tuning absorbs.
    """
    eps = TORCH_BN_EPSILON
    out: dict[str, Tensor] = {}
    for k, v in dronet_state.items():
        if k.startswith(("steering.", "collision.")):
            continue
        out[k] = v + (KERAS_BN_EPSILON - eps) if k.endswith("running_var") else v.clone()
    return out


def import_dronet(
    path: str | Path | Traversable | None, out_dir: str | Path, steering_scale: float = 1.0
) -> Path:
    """Write the port of an h5 (default: the shipped published weights) as a weight set:
    state dict, TorchScript and ONNX at 200 px, a manifest with their hashes and the
    port's provenance, DroNet's crop; the licence and attribution beside them."""
    from train.nav.export import export_weight_set

    if not (math.isfinite(steering_scale) and steering_scale > 0):
        raise ConfigError(f"steering scale must be a finite number > 0, got {steering_scale}")
    if (Path(out_dir) / MANIFEST_NAME).exists():  # a weight set the user may mean to keep
        raise ConfigError(
            f"{out_dir} already holds a weight set ({MANIFEST_NAME}): give a new folder "
            "for --out, or remove that one first"
        )
    model, info = load_dronet(path, steering_scale)
    out = export_weight_set(model, out_dir, trained=True, info=info)
    if info["published_weights"]:
        for name in ("LICENSE", "README.md"):
            (out / f"DRONET_{name}").write_bytes(shipped_dir().joinpath(name).read_bytes())
    return out


PUBLISHED = "published"


def trunk_state(source: str | Path) -> dict[str, Tensor]:
    """The trunk a DroNet-SPP training starts from: ``published`` (DroNet's published
    weights, shipped), or a weight set's folder (the original DroNet's, imported, or a
    DroNet-SPP's)."""
    from a3d.nav.artifacts import ARCH_DRONET, load_model, load_weight_set

    if str(source) == PUBLISHED:
        return spp_trunk_state(load_dronet()[0].state_dict())
    state = load_model(source).state_dict()
    if load_weight_set(source).architecture == ARCH_DRONET:
        return spp_trunk_state(state)
    return {k: v for k, v in state.items() if not k.startswith(("steering.", "collision."))}
