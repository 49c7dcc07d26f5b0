"""The crops a navigation model's input can take, importable without numpy or OpenCV.

``a3d.nav.preprocess`` implements them and a weight set's manifest names one; the
command line offers them as choices without importing the preprocessing (``a3d --help``
stays fast).
"""

from __future__ import annotations

CENTRE_SQUARE = "centre-square"  # the project's models: the largest centred square
DRONET_CROP = "dronet"  # the original DroNet: 320 x 240, then the bottom-centre 200 x 200
CROPS: tuple[str, ...] = (CENTRE_SQUARE, DRONET_CROP)
