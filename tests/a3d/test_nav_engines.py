"""The two engines: agreement, buffers, bad input, bad model files."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from a3d.errors import ConfigError, InputError
from a3d.nav import RESOLUTIONS_PX, NavEngine, load_engine
from a3d.nav.artifacts import default_weights_dir, load_model, onnx_name
from a3d.nav.preprocess import resize_gray, to_unit_float


@pytest.fixture(scope="module")
def onnx_engine() -> Iterator[NavEngine]:
    with load_engine("onnx", threads=1) as e:
        yield e


@pytest.fixture(scope="module")
def ts_engine() -> Iterator[NavEngine]:
    with load_engine("torchscript", threads=1) as e:
        yield e


def frames(n: int, shape: tuple[int, ...] = (448, 448)) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rng.integers(0, 256, shape, np.uint8) for _ in range(n)]


@pytest.mark.parametrize("resolution", RESOLUTIONS_PX)
def test_engines_agree_with_each_other_and_with_the_model(
    onnx_engine: NavEngine, ts_engine: NavEngine, resolution: int
) -> None:
    model = load_model()
    for frame in frames(3) + frames(2, (300, 500, 3)):
        a = onnx_engine.infer(frame, resolution)
        b = ts_engine.infer(frame, resolution)
        assert abs(a.steering_rad - b.steering_rad) < 1e-4
        assert abs(a.collision_prob - b.collision_prob) < 1e-4
        gray = resize_gray(frame, resolution)
        with torch.no_grad():
            steer, coll = model(torch.from_numpy(to_unit_float(gray))[None, None])
        assert abs(a.steering_rad - float(steer)) < 1e-4
        assert abs(a.collision_prob - float(coll)) < 1e-4


def test_preallocated_buffers_are_reused_and_results_repeat(onnx_engine: NavEngine) -> None:
    f1, f2 = frames(2)
    buf = onnx_engine.input_buffer(224)
    first = onnx_engine.infer(f1, 224)
    other = onnx_engine.infer(f2, 224)
    again = onnx_engine.infer(f1, 224)
    assert onnx_engine.input_buffer(224) is buf
    assert first == again
    assert first != other


def test_infer_resized_equals_infer_on_a_frame_at_the_resolution(ts_engine: NavEngine) -> None:
    (frame,) = frames(1, (112, 112))
    assert ts_engine.infer_resized(frame) == ts_engine.infer(frame, 112)
    bgr = np.repeat(frame[:, :, None], 3, axis=2)
    assert ts_engine.infer_resized(bgr) == ts_engine.infer(frame, 112)


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((448, 448), np.float32), "dtype is float32"),
        (np.zeros((0, 448), np.uint8), "empty|at least"),
        (np.zeros((1, 1), np.uint8), "1x1 px"),
        (np.zeros((448,), np.uint8), "1 dimensions"),
        (np.zeros((2, 448, 448, 1), np.uint8), "4 dimensions"),
        (np.zeros((448, 448, 4), np.uint8), "4 channels"),
        ([[0, 1], [2, 3]], "numpy array"),
    ],
)
def test_bad_images_are_input_errors(onnx_engine: NavEngine, image: object, match: str) -> None:
    with pytest.raises(InputError, match=match):
        onnx_engine.infer(image, 224)  # type: ignore[arg-type]


def test_unsupported_resolution(onnx_engine: NavEngine) -> None:
    (frame,) = frames(1)
    with pytest.raises(InputError, match="unsupported resolution_px 300"):
        onnx_engine.infer(frame, 300)
    with pytest.raises(InputError, match="infer_resized needs"):
        onnx_engine.infer_resized(frames(1, (300, 300))[0])


def copy_weights(tmp_path: Path) -> Path:
    out = tmp_path / "weights"
    out.mkdir()
    src = default_weights_dir()
    for item in src.iterdir():
        if item.name.endswith((".pt", ".onnx", ".json")):
            (out / item.name).write_bytes(item.read_bytes())
    return out


@pytest.mark.parametrize("kind", ["onnx", "torchscript"])
def test_corrupt_model_file_names_the_file(tmp_path: Path, kind: str) -> None:
    d = copy_weights(tmp_path)
    victim = d / (onnx_name(448) if kind == "onnx" else "dronet_spp.ts.pt")
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match=rf"{victim.name} is corrupt"):
        load_engine(kind, weights_dir=d)


def test_garbage_that_matches_its_checksum_is_still_a_config_error(tmp_path: Path) -> None:
    d = copy_weights(tmp_path)
    victim = d / onnx_name(112)
    victim.write_bytes(b"not an onnx graph")
    manifest = json.loads((d / "manifest.json").read_text())
    import hashlib

    manifest["files"][victim.name]["sha256"] = hashlib.sha256(b"not an onnx graph").hexdigest()
    (d / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ConfigError, match=rf"{victim.name} cannot be loaded"):
        load_engine("onnx", weights_dir=d)


def test_missing_model_files(tmp_path: Path) -> None:
    d = copy_weights(tmp_path)
    (d / onnx_name(224)).unlink()
    with pytest.raises(ConfigError, match=onnx_name(224)):
        load_engine("onnx", weights_dir=d)
    shutil.rmtree(d)
    with pytest.raises(ConfigError, match="manifest"):
        load_engine("onnx", weights_dir=d)


def test_unknown_kind_and_bad_threads() -> None:
    with pytest.raises(ConfigError, match="unknown engine kind"):
        load_engine("tensorrt")
    with pytest.raises(ConfigError, match="threads"):
        load_engine("onnx", threads=0)


def test_fastest_picks_an_engine_per_resolution() -> None:
    with load_engine("fastest", threads=1, resolutions_px=(112,)) as e:
        (frame,) = frames(1)
        out = e.infer(frame, 112)
        assert 0.0 < out.collision_prob < 1.0
        assert "112px:" in e.describe()
