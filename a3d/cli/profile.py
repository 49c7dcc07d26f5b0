"""``a3d profile``: measure this machine's navigation-model latency as an onboard device
profile (:mod:`a3d.nav.onboard_profile`; the edge server's is ``a3d edge profile``).

Heavy imports (torch, ONNX Runtime) happen inside the handler, so ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.nav.onboard_profile import OnboardProfileSettings
from a3d.options.settings import add_options, build


def register(sub: argparse._SubParsersAction[Any]) -> None:
    pr = sub.add_parser(
        "profile",
        help="measure the navigation model's latency here, as an onboard device profile",
        description=(
            "Time the shipped navigation model at 448, 224 and 112 px on this machine and "
            "write an onboard device profile (the edge server's is `a3d edge profile`)."
        ),
    )
    add_options(pr, OnboardProfileSettings)
    pr.set_defaults(func=_profile)


def _profile(ns: argparse.Namespace) -> int:
    from a3d.nav.onboard_profile import measure_onboard_profile

    measure_onboard_profile(build(OnboardProfileSettings, ns))
    return 0
