"""Where the team's shared data lies (the HSDPA traces): read in place, never copied.

``$A3D_SHARED_DIR`` if set, else ``../shared`` beside the checkout (the layout of a
developer's machine), else ``/work/shared`` (where a CI clone elsewhere finds it).
"""

from __future__ import annotations

import os
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    candidates = [os.environ.get("A3D_SHARED_DIR"), _REPO.parent / "shared", "/work/shared"]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None


def hsdpa_dir() -> Path | None:
    root = shared_dir()
    d = root / "data" / "hsdpa" if root else None
    return d if d is not None and d.is_dir() else None
