"""The neural adaptive scheduler's shared kernel (paper Sec. V).

The same code runs on board, in HIL and in the numerical training environment: the
12-action space, the observation and its encodings (with and without EIE), the latency
models built on device profiles, the baseline policies and the numpy runtime of the
trained ones.
"""

from a3d.scheduler.actions import (
    ACTIONS,
    JPEG_QUALITIES,
    LOCAL_448,
    N_ACTIONS,
    OFFLOAD_448_Q95,
    RESOLUTIONS_PX,
    Action,
    action_from_index,
    one_hot,
)
from a3d.scheduler.latency import LatencyModel
from a3d.scheduler.mlp import SHIPPED_POLICIES, MLPPolicy, load_shipped_policy
from a3d.scheduler.observation import OBS_DIM, SchedulerObservation, encode
from a3d.scheduler.policies import (
    POLICY_NAMES,
    DynamicPolicy,
    FixedPolicy,
    LocalPolicy,
    OffloadPolicy,
    Policy,
    make_policy,
)

__all__ = [
    "ACTIONS",
    "JPEG_QUALITIES",
    "LOCAL_448",
    "N_ACTIONS",
    "OBS_DIM",
    "OFFLOAD_448_Q95",
    "POLICY_NAMES",
    "RESOLUTIONS_PX",
    "SHIPPED_POLICIES",
    "Action",
    "DynamicPolicy",
    "FixedPolicy",
    "LatencyModel",
    "LocalPolicy",
    "MLPPolicy",
    "OffloadPolicy",
    "Policy",
    "SchedulerObservation",
    "action_from_index",
    "encode",
    "load_shipped_policy",
    "make_policy",
    "one_hot",
]
