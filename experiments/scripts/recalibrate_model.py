"""Re-estimate a weight set's BatchNorm statistics or steering head on frozen features.

    .venv/bin/python experiments/scripts/recalibrate_model.py WEIGHTS
        --steering-ridge 0.01 --out DIR
    .venv/bin/python experiments/scripts/recalibrate_model.py WEIGHTS --batchnorm --frames 2000 \
        --frame-seed 4242 --out DIR

No gradient steps (``train.nav.recalibrate``). It renders ``--frames`` training frames as
the ``scratch`` recipe draws them (the training routes of ``--route-seed``, half with a
random look, appearance strength 1.5), augments them as a training batch is (JPEG,
mirror) at every served resolution, then either

* ``--batchnorm``: sets every BatchNorm layer to the mean and variance over 40 batches
  of 32 per resolution ("precise BN"), or
* ``--steering-ridge A``: refits the steering head by ridge regression (penalty ``A``
  on the mean squared error) on the eval-mode SPP features of every frame at every
  resolution, which undoes the shrinkage DroNet's dropout puts on it;

prints the steering RMSE and the 448 px prediction/label ratio per |label| bin on the
recipe's validation frames before and after, and exports the result to ``--out`` (a
weight set that ``a3d study latency --weights DIR`` flies). Numbers in
experiments/2026-12-23-recalibration.md.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from a3d.nav.preprocess import RESOLUTIONS_PX
from a3d.options.types import COUNT, SEED, Number, input_dir, output_path

BN_BATCHES_PER_RESOLUTION = 40
BN_BATCH_SIZE = 32
# The order the batches are drawn in, largest first (the flown weights were made so).
ORDER_PX = tuple(sorted(RESOLUTIONS_PX, reverse=True))
CHUNK = 256  # frames augmented at once for the head's features (448 px: 200 MB a chunk)


def steering_rows(model: Any, val: Any) -> dict[str, Any]:
    """Steering RMSE per resolution and the bend ratios (|label| 0.1-0.9 rad) at each."""
    from train.nav.loop import evaluate_dataset

    out: dict[str, Any] = {}
    for r in ORDER_PX:
        m = evaluate_dataset(model, val, r)
        ratios = [round(x[2], 3) for x in m.ratio_by_label_bin() if 0.1 <= x[0] < 0.9]
        out[str(r)] = {"rmse_rad": round(m.rmse, 4), "bend_ratios": ratios}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", type=input_dir("weight set"))
    ap.add_argument(
        "--out",
        type=output_path("weight set folder", folder=True),
        required=True,
        help="folder for the new weight set",
    )
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--batchnorm", action="store_true", help="re-estimate BatchNorm statistics")
    what.add_argument(
        "--steering-ridge",
        type=Number(lo=0.0, hi=100.0),
        default=None,
        help="refit the steering head with this ridge penalty",
    )
    ap.add_argument("--frames", type=COUNT, default=3000, help="training frames rendered")
    ap.add_argument("--frame-seed", type=SEED, default=4243, help="the training frames' draw")
    ap.add_argument(
        "--route-seed", type=SEED, default=3, help="the recipe's --seed: its routes (default: 3)"
    )
    ap.add_argument("--train-routes", type=COUNT, default=40, help="generated roads (default: 40)")
    ap.add_argument(
        "--curvy-routes", type=COUNT, default=40, help="generated curvy paths (default: 40)"
    )
    ap.add_argument(
        "--val-frames", type=COUNT, default=600, help="validation frames (default: 600)"
    )
    ap.add_argument("--threads", type=COUNT, default=2, help="torch threads (default: 2)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of lines")
    ns = ap.parse_args(argv)

    import torch

    from a3d.cli.model import DEFAULT_VAL_ROUTES, route_sets, sample_config
    from a3d.nav.artifacts import load_model
    from train.nav.data import AugmentConfig, make_batch
    from train.nav.dataset import sample_frames
    from train.nav.export import export_weight_set
    from train.nav.recalibrate import (
        recalibrate_batchnorm,
        ridge_head,
        spp_features,
        with_steering_head,
    )
    from train.nav.recipe import TRAIN_SAMPLE, frames_to_dataset

    torch.set_num_threads(ns.threads)
    train_routes, val_routes = route_sets(
        ns.train_routes, ns.curvy_routes, DEFAULT_VAL_ROUTES, ns.route_seed
    )
    frames = frames_to_dataset(
        list(sample_frames(train_routes, ns.frames, ns.frame_seed, TRAIN_SAMPLE)),
        "rendered training frames",
    )
    val = frames_to_dataset(
        list(sample_frames(val_routes, ns.val_frames, ns.route_seed + 1, sample_config())),
        "rendered validation frames",
    )
    model = load_model(ns.weights).eval()
    rng = np.random.default_rng(0)
    augment = AugmentConfig()
    info: dict[str, Any] = {"from": str(ns.weights), "frames": ns.frames}
    if ns.batchnorm:
        batch_size = min(BN_BATCH_SIZE, len(frames))
        # A generator: each batch is made when the estimate takes it (120 at 448 px would
        # hold gigabytes at once).
        batches = (
            torch.from_numpy(
                make_batch(
                    frames, rng.choice(len(frames), batch_size, replace=False), r, rng, augment
                ).x
            )
            for r in ORDER_PX
            for _ in range(BN_BATCHES_PER_RESOLUTION)
        )
        new = recalibrate_batchnorm(model, batches)
        info["batchnorm"] = {"batches_per_resolution": BN_BATCHES_PER_RESOLUTION}
    else:
        feats, targets = [], []
        for r in ORDER_PX:
            # In chunks, in frame order: the same augmentation draws as one whole batch.
            for i in range(0, len(frames), CHUNK):
                batch = make_batch(
                    frames, np.arange(i, min(i + CHUNK, len(frames))), r, rng, augment
                )
                feats.append(spp_features(model, batch.x))
                targets.append(batch.steering_rad)
        head = ridge_head(np.concatenate(feats), np.concatenate(targets), ns.steering_ridge)
        new = with_steering_head(model, head)
        info["steering_ridge"] = ns.steering_ridge
    before, after = steering_rows(model, val), steering_rows(new, val)
    export_weight_set(new, ns.out, trained=True, info={"recalibrated": info})
    if ns.json:
        print(json.dumps({"before": before, "after": after, "out": str(ns.out)}))
    else:
        for name, rows in (("before", before), ("after", after)):
            cells = [f"{r} px {v['rmse_rad']:.4f} rad {v['bend_ratios']}" for r, v in rows.items()]
            print(f"{name}: " + "; ".join(cells))
        print(f"weight set: {ns.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
