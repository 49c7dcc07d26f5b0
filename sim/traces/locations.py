"""Where the real HSDPA traces are found by default: read in place, never copied.

The traces are not part of the repository (they are the team's shared data), so every
command that mixes them in looks in the same places, in this order:
``$A3D_SHARED_DIR/data/hsdpa``, then ``shared/data/hsdpa`` beside the checkout (a
developer's layout: ``../shared`` next to the repository). ``--hsdpa DIR`` overrides it.
"""

from __future__ import annotations

import os
from pathlib import Path

SHARED_DIR_ENV = "A3D_SHARED_DIR"
HSDPA_SUBDIR = Path("data") / "hsdpa"
# The checkout this package sits in (``sim/traces/locations.py`` -> the repository).
_CHECKOUT = Path(__file__).resolve().parents[2]


def shared_dir_candidates() -> list[Path]:
    """The shared-data folders looked at, most specific first."""
    env = os.environ.get(SHARED_DIR_ENV)
    return [*([Path(env)] if env else []), _CHECKOUT.parent / "shared"]


def default_hsdpa_dir() -> Path | None:
    """The first HSDPA trace folder of :func:`shared_dir_candidates` that exists."""
    for root in shared_dir_candidates():
        if (root / HSDPA_SUBDIR).is_dir():
            return root / HSDPA_SUBDIR
    return None


def hsdpa_missing_message() -> str:
    """What to do when no traces were found (for an error naming the places looked)."""
    looked = ", ".join(str(p / HSDPA_SUBDIR) for p in shared_dir_candidates())
    return (
        f"no HSDPA traces found (looked in {looked}): give --hsdpa DIR or set "
        f"{SHARED_DIR_ENV} to the folder that holds data/hsdpa"
    )
