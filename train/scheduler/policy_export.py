"""Turn a trained SB3 model into the numpy policy file the drone runs.

A2C (``MlpPolicy``): the actor path only - ``mlp_extractor.policy_net`` (Linear/Tanh
pairs) then ``action_net``; the critic is not needed to act. DQN: ``q_net.q_net``
(Linear/ReLU pairs, then the Q head). SB3's deterministic action is the argmax of
either, which is what :class:`a3d.scheduler.mlp.MLPPolicy` computes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from a3d.errors import A3DError
from a3d.scheduler.mlp import Activation, Layer, MLPPolicy
from a3d.scheduler.observation import Encoding


def _layers(modules: list[nn.Module]) -> tuple[list[Layer], Activation]:
    layers: list[Layer] = []
    acts: set[str] = set()
    for m in modules:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().cpu().numpy().astype(np.float32).T.copy()
            b = m.bias.detach().cpu().numpy().astype(np.float32).copy()
            layers.append((w, b))
        elif isinstance(m, nn.Tanh):
            acts.add("tanh")
        elif isinstance(m, nn.ReLU):
            acts.add("relu")
        elif isinstance(m, nn.Flatten | nn.Identity):
            continue
        else:
            raise A3DError(f"cannot export a {type(m).__name__} layer to the numpy runtime")
    if len(acts) > 1:
        raise A3DError(f"mixed activations {sorted(acts)}: the numpy runtime has one")
    act: Activation = "relu" if acts == {"relu"} else "tanh"
    return layers, act


def _flat(module: nn.Module) -> list[nn.Module]:
    if isinstance(module, nn.Sequential):
        return [m for sub in module for m in _flat(sub)]
    return [module]


def export_policy(
    model: Any, name: str, encoding: Encoding, meta: Mapping[str, Any] | None = None
) -> MLPPolicy:
    """The numpy policy of an SB3 ``A2C`` or ``DQN`` model with an ``MlpPolicy``."""
    policy = model.policy
    with torch.no_grad():
        if hasattr(policy, "q_net"):
            modules = _flat(policy.q_net.q_net)
        elif hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):
            modules = [*_flat(policy.mlp_extractor.policy_net), policy.action_net]
        else:
            raise A3DError(f"cannot export a {type(policy).__name__}: not an A2C/DQN MlpPolicy")
        layers, act = _layers(modules)
    return MLPPolicy(name, layers, act, encoding, meta)
