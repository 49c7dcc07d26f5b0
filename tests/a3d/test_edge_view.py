"""The image as the edge sees it: crop, gray, resize, JPEG, decode: one definition."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from a3d.errors import InputError
from a3d.nav.edge_view import (
    decode_gray_jpeg,
    edge_view,
    encode_for_edge,
    truth_steering_rad,
    truth_view,
)
from a3d.nav.engines import load_engine
from a3d.nav.preprocess import dronet_cut, dronet_frame_size, resize_gray
from tests.mocks.single_resolution_weights import write_straight_dronet
from train.nav.data import jpeg_roundtrip


def test_the_edge_gets_the_models_crop_in_gray() -> None:
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, 80:560] = 200  # the centre square is bright, the sides dark
    data = encode_for_edge(img, 112, 90)
    gray = decode_gray_jpeg(data)
    assert gray is not None and gray.shape == (112, 112)
    assert gray.mean() > 190
    with pytest.raises(InputError, match="quality"):
        encode_for_edge(img, 112, 0)


def test_edge_view_is_the_onboard_input_through_jpeg() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (300, 400), dtype=np.uint8)
    for r, q in ((448, 95), (224, 60), (112, 10)):
        view = edge_view(img, r, q)
        assert view.image.shape == (r, r)
        assert view.jpeg_bytes == len(encode_for_edge(img, r, q))
        # training's augmentation is the same round trip on the same onboard input
        assert np.array_equal(view.image, jpeg_roundtrip(resize_gray(img, r), q))
    assert np.array_equal(truth_view(img), edge_view(img, 448, 95).image)


def test_garbage_does_not_decode() -> None:
    assert decode_gray_jpeg(b"not a jpeg") is None


def test_the_truth_of_a_single_resolution_set_is_at_its_own_resolution_and_crop(
    tmp_path: Path,
) -> None:
    """QoN's ideal decision is the model at 448 px through JPEG 95; a set with 200 px only
    (the original DroNet) gives it at 200 px with its own crop, not a resize to 448."""
    engine = load_engine("onnx", 1, weights_dir=write_straight_dronet(tmp_path / "d"))
    img = np.random.default_rng(1).integers(0, 255, (480, 640), dtype=np.uint8)
    view = truth_view(img, 200, "dronet")
    assert view.shape == (200, 200)
    assert np.array_equal(view, edge_view(img, 200, 95, "dronet").image)
    assert truth_steering_rad(engine, img) == engine.infer(view, 200).steering_rad
    centre = engine.infer(truth_view(img, 200), 200).steering_rad
    assert truth_steering_rad(engine, img) != centre


def test_dronet_crop_is_cut_from_a_camera_frame_of_the_served_size() -> None:
    """The world renders 448 x 448: at 448 px DroNet's crop is still cut from the frame
    (a frame already at the size is the cut only where the edge receives it)."""
    img = np.random.default_rng(2).integers(0, 255, (448, 448), dtype=np.uint8)
    cut = resize_gray(img, 448, "dronet")
    assert not np.array_equal(cut, img)
    frame = cv2.resize(img, dronet_frame_size(448), interpolation=cv2.INTER_LINEAR)
    assert np.array_equal(cut, dronet_cut(np.asarray(frame, np.uint8), 448))
