"""The port of DroNet's published weights, checked against an independent forward pass.

The reference below reads the shipped h5 with h5py and walks the shipped Keras graph
(``model_struct.json``) layer by layer in numpy (float64, channels-last, HWIO kernels,
TensorFlow's "same" padding written out again here): it shares no code with the port
(``a3d.nav.dronet``, ``train.nav.dronet_import``), so a wrong padding, transpose, flatten
order, epsilon or layer mapping in the port shows up as a difference.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
import pytest
import torch

from a3d.errors import ConfigError
from a3d.nav import load_engine
from a3d.nav.artifacts import load_model, load_weight_set
from a3d.nav.dronet import DRONET_RESOLUTION_PX, DroNet, keras_same_padding
from a3d.nav.preprocess import DRONET_CROP, resize_gray, to_unit_float
from train.nav.dataset import sample_frames
from train.nav.dronet_import import (
    PUBLISHED_SHA256,
    import_dronet,
    load_dronet,
    read_keras_h5,
    shipped_dir,
    shipped_h5,
    spp_trunk_state,
)

TOL = 1e-4
R = DRONET_RESOLUTION_PX
F64 = np.ndarray


class KerasReference:
    """DroNet's Keras graph evaluated in numpy from the h5's arrays."""

    def __init__(self) -> None:
        graph = json.loads(shipped_dir().joinpath("model_struct.json").read_text())["config"]
        self.layers: list[dict[str, Any]] = graph["layers"]
        self.outputs = [name for name, _, _ in graph["output_layers"]]
        self.weights: dict[str, list[F64]] = {}
        with h5py.File(str(shipped_h5()), "r") as f:
            for layer in f:
                names = [n.decode() for n in f[layer].attrs["weight_names"]]
                self.weights[layer] = [np.asarray(f[layer][n], np.float64) for n in names]

    @staticmethod
    def _pad_same(x: F64, k: tuple[int, int], s: tuple[int, int]) -> F64:
        pads = []
        for axis in (0, 1):
            n = x.shape[axis]
            out = math.ceil(n / s[axis])
            total = max((out - 1) * s[axis] + k[axis] - n, 0)
            pads.append((total // 2, total - total // 2))
        return np.pad(x, (pads[0], pads[1], (0, 0)))

    def _conv(self, x: F64, cfg: dict[str, Any], kernel: F64, bias: F64) -> F64:
        k, s = tuple(cfg["kernel_size"]), tuple(cfg["strides"])
        if cfg["padding"] == "same":
            x = self._pad_same(x, k, s)
        win = np.lib.stride_tricks.sliding_window_view(x, k, axis=(0, 1))[:: s[0], :: s[1]]
        return np.einsum("hwcij,ijco->hwo", win, kernel) + bias

    def __call__(self, image: F64) -> tuple[float, float]:
        """(steering, collision) as Keras outputs them for one (H, W) image in [0, 1]."""
        vals: dict[str, F64] = {}
        for layer in self.layers:
            kind, name, cfg = layer["class_name"], layer["name"], layer["config"]
            ins = [vals[n[0]] for n in layer["inbound_nodes"][0]] if layer["inbound_nodes"] else []
            w = self.weights.get(name, [])
            if kind == "InputLayer":
                y = image.astype(np.float64)[:, :, None]
            elif kind == "Conv2D":
                y = self._conv(ins[0], cfg, w[0], w[1])
            elif kind == "MaxPooling2D":
                assert cfg["padding"] == "valid"
                win = np.lib.stride_tricks.sliding_window_view(
                    ins[0], cfg["pool_size"], axis=(0, 1)
                )
                y = win[:: cfg["strides"][0], :: cfg["strides"][1]].max(axis=(3, 4))
            elif kind == "BatchNormalization":
                gamma, beta, mean, var = w
                y = (ins[0] - mean) / np.sqrt(var + cfg["epsilon"]) * gamma + beta
            elif kind == "Activation":
                act = cfg["activation"]
                y = np.maximum(ins[0], 0) if act == "relu" else 1 / (1 + np.exp(-ins[0]))
            elif kind == "Add":
                y = ins[0] + ins[1]
            elif kind == "Flatten":
                y = ins[0].reshape(-1)  # row-major over (h, w, c): Keras's order
            elif kind == "Dropout":
                y = ins[0]
            elif kind == "Dense":
                y = ins[0] @ w[0] + w[1]
            else:
                raise AssertionError(f"layer kind {kind} not in DroNet's graph")
            vals[name] = y
        steer, coll = (float(vals[n].reshape(-1)[0]) for n in self.outputs)
        return steer, coll


@pytest.fixture(scope="module")
def reference() -> KerasReference:
    return KerasReference()


@pytest.fixture(scope="module")
def port() -> DroNet:
    return load_dronet()[0]


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return import_dronet(None, tmp_path_factory.mktemp("dronet") / "weights")


def random_inputs(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    return [rng.random((R, R), dtype=np.float32) for _ in range(n)]


def rendered_frames(n: int) -> list[np.ndarray]:
    frames = sample_frames(["campus", "coastline"], n, seed=5)
    return [f.image for f in frames]


def rendered_inputs(n: int) -> Iterator[np.ndarray]:
    for image in rendered_frames(n):
        yield to_unit_float(resize_gray(image, R, DRONET_CROP))


def test_the_shipped_h5_is_the_published_one_with_its_licence() -> None:
    import hashlib

    data = shipped_h5().read_bytes()
    assert hashlib.sha256(data).hexdigest() == PUBLISHED_SHA256
    assert len(data) < 5 * 2**20
    assert "Robotics and Perception Group" in shipped_dir().joinpath("LICENSE").read_text()
    assert "Loquercio" in shipped_dir().joinpath("README.md").read_text()


@pytest.mark.parametrize("size", [7, 13, 25, 49, 50, 100, 199, 200, 448])
def test_keras_same_padding_follows_tensorflow(size: int) -> None:
    for k, s in ((5, 2), (3, 2), (3, 1), (1, 2)):
        before, after = keras_same_padding(size, k, s)
        assert (size + before + after - k) // s + 1 == math.ceil(size / s)
        assert after - before in (0, 1)


def test_the_port_matches_the_keras_graph_on_random_and_rendered_frames(
    reference: KerasReference, port: DroNet
) -> None:
    inputs = random_inputs(3) + list(rendered_inputs(3))
    x = torch.from_numpy(np.stack(inputs)[:, None])
    with torch.no_grad():
        steer, coll = port(x)
    diffs = []
    for i, image in enumerate(inputs):
        k_steer, k_coll = reference(image.astype(np.float64))
        # The port's steering is the project's: right positive.
        diffs += [abs(float(steer[i]) + k_steer), abs(float(coll[i]) - k_coll)]
    assert max(diffs) <= TOL, f"max abs difference {max(diffs):.2e}"
    # Not a vacuous agreement: the frames give outputs that differ from each other.
    assert float(steer.std()) > 1e-3 and float(coll.std()) > 1e-3


def test_the_imported_weight_set_serves_the_port_in_both_engines(
    reference: KerasReference, imported: Path
) -> None:
    ws = load_weight_set(imported)
    assert ws.verify()  # every file against its hash
    assert ws.resolutions_px == (R,) and ws.architecture == "dronet" and ws.crop == "dronet"
    assert ws.manifest["info"]["h5_sha256"] == PUBLISHED_SHA256
    camera_4_3 = np.random.default_rng(3).integers(0, 256, (480, 640, 3), np.uint8)
    images = [*rendered_frames(2), camera_4_3]
    for kind in ("onnx", "torchscript"):
        with load_engine(kind, weights_dir=imported) as engine:
            assert engine.resolutions_px == (R,)
            for image in images:
                out = engine.infer(image, R)
                k_steer, k_coll = reference(to_unit_float(resize_gray(image, R, DRONET_CROP)))
                assert abs(out.steering_rad + k_steer) <= TOL
                assert abs(out.collision_prob - k_coll) <= TOL
    assert isinstance(load_model(imported), DroNet)


def test_dronet_crop_is_the_authors() -> None:
    (image,) = rendered_frames(1)
    # central_image_crop after cv2.resize(img, (320, 240)): centred across, from the bottom.
    expected = cv2.resize(image, (320, 240), interpolation=cv2.INTER_LINEAR)[40:240, 60:260]
    assert np.array_equal(resize_gray(image, R, DRONET_CROP), expected)
    bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    assert np.array_equal(resize_gray(bgr, R, DRONET_CROP), expected)


def test_the_trunk_transfers_into_dronet_spp_and_computes_what_keras_did(port: DroNet) -> None:
    from a3d.nav.model import DroNetSPP

    spp = DroNetSPP().eval()
    missing, unexpected = spp.load_state_dict(spp_trunk_state(port.state_dict()), strict=False)
    assert not unexpected
    assert sorted(missing) == [
        "collision.bias",
        "collision.weight",
        "steering.bias",
        "steering.weight",
    ]
    # Each batch norm, with PyTorch's epsilon and the folded variance, is Keras's.
    x = torch.randn(2, 32, 9, 9)
    with torch.no_grad():
        assert torch.allclose(spp.blocks[0].bn1(x), port.blocks[0].bn1(x), atol=1e-5)


def test_a_file_that_is_not_dronet_is_refused_by_name(tmp_path: Path) -> None:
    bad = tmp_path / "other.h5"
    with h5py.File(bad, "w") as f:
        g = f.create_group("conv2d_1")
        g.attrs["weight_names"] = [b"conv2d_1/kernel:0"]
        g.create_dataset("conv2d_1/kernel:0", data=np.zeros((3, 3, 1, 8), np.float32))
    with pytest.raises(ConfigError, match=r"conv2d_1/kernel should be \(5, 5, 1, 32\)"):
        load_dronet(bad)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    with pytest.raises(ConfigError, match="not a Keras HDF5"):
        read_keras_h5(junk.read_bytes(), junk)


def test_an_import_never_writes_over_a_weight_set(tmp_path: Path) -> None:

    out = tmp_path / "kept"
    out.mkdir()
    (out / "manifest.json").write_text('{"kept": true}\n')
    with pytest.raises(ConfigError, match="already holds a weight set"):
        import_dronet(None, out)
    assert (out / "manifest.json").read_text() == '{"kept": true}\n'
