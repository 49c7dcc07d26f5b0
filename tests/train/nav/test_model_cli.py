"""``a3d model ...`` on a tiny synthetic dataset: train -> weight set -> eval --json."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from a3d.cli import main
from a3d.nav.artifacts import default_weights_dir, load_weight_set
from train.nav.checkpoint import ROAD_POSE_HEAD_NAME, load_road_pose_head

KEYS = {"resolution", "jpeg_quality", "rmse", "eva", "collision_acc", "collision_f1"}


def write_shard(path: Path, n: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    steer = rng.uniform(-0.5, 0.5, n).astype(np.float32)
    coll = (np.arange(n) % 2).astype(np.uint8)
    imgs = rng.integers(0, 256, (n, 448, 448), dtype=np.uint8)
    np.savez(path, images=imgs, steering_rad=steer, collision=coll)
    return path


def test_train_then_eval_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    (data / "train").mkdir(parents=True)
    (data / "val").mkdir()
    write_shard(data / "train" / "shard-00000.npz", 16, 0)
    write_shard(data / "val" / "shard-00000.npz", 6, 1)
    out = tmp_path / "model"
    argv = ["model", "train", "--data", str(data), "--out", str(out)]
    argv += ["--epochs", "1", "--steps-per-epoch", "2", "--batch-size", "8", "--threads", "1"]
    assert main(argv) == 0
    ws = load_weight_set(out)
    assert ws.trained and ws.manifest["info"]["train_frames"] == 16
    assert (out / "train_steps.csv").read_text().count("\n") == 3
    assert (out / "training_curve.png").stat().st_size > 1000
    capsys.readouterr()

    shard = write_shard(tmp_path / "held_out.npz", 5, 2)
    argv = ["model", "eval", "--data", str(shard), "--weights", str(out), "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 12
    assert all(set(r) >= KEYS for r in rows)
    grid = {(r["resolution"], r["jpeg_quality"]) for r in rows}
    assert grid == {(r, q) for r in (112, 224, 448) for q in (0, 95, 60, 10)}

    assert main(["model", "eval", "--data", str(shard), "--weights", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| 448 | raw |" in table and "| 112 | 10 |" in table


def test_missing_shards_and_bad_weights_are_user_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["model", "train", "--data", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    assert "no training shards" in capsys.readouterr().err
    assert main(["model", "info", "--weights", str(tmp_path)]) == 2
    assert "manifest" in capsys.readouterr().err


def test_eval_renders_held_out_frames_on_the_fly(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["model", "eval", "--route", "campus", "--frames", "6", "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 12 and all(r["samples"] == 6 for r in rows)
    for r in rows:
        bins = r["ratio_by_label_bin"]
        assert [set(b) for b in bins] == [{"lo_rad", "hi_rad", "ratio", "n"}] * len(bins)
        assert sum(b["n"] for b in bins) == 6 and bins[0]["lo_rad"] == 0.0


def test_train_on_frames_rendered_as_training_goes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The scratch recipe's round 0, here distilling two teachers into the labels."""
    out = tmp_path / "model"
    argv = ["model", "train", "--out", str(out), "--preset", "scratch"]
    argv += ["--train-routes", "1", "--curvy-routes", "1"]
    argv += ["--val-routes", "1", "--val-frames", "8", "--pool-size", "16"]
    argv += ["--pool-refresh", "2", "--epochs", "1", "--steps-per-epoch", "3"]
    argv += ["--batch-size", "8", "--threads", "1", "--rounds", "0", "--quiet"]
    shipped = str(default_weights_dir())
    assert main([*argv, "--teacher", shipped, "--teacher", shipped, "--teacher-weight", "0.7"]) == 0
    info = load_weight_set(out).manifest["info"]
    assert info["train_frames"] == 16 + 3 * 2  # the pool, then two fresh frames a step
    assert info["val_frames"] == 8
    assert "rendered on the fly from 2 routes" in info["train_source"]
    assert (out / "round-0" / "checkpoint.pt").is_file()
    assert [r["round"] for r in info["recipe"]["rounds"]] == [0]
    assert "targets 0.7 of the way to 2 teachers' mean" in capsys.readouterr().out
    recipe = info["recipe"]
    assert recipe["first"]["teacher_weight"] == recipe["finetune"]["teacher_weight"] == 0.7
    sha = load_weight_set().manifest["files"]["dronet_spp.state.pt"]["sha256"]
    assert [t["state_sha256"] for t in recipe["teachers"]] == [sha, sha]
    (out / "round-0" / "manifest.json").unlink()  # as if killed before the round's end
    assert main([*argv, "--resume"]) == 2  # without its teachers
    assert "resume with the same --teacher weight sets" in capsys.readouterr().err


