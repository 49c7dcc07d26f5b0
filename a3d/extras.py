"""Which optional install (``pip install 'a3d[EXTRA]'``) brings which module.

A drone installs only what flies (the onboard app, the edge server, the model's
runtimes). The desk stand-ins, the review, training and Ray sweeps come as extras; a
command that reaches for a module its install lacks ends with one line naming the extra
(``a3d.cli.main``), not a traceback.
"""

from __future__ import annotations

import importlib.util

EXTRA_OF_MODULE: dict[str, str] = {
    "pymavlink": "hil",
    "rerun": "review",
    "stable_baselines3": "train",
    "gymnasium": "train",
    "matplotlib": "train",
    "onnx": "train",
    "onnxscript": "train",
    "h5py": "train",
    "ray": "ray",
}


def install_hint(module: str) -> str | None:
    """How to install the top-level ``module``, if an extra brings it."""
    extra = EXTRA_OF_MODULE.get(module.split(".")[0])
    return None if extra is None else f"pip install 'a3d[{extra}]'"


def missing(module: str) -> str | None:
    """Why ``module`` cannot be imported here (with the install that brings it), or None."""
    if importlib.util.find_spec(module) is not None:
        return None
    return f"{module} is not installed ({install_hint(module) or f'pip install {module}'})"
