"""The system's period: tau, the scheduler's window (paper Sec. V), which is also the
QoN window, the edge's allocation round and the bandwidth probe's spacing. One constant,
so the drone, the edge, the virtual flight and the training environment cannot drift.
"""

from __future__ import annotations

TAU_S = 5.0
