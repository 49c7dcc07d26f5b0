"""DroNet's dataset folders in and out: order, sign, masks, refusals, a round trip."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from a3d.cli import main
from a3d.errors import ConfigError
from train.nav.data import load_shards
from train.nav.dronet_folders import experiments, import_dronet, read_experiment


def _image(value: int, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """A frame whose centre carries ``value`` (a 4:3 colour frame, as a camera's)."""
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[:, :] = (value, value, value)
    return img


def _experiment(folder: Path, values: list[float], kind: str, names: list[str]) -> None:
    (folder / "images").mkdir(parents=True)
    for name, v in zip(names, values, strict=True):
        ext = Path(name).suffix
        ok = cv2.imwrite(str(folder / "images" / name), _image(int(40 + 100 * abs(v))))
        assert ok, ext
    if kind == "steering":
        rows = "\n".join(f"{v},0.5,10.0,37.1,-122.2,10" for v in values)
        (folder / "sync_steering.txt").write_text("# angle,torque,speed,lat,long,alt\n" + rows)
    else:
        (folder / "labels.txt").write_text("\n".join(str(int(v)) for v in values) + "\n")


@pytest.fixture()
def dronet_root(tmp_path: Path) -> Path:
    root = tmp_path / "dronet"
    # Sorted by the first integer in the name: frame_2 before frame_10.
    _experiment(
        root / "training" / "HMB_1",
        [0.1, -0.2, 0.5],
        "steering",
        ["frame_10.png", "frame_1.png", "frame_2.png"],
    )
    _experiment(root / "training" / "coll_1", [1.0, 0.0], "collision", ["0.jpg", "1.jpg"])
    _experiment(root / "validation" / "HMB_2", [0.3], "steering", ["frame_0.png"])
    return root


def test_import_keeps_order_converts_the_sign_and_masks_the_other_head(dronet_root: Path) -> None:
    out = dronet_root.parent / "shards"
    m = import_dronet([dronet_root], out)
    assert m["frames"] == 6
    train = load_shards(sorted((out / "train").glob("*.npz")))
    # frame_1, frame_2, frame_10 (by number, not by name) take the first, second and
    # third angle; DroNet's left positive becomes the project's right positive: negated.
    assert np.allclose(train.steering_rad[:3], [-0.1, 0.2, -0.5])
    assert train.images.shape == (5, 448, 448)
    centre = train.images[:, 224, 224].astype(int)
    # the images were written frame_10, frame_1, frame_2 with 50, 60, 90 at the centre
    assert list(np.abs(centre[:3] - [60, 90, 50]) <= 2) == [True] * 3
    assert train.steering_known is not None and train.collision_known is not None
    assert list(train.steering_known) == [1, 1, 1, 0, 0]
    assert list(train.collision_known) == [0, 0, 0, 1, 1]
    assert list(train.collision[3:]) == [1, 0]
    val = load_shards(sorted((out / "val").glob("*.npz")))
    assert np.allclose(val.steering_rad, [-0.3])


def test_a_round_trip_through_dronet_folders(
    dronet_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shared = tmp_path / "shared"
    assert main(["model", "dataset", "--from-dronet", str(dronet_root), "--out", str(shared),
                 "--format", "dronet"]) == 0  # fmt: skip
    found = {(split, e.path.name): e for split, e in experiments(shared)}
    assert set(found) == {
        ("train", "HMB_1_steering"),
        ("train", "coll_1_collision"),
        ("val", "HMB_2_steering"),
    }
    steer = found[("train", "HMB_1_steering")]
    assert steer.kind == "steering" and np.allclose(steer.values, [0.1, -0.2, 0.5])
    assert found[("train", "coll_1_collision")].values == (1.0, 0.0)
    img = cv2.imread(str(steer.images[0]), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.shape == (448, 448) and img.dtype == np.uint8
    again = tmp_path / "again"
    assert main(["model", "dataset", "--from-dronet", str(shared), "--out", str(again)]) == 0
    a = load_shards(sorted((tmp_path / "again" / "train").glob("*.npz")))
    first = load_shards(sorted(import_dir(dronet_root, tmp_path / "first").glob("*.npz")))
    assert np.array_equal(a.images, first.images)  # the 448 px png are lossless
    assert np.allclose(a.steering_rad, first.steering_rad, atol=1e-6)
    capsys.readouterr()


def import_dir(root: Path, out: Path) -> Path:
    import_dronet([root], out)
    return out / "train"


def test_a_log_dataset_written_as_dronet_folders(tmp_path: Path) -> None:
    """Frames with both labels appear in a steering and a collision experiment."""
    import json

    from tests.train.nav.test_log_dataset import STRAIGHT, _png, _state, _synthetic_log

    states = [_state(round(k / 10 * 1e9), 0.3 * k, 0.0, 0.0) for k in range(40)]
    log = _synthetic_log(
        tmp_path / "demo.mcap", [(k / 10 + 0.05, _png()) for k in range(40)], states
    )
    route = tmp_path / "straight.json"
    route.write_text(json.dumps(STRAIGHT))
    out = tmp_path / "dronet"
    argv = ["model", "dataset", "--from-log", str(log), "--route", str(route)]
    assert main([*argv, "--out", str(out), "--format", "dronet", "--val-frac", "0"]) == 0
    found = {e.path.name: e for _, e in experiments(out)}
    assert set(found) == {"demo_steering", "demo_collision"}
    assert len(found["demo_steering"].images) == len(found["demo_collision"].images) == 40
    assert not any(p.name.startswith(".shards") for p in out.iterdir())


def test_bad_folders_are_named(tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    (bad / "images").mkdir(parents=True)
    with pytest.raises(ConfigError, match=r"neither sync_steering\.txt nor labels\.txt"):
        read_experiment(bad)
    _experiment(tmp_path / "short", [0.1], "steering", ["1.png", "2.png"][:1])
    cv2.imwrite(str(tmp_path / "short" / "images" / "2.png"), _image(0))
    with pytest.raises(ConfigError, match=r"2 images but only 1 steering angles"):
        read_experiment(tmp_path / "short")
    _experiment(tmp_path / "three", [1.0], "collision", ["1.png"])
    (tmp_path / "three" / "labels.txt").write_text("3\n")
    with pytest.raises(ConfigError, match="must be 0 or 1"):
        read_experiment(tmp_path / "three")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no DroNet experiment folders"):
        list(experiments(tmp_path / "empty"))
