"""Benchmark: one scheduler decision with the numpy runtime, against SB3/torch.

    .venv/bin/python bench/bench_policy.py [--policy a3d] [--calls 20000] [--rounds 5]

Target: <= 50 us per decision (issue 15; the paper measured 4.35-6.35 ms on a Jetson
Nano with SB3). A decision = encode the observation + MLP forward + argmax. Timed side by side in
each round: the numpy runtime on one observation (``MLPPolicy.act``), and SB3's
``model.predict(obs, deterministic=True)`` with a torch copy of the same network; and
the decision's two parts alone (encoding, the in-place forward) next to the forward as
the batch path computes it (``outputs``: a new array per layer).
Medians of per-round means are reported, with the load average.

The policy is the shipped one (``--policy``) if the package has it, else a random network
of the same shape (said so in the output): the cost does not depend on the weights.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import time

import numpy as np
import torch
from stable_baselines3 import A2C

from a3d.errors import ConfigError
from a3d.scheduler.mlp import MLPPolicy, load_shipped_policy
from a3d.scheduler.observation import OBS_DIM, SchedulerObservation, encode
from sim.traces import training_traces
from train.scheduler.env import SchedulerEnv
from train.scheduler.synthetic_table import make_synthetic_table


def _random_policy() -> MLPPolicy:
    rng = np.random.default_rng(0)
    dims = [OBS_DIM, 128, 128, 12]
    layers = [
        (rng.normal(size=(a, b)).astype(np.float32), rng.normal(size=b).astype(np.float32))
        for a, b in itertools.pairwise(dims)
    ]
    return MLPPolicy("random", layers, "tanh", "eie")


def _torch_copy(pol: MLPPolicy) -> torch.nn.Sequential:
    mods: list[torch.nn.Module] = []
    for i, (w, b) in enumerate(pol.layers):
        lin = torch.nn.Linear(w.shape[0], w.shape[1])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w.T.copy()))
            lin.bias.copy_(torch.from_numpy(b))
        mods.append(lin)
        if i < len(pol.layers) - 1:
            mods.append(torch.nn.Tanh() if pol.activation == "tanh" else torch.nn.ReLU())
    return torch.nn.Sequential(*mods).eval()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--policy", default="a3d")
    ap.add_argument("--calls", type=int, default=20_000)
    ap.add_argument("--rounds", type=int, default=5)
    ns = ap.parse_args()
    try:
        pol = load_shipped_policy(ns.policy)
        what = f"shipped {ns.policy!r}"
    except ConfigError:
        pol = _random_policy()
        what = "RANDOM network of the shipped shape (no shipped policy yet)"
    torch.set_num_threads(1)
    net = _torch_copy(pol)
    obs = SchedulerObservation(
        0.08, 0.03, 1.3, 2.0, 0.1, 0.2, (1.1, 0.9), 0.4, 2, 12, 11
    )  # a full v3 state: history, link age, the last window's outcome

    def numpy_call() -> None:
        pol.act(obs)

    def encode_call() -> None:
        encode(obs, pol.encoding)

    x_enc = encode(obs, pol.encoding)

    def forward_call() -> None:
        pol.act_index(x_enc)

    def allocating_call() -> None:
        # the forward as the batch path computes it (a new array per layer): what a
        # decision cost before act_index got its buffers
        int(np.argmax(pol.outputs(x_enc)))

    def torch_call() -> None:
        x = torch.as_tensor(encode(obs, pol.encoding)).unsqueeze(0)
        with torch.no_grad():
            int(net(x).argmax(dim=1)[0])

    # the SB3 path: predict() adds its own preprocessing on top of the forward pass
    env = SchedulerEnv(make_synthetic_table(0, 2, 130.0), training_traces(1))
    arch = {"net_arch": {"pi": [128, 128], "vf": [64, 64]}}
    model = A2C("MlpPolicy", env, policy_kwargs=arch, device="cpu")
    x0 = encode(obs, pol.encoding)

    def sb3_call() -> None:
        model.predict(x0, deterministic=True)

    cases = {
        "numpy MLPPolicy.act": numpy_call,
        "numpy: encode alone": encode_call,
        "numpy: forward alone": forward_call,
        "numpy: forward, alloc": allocating_call,
        "torch forward": torch_call,
        "SB3 model.predict": sb3_call,
    }
    load0 = os.getloadavg()
    per_call: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(ns.rounds):
        for name, fn in cases.items():
            n = ns.calls if name.startswith("numpy") else ns.calls // 10
            for _ in range(100):
                fn()
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            per_call[name].append((time.perf_counter() - t0) / n)
    load1 = os.getloadavg()
    print(f"policy: {what}; load average before {load0[0]:.2f}, after {load1[0]:.2f} (2 cores)")
    base = statistics.median(per_call["numpy MLPPolicy.act"])
    for name, v in per_call.items():
        med = statistics.median(v)
        print(f"  {name:<22} median {med * 1e6:>8.1f} us/decision  ({med / base:.1f}x numpy)")
    print(f"target <= 50 us: {'met' if base <= 5e-5 else 'NOT met'} ({base * 1e6:.1f} us)")


if __name__ == "__main__":
    main()
