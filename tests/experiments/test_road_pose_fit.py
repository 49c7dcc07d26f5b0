"""experiments/scripts/road_pose_fit.py: the R^2 of a round's road-pose head, from its
checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.world.generator import training_routes
from tests.script_module import load_script
from train.nav.checkpoint import save_checkpoint
from train.nav.loop import NavTrainConfig, TrainState, train
from train.nav.recipe import RenderedFrames


def _script():  # type: ignore[no-untyped-def]
    return load_script("road_pose_fit")


def _round(tmp_path: Path, road_pose_weight: float) -> Path:
    """A few steps on rendered frames, checkpointed as a recipe round is."""
    cfg = NavTrainConfig(epochs=1, steps_per_epoch=3, batch_size=8, pool_size=16, pool_refresh=2,
                      resolutions_px=(112,), resolution_weights=(1.0,), threads=1,
                      road_pose_weight=road_pose_weight)  # fmt: skip
    out = tmp_path / f"round-w{road_pose_weight:g}"
    states: list[TrainState] = []
    source = RenderedFrames(training_routes(1), seed=0, frames_per_route=8)
    train(cfg, source, on_checkpoint=states.append)
    save_checkpoint(states[-1], out)
    return out


def test_r2_of_the_head_per_route_group(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _round(tmp_path, 1.0)
    argv = [str(run), "--training-routes", "1", "--routes", "campus", "--frames", "12"]
    assert _script().main([*argv, "--resolution", "112", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["routes"] for r in rows] == ["1 training routes", "campus"]
    for r in rows:  # three steps learn little: an R^2, not a claim about it
        assert set(r) == {"routes", "lateral_offset_frac", "heading_error_rad"}
        assert all(v <= 1.0 for k, v in r.items() if k != "routes")


def test_a_round_without_a_head_is_named(tmp_path: Path) -> None:
    run = _round(tmp_path, 0.0)
    with pytest.raises(SystemExit, match="has no road-pose head"):
        _script().main([str(run), "--training-routes", "0", "--frames", "4"])
