"""The research scripts (``experiments/scripts/*.py``) imported as modules, for their tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

SCRIPTS = Path(__file__).resolve().parents[1] / "experiments" / "scripts"


def load_script(name: str) -> ModuleType:
    """``experiments/scripts/<name>.py``, executed once per call as module ``name``."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # a dataclass in the script looks its module up there
    spec.loader.exec_module(mod)
    return mod