def test_a_recipe_trains_to_the_labels_it_is_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--label-near-m/--label-far-m: recorded with the weights, held to on --resume."""
    from sim.world.generator import training_routes
    from sim.world.labels import LabelConfig, labels_for
    from train.nav.dataset import SampleConfig, stream_frames
    from train.nav.recipe import RenderedFrames

    out = tmp_path / "model"
    argv = ["model", "train", "--out", str(out), "--preset", "scratch"]
    argv += ["--train-routes", "1", "--curvy-routes", "1", "--val-routes", "1"]
    argv += ["--val-frames", "8", "--pool-size", "16", "--pool-refresh", "2", "--epochs", "1"]
    argv += ["--steps-per-epoch", "2", "--batch-size", "8", "--threads", "1", "--rounds", "0"]
    argv += ["--quiet"]
    assert main([*argv, "--label-near-m", "5", "--label-far-m", "12"]) == 0
    labels = load_weight_set(out).manifest["info"]["recipe"]["labels"]
    assert (labels["lookahead_m"], labels["far_lookahead_m"]) == (5.0, 12.0)
    (out / "round-0" / "manifest.json").unlink()  # as if killed before the round's end
    assert main([*argv, "--resume"]) == 2  # to the default labels
    assert "resume with the same --label-near-m and --label-far-m" in capsys.readouterr().err
    # The frames a round trains on carry its labels (a nearer point turns harder back).
    routes = training_routes(1, first_seed=3)
    near = LabelConfig(lookahead_m=4.0)
    got = RenderedFrames(routes, 0, 40, labels=near).take(40)
    want = list(itertools.islice(stream_frames(routes, 0, 40, SampleConfig(), labels=near), 40))
    np.testing.assert_array_equal(
        got.steering_rad, np.float32([f.labels.steering_rad for f in want])
    )
    by_name = {r.name: r for r in routes}
    assert all(f.labels == labels_for(by_name[f.route], f.pose, config=near) for f in want[:5])
    assert any(f.labels != labels_for(by_name[f.route], f.pose) for f in want[:5])
    # eval scores against the default label and says the weights were trained to others;
    # given the same flags it scores against their own, on frames labelled that way.
    ev = ["model", "eval", "--route", "campus", "--frames", "6", "--weights", str(out)]
    ev += ["--json", "--quiet"]
    capsys.readouterr()
    assert main(ev) == 0
    assert "trained to labels near 5 m, far 12 m" in capsys.readouterr().err
    assert main([*ev, "--label-near-m", "5", "--label-far-m", "12"]) == 0
    assert capsys.readouterr().err == ""
    from train.nav.splits import eval_frames

    own, _ = eval_frames(["campus"], 6, labels=LabelConfig(lookahead_m=5.0, far_lookahead_m=12.0))
    default, _ = eval_frames(["campus"], 6)
    assert not np.array_equal(own.steering_rad, default.steering_rad)
    shard = tmp_path / "shard.npz"
    shard.write_bytes(b"")  # refused before it is read
    assert main(["model", "eval", "--data", str(shard), "--label-far-m", "12"]) == 2
    assert "--data holds its labels" in capsys.readouterr().err


def test_teachers_are_checked_before_any_frame_renders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["model", "train", "--out", str(tmp_path / "m"), "--preset", "scratch", "--quiet"]
    assert main([*argv, "--teacher-weight", "0.5"]) == 2  # no teacher to weigh
    assert "--teacher-weight needs at least one --teacher" in capsys.readouterr().err
    assert main([*argv, "--teacher", str(tmp_path)]) == 2  # a folder, not a weight set
    assert "model manifest" in capsys.readouterr().err
    shipped = str(default_weights_dir())
    assert main([*argv, "--teacher", shipped, "--data", str(tmp_path)]) == 2
    assert "not --data" in capsys.readouterr().err


@pytest.mark.slow
def test_the_short_recipe_flies_a_dagger_round_and_resumes(tmp_path: Path) -> None:
    """Round 0, one virtual flight of its weights, a DAgger round on where it went."""
    out = tmp_path / "model"
    argv = ["model", "train", "--out", str(out), "--preset", "short", "--quiet"]
    argv += ["--train-routes", "1", "--curvy-routes", "1", "--val-routes", "1"]
    argv += ["--val-frames", "8", "--threads", "1"]
    assert main(argv) == 0
    info = load_weight_set(out).manifest["info"]
    rounds = info["recipe"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1]
    assert rounds[1]["rollouts"]["flights"] == 1
    assert "visited poses" in info["train_source"]
    visited = np.load(out / "round-1" / "visited.npz")
    assert len(visited["pose"]) > 10 and visited["pose"].shape[1] == 6
    curve = (out / "train_steps.csv").read_text().count("\n")
    assert curve == 1 + 3 + 2  # header, round 0's steps, round 1's
    # Finished rounds are kept: resuming does no work and gives the same weights.
    before = (out / "dronet_spp.state.pt").read_bytes()
    assert main([*argv, "--resume"]) == 0
    assert (out / "dronet_spp.state.pt").read_bytes() == before


def test_flight_check_compares_decisions_with_labels_along_the_flight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A made-up flight along campus's first bend whose "model" says half the label."""
    from a3d import msgs
    from a3d.flight_log import FlightLogWriter
    from sim.world.camera import DronePose
    from sim.world.labels import labels_for
    from sim.world.route_io import load_route

    route = load_route("campus")
    path = tmp_path / "flight.mcap"
    log = FlightLogWriter(path, metadata={"route": "campus"}, monotonic_ns=0)
    for k, s in enumerate(np.arange(30.0, 60.0, 0.5)):
        p = route.pose_at(float(s))
        t = 1_000_000_000 + k * 100_000_000
        pos = msgs.Vector3(x=p.north_m, y=p.east_m, z=-2.5)
        log.write(
            "/sim/vehicle_pose",
            msgs.VehicleState(timestamp_ns=t, position_ned_m=pos, yaw_rad=p.heading_rad),
        )
        label = labels_for(route, DronePose.level(p.north_m, p.east_m, p.heading_rad)).steering_rad
        if k % 2 == 0:
            log.write(
                "/nav/decision",
                msgs.NavDecision(
                    timestamp_ns=t, capture_time_ns=t, steering_rad=0.5 * label, collision_prob=0.0
                ),
            )
    log.close()
    assert main(["model", "flight-check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "30 decisions on campus" in out
    ratios = [line.split("|")[4].strip() for line in out.splitlines() if line.startswith("| 0.")]
    assert "0.50" in ratios and set(ratios) <= {"-", "0.50"}
    # Against a label with a nearer far point, the same decisions are no longer half of it.
    assert main(["model", "flight-check", str(path), "--label-far-m", "10"]) == 0
    out = capsys.readouterr().out
    assert "(near 8 m, far 10 m)" in out
    ratios = [line.split("|")[4].strip() for line in out.splitlines() if line.startswith("| 0.")]
    assert set(ratios) - {"-", "0.50"}
    assert main(["model", "flight-check", str(tmp_path / "missing.mcap")]) == 2


def test_dagger_from_given_weights_skips_round_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--from-weights: the shipped set is round 0; one DAgger round fine-tunes it with
    the given balance, looks, road-pose head, learning rate, epochs and visited share,
    and the curve holds only what was trained here."""
    out = tmp_path / "model"
    argv = ["model", "train", "--out", str(out), "--preset", "short", "--quiet"]
    argv += ["--train-routes", "1", "--curvy-routes", "1", "--val-routes", "1"]
    argv += ["--val-frames", "8", "--threads", "1", "--label-balance", "0.25"]
    argv += ["--random-look-frac", "0", "--appearance-strength", "1"]
    argv += ["--road-pose-weight", "0.5", "--from-weights", str(default_weights_dir())]
    argv += ["--finetune-lr", "1e-4", "--finetune-epochs", "1", "--visited-frac", "0.5"]
    argv += ["--dropout", "0.1"]
    assert main(argv) == 0
    shipped = load_weight_set().manifest
    round0 = load_weight_set(out / "round-0").manifest
    assert round0["files"]["dronet_spp_448.onnx"] == shipped["files"]["dronet_spp_448.onnx"]
    assert not (out / "round-0" / "checkpoint.pt").is_file()  # copied, not trained
    info = load_weight_set(out).manifest["info"]
    assert [r["round"] for r in info["recipe"]["rounds"]] == [0, 1]
    assert info["recipe"]["finetune"]["label_balance"] == 0.25
    assert info["recipe"]["finetune"]["road_pose_weight"] == 0.5
    assert info["recipe"]["finetune"]["dropout"] == info["recipe"]["first"]["dropout"] == 0.1
    assert (info["recipe"]["finetune"]["lr"], info["recipe"]["finetune"]["epochs"]) == (1e-4, 1)
    assert info["recipe"]["visited_frac"] == 0.5
    sample = info["recipe"]["sample"]
    assert (sample["random_look_frac"], sample["appearance_strength"]) == (0.0, 1.0)
    steps = (out / "train_steps.csv").read_text().splitlines()
    assert len(steps) == 1 + 2  # round 1's steps
    pose_mse = [float(row.split(",")[-1]) for row in steps[1:]]
    assert steps[0].endswith(",pose_mse") and all(v > 0 for v in pose_mse)
    # The shipped set has no road-pose head, so round 1 trained a new one; it is kept
    # beside round 1's weights and the final set, and an export carries it along.
    assert "a new one starts from random weights" in capsys.readouterr().out
    assert (out / "round-1" / ROAD_POSE_HEAD_NAME).is_file()
    assert (out / ROAD_POSE_HEAD_NAME).is_file()
    assert main(["model", "export", "--weights", str(out), "--out", str(tmp_path / "ex")]) == 0
    assert load_road_pose_head(tmp_path / "ex") is not None


def test_from_weights_needs_a_dagger_round_or_shards(tmp_path: Path) -> None:
    weights = str(default_weights_dir())
    base = ["model", "train", "--out", str(tmp_path / "m"), "--from-weights", weights]
    assert main([*base, "--rounds", "0", "--val-frames", "2"]) == 2
    assert main([*base, "--data", str(tmp_path)]) == 2  # a folder without shards


def test_the_shipped_recipe_fine_tunes_its_named_parent(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The default preset is the shipped weights' recipe: a DAgger round on model v2, the
    weight set kept in train/nav/weights/v2, which it starts from when no --from-weights
    is given; a missing parent is named, with what to do, before any work."""
    from dataclasses import replace

    from a3d.errors import ConfigError
    from train.nav.recipe import PRESETS, V2_WEIGHTS

    shipped = PRESETS["shipped"]
    assert shipped.start_weights(None) == V2_WEIGHTS
    assert shipped.start_weights(tmp_path) == tmp_path
    assert (shipped.rounds, shipped.finetune.label_balance, shipped.seed) == (1, 0.0, 1)
    assert PRESETS["scratch"].parent is None and PRESETS["scratch"].start_weights(None) is None
    # Starting from the parent needs a DAgger round: refused before anything is written.
    assert main(["model", "train", "--out", str(tmp_path / "m"), "--rounds", "0"]) == 2
    assert "at least one DAgger round" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    with pytest.raises(ConfigError, match=r"gone is missing.*--from-weights.*--preset scratch"):
        replace(shipped, parent=tmp_path / "gone").check_start(None)


def test_import_dronet_then_info_and_eval_describe_the_original(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "dronet"
    assert main(["model", "import-dronet", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "Loquercio" in said and "200 px only" in said
    assert (out / "DRONET_LICENSE").read_text().startswith("MIT License")
    assert main(["model", "info", "--weights", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["architecture"] == "dronet" and info["resolutions_px"] == [200]
    assert info["crop"] == "dronet" and info["verified"]
    assert main(["model", "info", "--weights", str(out)]) == 0
    text = capsys.readouterr().out
    assert "input: 200 px, dronet crop" in text and "real images" in text
    for crop in ("dronet", "centre-square"):
        argv = ["model", "eval", "--weights", str(out), "--route", "campus", "--frames", "4"]
        assert main([*argv, "--crop", crop, "--json", "--quiet"]) == 0
        rows = json.loads(capsys.readouterr().out)
        assert {(r["resolution"], r["crop"]) for r in rows} == {(200, crop)} and len(rows) == 4


def test_import_dronet_refuses_a_file_that_is_not_its_weights(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"no")
    assert main(["model", "import-dronet", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a Keras HDF5" in err[0]


def test_a_run_from_dronets_trunk_trains_round_0_instead_of_copying_the_parent(
    tmp_path: Path,
) -> None:
    """--preset dronet-trunk and --init-trunk on the shipped preset start round 0 from the
    trunk: the shipped recipe's parent (v2) is not copied in over it."""
    from a3d.cli import build_parser
    from a3d.errors import ConfigError
    from a3d.options.settings import build
    from train.nav.recipe import PRESETS
    from train.nav.train_settings import NavTrainSettings

    preset = PRESETS["dronet-trunk"]
    assert preset.trunk_from == "published" and preset.start_weights(None) is None
    base = ["model", "train", "--out", str(tmp_path / "m")]
    for extra in (["--preset", "dronet-trunk"], ["--init-trunk", "published"]):
        recipe = build(NavTrainSettings, build_parser().parse_args([*base, *extra])).recipe()
        assert recipe.trunk_from == "published" and recipe.start_weights(None) is None
        recipe.check_start(None)
        with pytest.raises(ConfigError, match="--from-weights skips round 0"):
            recipe.check_start(tmp_path)
