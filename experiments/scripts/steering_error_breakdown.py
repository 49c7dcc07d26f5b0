"""Where a weight set's steering error is: frames of its training routes against frames
of unseen routes, and the error by |label|, lateral offset and heading error.

    .venv/bin/python experiments/scripts/steering_error_breakdown.py WEIGHTS
        [--route-seed 3] [--json]

Both sets are rendered by the same sampler (`a3d model train`'s validation sampler:
the routes' own looks, lateral and heading perturbations, lagging and bend placements,
obstacle approaches), ``--frames`` each: the first from the training routes of the
recipe's ``--seed`` (``--route-seed``), the second from its validation routes. Equal
errors on both mean the network does not fit even the routes it trained on better
than new ones: no generalisation gap, so more data or regularisation cannot lower the
error; only a better fit can. The breakdown says whether the error sits in bends,
at offsets or everywhere. Numbers in experiments/2026-12-24-steering-error-breakdown.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
from typing import Any

import numpy as np

from a3d.options.types import COUNT, SEED, input_dir
from train.nav.metrics import ANGLE_BIN_EDGES_RAD  # the |label| bins of `a3d model eval`

OFFSET_EDGES = (0.0, 0.2, 0.4, 0.6, 0.8, np.inf)  # |lateral offset| in half widths
HEADING_EDGES_RAD = (0.0, 0.1, 0.2, 0.4, np.inf)


def breakdown(pred: np.ndarray, label: np.ndarray, by: np.ndarray, edges: Any) -> list[dict]:
    """Per bin of ``by``: frames, RMSE, share of the squared error, and the mean error
    towards the label's side (negative: under-steer)."""
    err = pred - label
    total = float(np.sum(err**2))
    rows = []
    for lo, hi in itertools.pairwise(edges):
        m = (by >= lo) & (by < hi)
        if not m.any():
            continue
        rows.append(
            {
                "lo": float(lo),
                "hi": float(hi),
                "n": int(m.sum()),
                "rmse_rad": round(float(np.sqrt(np.mean(err[m] ** 2))), 4),
                "share_of_squared_error": round(float(np.sum(err[m] ** 2)) / total, 3),
                "mean_error_towards_label_rad": round(
                    float(np.mean(err[m] * np.where(label[m] < 0, -1.0, 1.0))), 4
                ),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", type=input_dir("weight set"))
    ap.add_argument("--frames", type=COUNT, default=600, help="frames per set (default: 600)")
    ap.add_argument("--frame-seed", type=SEED, default=4, help="the frames' draw (default: 4)")
    ap.add_argument(
        "--route-seed", type=SEED, default=3, help="the recipe's --seed: its routes (default: 3)"
    )
    ap.add_argument("--threads", type=COUNT, default=1, help="torch threads (default: 1)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of lines")
    ns = ap.parse_args(argv)

    import torch

    from a3d.cli.model import DEFAULT_VAL_ROUTES, route_sets, sample_config
    from a3d.nav.artifacts import load_model
    from a3d.nav.preprocess import RESOLUTIONS_PX
    from train.nav.data import downscale
    from train.nav.dataset import sample_frames
    from train.nav.loop import predict

    torch.set_num_threads(ns.threads)
    train_routes, val_routes = route_sets(40, 40, DEFAULT_VAL_ROUTES, ns.route_seed)
    model = load_model(ns.weights).eval()
    out: dict[str, Any] = {"weights": str(ns.weights), "frames": ns.frames}
    for name, routes in (("training_routes", train_routes), ("validation_routes", val_routes)):
        frames = list(sample_frames(routes, ns.frames, ns.frame_seed, sample_config()))
        label = np.array([f.labels.steering_rad for f in frames])
        offset = np.abs([f.labels.lateral_offset_frac for f in frames])
        heading = np.abs([f.labels.heading_error_rad for f in frames])
        rows: dict[str, Any] = {}
        for r in sorted(RESOLUTIONS_PX, reverse=True):
            pred, _ = predict(model, np.stack([downscale(f.image, r) for f in frames]))
            rows[str(r)] = {
                "rmse_rad": round(float(np.sqrt(np.mean((pred - label) ** 2))), 4),
                "by_abs_label_rad": breakdown(pred, label, np.abs(label), ANGLE_BIN_EDGES_RAD),
                "by_abs_offset_half_widths": breakdown(pred, label, offset, OFFSET_EDGES),
                "by_abs_heading_error_rad": breakdown(pred, label, heading, HEADING_EDGES_RAD),
            }
        out[name] = rows
        if not ns.json:
            print(f"{name}: RMSE " + " / ".join(f"{rows[k]['rmse_rad']} ({k} px)" for k in rows))
            for key in ("by_abs_label_rad", "by_abs_offset_half_widths"):
                cells = ", ".join(
                    f"[{b['lo']:g}, {b['hi']:g}) {b['rmse_rad']:.3f}" for b in rows["448"][key]
                )
                print(f"  448 px RMSE {key}: {cells}")
    if ns.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
