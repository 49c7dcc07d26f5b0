"""Check the DroNet port against Keras itself: DroNet's graph rebuilt in Keras 3 (torch
backend) from the shipped ``model_struct.json``, layer for layer with the authors' layer
names, the shipped Keras 2 HDF5 weights loaded into it by name, and both networks run on
the same random and rendered frames.

Needs keras 3 (``pip install keras``; not a dependency of a3d: run once, recorded in
docs/model_card.md)::

    PYTHONPATH=. python experiments/scripts/check_dronet_port_keras.py --frames 20

Prints the largest absolute difference of each output over all frames, for the port
(``a3d.nav.dronet.DroNet``) and for the exported weight set's ONNX and TorchScript
engines; exits 1 when one is above ``--tol`` (1e-4).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from typing import Any

import numpy as np
import torch

os.environ.setdefault("KERAS_BACKEND", "torch")

LAYER_ARGS = {
    "Conv2D": ("filters", "kernel_size", "strides", "padding", "activation", "use_bias"),
    "MaxPooling2D": ("pool_size", "strides", "padding"),
    "BatchNormalization": ("axis", "momentum", "epsilon", "center", "scale"),
    "Activation": ("activation",),
    "Dense": ("units", "activation", "use_bias"),
    "Dropout": ("rate",),
    "Flatten": (),
    "Add": (),
}


def keras_dronet() -> Any:
    """DroNet's Keras graph from the shipped model_struct.json, weights loaded by name."""
    import keras

    from train.nav.dronet_import import shipped_dir, shipped_h5

    graph = json.loads(shipped_dir().joinpath("model_struct.json").read_text())["config"]
    tensors: dict[str, Any] = {}
    for layer in graph["layers"]:
        kind, name, cfg = layer["class_name"], layer["name"], layer["config"]
        if kind == "InputLayer":
            shape = cfg["batch_input_shape"][1:]
            tensors[name] = keras.Input(shape=tuple(shape), name=name)
            continue
        args = {k: cfg[k] for k in LAYER_ARGS[kind]}
        made = getattr(keras.layers, kind)(name=name, **args)
        ins = [tensors[n[0]] for n in layer["inbound_nodes"][0]]
        tensors[name] = made(ins if kind == "Add" else ins[0])
    model = keras.Model(
        inputs=[tensors[n] for n, _, _ in graph["input_layers"]],
        outputs=[tensors[n] for n, _, _ in graph["output_layers"]],
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model_weights.h5")
        with open(path, "wb") as f:
            f.write(shipped_h5().read_bytes())
        model.load_weights(path, by_name=True)
    return model


def inputs(frames: int, seed: int) -> np.ndarray:
    from a3d.nav.dronet import DRONET_RESOLUTION_PX
    from a3d.nav.preprocess import DRONET_CROP, resize_gray, to_unit_float
    from train.nav.dataset import sample_frames

    r = DRONET_RESOLUTION_PX
    rng = np.random.default_rng(seed)
    random = [rng.random((r, r), dtype=np.float32) for _ in range(frames)]
    rendered = [
        to_unit_float(resize_gray(f.image, r, DRONET_CROP))
        for f in sample_frames(["campus", "coastline"], frames, seed)
    ]
    return np.stack(random + rendered)


def worst(steer: np.ndarray, coll: np.ndarray, k_steer: np.ndarray, k_coll: np.ndarray) -> float:
    """The largest absolute difference, the steering compared in the project's sign."""
    return float(max(np.max(np.abs(steer + k_steer)), np.max(np.abs(coll - k_coll))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=20, help="random and rendered frames each")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tol", type=float, default=1e-4)
    args = ap.parse_args(argv)

    import keras

    from a3d.nav import load_engine
    from train.nav.dronet_import import import_dronet, load_dronet

    reference = keras_dronet()

    def keras_out(batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, c = reference(batch[..., None], training=False)
        return keras.ops.convert_to_numpy(s)[:, 0], keras.ops.convert_to_numpy(c)[:, 0]

    x = inputs(args.frames, args.seed)
    print(f"keras {keras.__version__}, backend {keras.backend.backend()}; {len(x)} frames")
    k_steer, k_coll = keras_out(x)
    print(
        f"keras outputs: steering {k_steer.min():+.3f}..{k_steer.max():+.3f}, "
        f"collision {k_coll.min():.3f}..{k_coll.max():.3f}"
    )
    port = load_dronet()[0]
    with torch.no_grad():
        steer, coll = (t.numpy()[:, 0] for t in port(torch.from_numpy(x[:, None])))
    diffs = {"port": worst(steer, coll, k_steer, k_coll)}
    # The engines take uint8 frames: Keras gets the same pixels.
    pixels = np.rint(x * 255).astype(np.uint8)
    k_steer, k_coll = keras_out(pixels.astype(np.float32) / np.float32(255))
    with tempfile.TemporaryDirectory() as tmp:
        out = import_dronet(None, os.path.join(tmp, "weights"))
        for kind in ("onnx", "torchscript"):
            with load_engine(kind, weights_dir=out) as engine:
                outs = [engine.infer_resized(im) for im in pixels]
            steer = np.array([o.steering_rad for o in outs])
            coll = np.array([o.collision_prob for o in outs])
            diffs[f"{kind} engine"] = worst(steer, coll, k_steer, k_coll)
    for name, d in diffs.items():
        print(f"{name} vs keras: max abs difference {d:.2e}")
    return 0 if max(diffs.values()) <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
