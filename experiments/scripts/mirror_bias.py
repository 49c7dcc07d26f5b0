"""A weight set's own steering bias: the mean signed error on frames and on their mirror
images, half their sum (the road's left/right asymmetry cancels in it).

    .venv/bin/python experiments/scripts/mirror_bias.py --data DIR/val/*.npz \
        --weights a3d/nav/weights --weights models/my-road

Numbers in experiments/2026-12-25-teach-a-road.md.
"""

from __future__ import annotations

import argparse

import numpy as np

from a3d.options.types import input_dir, input_file


def main(argv: list[str] | None = None) -> int:
    from a3d.nav.engines import load_engine
    from train.nav.data import downscale, load_shards

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=input_file("shard"), nargs="+", required=True)
    ap.add_argument("--weights", type=input_dir("weight set"), action="append", required=True)
    ap.add_argument("--resolution", type=int, action="append", default=None)
    ns = ap.parse_args(argv)
    data = load_shards(ns.data)
    lab = data.steering_rad
    for w in ns.weights:
        eng = load_engine("onnx", 1, w)
        for r in ns.resolution or (448, 224):
            small = [downscale(im, r) for im in data.images]
            pred = np.array([eng.infer_resized(im).steering_rad for im in small])
            flip = np.array([eng.infer_resized(im[:, ::-1].copy()).steering_rad for im in small])
            err, err_m = float(np.mean(pred - lab)), float(np.mean(flip + lab))
            print(
                f"{w} {r} px: mean error {err:+.3f}, mirrored {err_m:+.3f}, "
                f"bias {(err + err_m) / 2:+.3f} rad ({len(lab)} frames)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
