"""How well a training round's road-pose head knows where the drone is on the road.

    .venv/bin/python experiments/scripts/road_pose_fit.py RUN/round-3 --training-routes 6 \
        --routes campus,coastline --routes DIR/look-1000100.json,DIR/look-1000101.json

A round trained with ``--road-pose-weight`` keeps its auxiliary head only in its
checkpoint (the weight set never exports it). This reads the checkpoint, renders fresh
frames on each group of routes (as training places them: lateral and heading
perturbations, the routes' own looks) and prints the R^2 of the head's lateral offset
(in half widths) and heading error against the geometric labels, per group. Model v5's
recipe with the head at weight 1 scores about 0.6 on training routes and 0.2 on routes
of other looks after three rounds (experiments/2026-12-22-road-pose-head-finetune.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from a3d.nav.preprocess import RESOLUTIONS_PX, to_unit_float
from a3d.options.types import COUNT, COUNT_OR_ZERO, SEED, input_dir
from train.nav.data import ROAD_POSE_COLUMNS, downscale


def head_r2(
    round_dir: Path, routes: list[Any], frames: int, resolution_px: int, seed: int
) -> dict[str, float]:
    """R^2 per road-pose column of the head in ``round_dir``'s checkpoint on ``routes``."""
    import torch

    from a3d.nav.model import DroNetSPP
    from train.nav.checkpoint import load_checkpoint
    from train.nav.dataset import SampleConfig, sample_frames
    from train.nav.loop import clip_road_pose, new_road_pose_head
    from train.nav.recipe import frames_to_dataset

    state, _ = load_checkpoint(round_dir)
    if state.road_pose_head is None:
        raise SystemExit(
            f"{round_dir}: its checkpoint has no road-pose head (trained without "
            "--road-pose-weight)"
        )
    model = DroNetSPP()
    model.load_state_dict(state.model)
    head = new_road_pose_head()
    head.load_state_dict(state.road_pose_head)
    model.eval()
    rendered = list(sample_frames(routes, frames, seed, SampleConfig(random_look_frac=0.0)))
    data = frames_to_dataset(rendered, "rendered frames")
    assert data.road_pose is not None  # frames_to_dataset always carries it
    truth = clip_road_pose(torch.from_numpy(data.road_pose)).numpy()
    x = to_unit_float(np.stack([downscale(im, resolution_px) for im in data.images]))[:, None]
    with torch.no_grad():
        batches = [torch.from_numpy(x[i : i + 50]) for i in range(0, len(x), 50)]
        pred = np.concatenate([head(model.features(b)).numpy() for b in batches])
    r2 = 1.0 - ((truth - pred) ** 2).mean(axis=0) / truth.var(axis=0)
    return {name: round(float(v), 3) for name, v in zip(ROAD_POSE_COLUMNS, r2, strict=True)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("round_dir", type=input_dir("training round folder"))
    ap.add_argument(
        "--routes",
        action="append",
        default=None,
        help="a comma-separated group of route names or files; repeat for more groups "
        "(default: campus,coastline)",
    )
    ap.add_argument(
        "--training-routes",
        type=COUNT_OR_ZERO,
        default=6,
        help="a first group: the first N generated training routes (0: none)",
    )
    ap.add_argument("--frames", type=COUNT, default=200, help="frames rendered per group")
    ap.add_argument("--resolution", type=int, choices=RESOLUTIONS_PX, default=224)
    ap.add_argument("--seed", type=SEED, default=7, help="frame placements and looks")
    ap.add_argument("--json", action="store_true", help="one JSON object per group")
    ns = ap.parse_args(argv)
    from sim.world.generator import training_routes
    from sim.world.route_io import load_route

    groups: list[tuple[str, list[Any]]] = []
    if ns.training_routes:
        groups.append(
            (f"{ns.training_routes} training routes", training_routes(ns.training_routes))
        )
    for group in ns.routes or ["campus,coastline"]:
        names = [r for r in group.split(",") if r]
        groups.append((", ".join(Path(r).stem for r in names), [load_route(r) for r in names]))
    for label, routes in groups:
        r2 = head_r2(ns.round_dir, routes, ns.frames, ns.resolution, ns.seed)
        if ns.json:
            print(json.dumps({"routes": label, **r2}))
        else:
            print(f"{label}: " + ", ".join(f"R^2 {k} {v:.2f}" for k, v in r2.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
