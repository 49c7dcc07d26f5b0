"""Where the team's shared data lies (the HSDPA traces): read in place, never copied.

Where the commands look (:mod:`sim.traces.locations`: ``$A3D_SHARED_DIR``, else
``../shared`` beside the checkout), else ``/work/shared`` (where a CI clone elsewhere
finds it).
"""

from __future__ import annotations

from pathlib import Path

from sim.traces.locations import shared_dir_candidates


def shared_dir() -> Path | None:
    for c in [*shared_dir_candidates(), Path("/work/shared")]:
        if c.is_dir():
            return c
    return None


def hsdpa_dir() -> Path | None:
    root = shared_dir()
    d = root / "data" / "hsdpa" if root else None
    return d if d is not None and d.is_dir() else None
