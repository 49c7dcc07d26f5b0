"""A3D shared kernel: message contracts, topics, QoN/EIE math, the navigation model.

Nothing here imports ``onboard``, ``groundstation`` or ``hil``.
"""

__version__ = "0.1.0"
