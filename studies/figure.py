"""A study's paper-style figure (PNG). Needs matplotlib, which only this module imports.

matplotlib is not a dependency of the stack (``pip install matplotlib``, or the ``dev``
extra, brings it): without it a study still writes its rows, summary and report, and the
report says that the figure was left out and why.

* swept studies: flight distance (mean, 95% interval as error bars) and QoN against the
  swept value, one line per route and policy (Fig. 3 left, 4, 13a, 14d-f, 15b);
* the policies study: distance per policy and route as bars with the interval;
* multi-drone: also the CDFs of end-to-end latency and of the prediction error over all
  drones' decisions (Fig. 15e, f).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from studies.summary import CellSummary


def route_label(route: str) -> str:
    """A route's name on a figure: a route file by its stem, not its whole path."""
    return Path(route).stem if route.endswith(".json") else route


def _err(c: CellSummary) -> tuple[float, float]:
    if not (math.isfinite(c.distance_m_ci95_lo) and math.isfinite(c.distance_m_ci95_hi)):
        return 0.0, 0.0
    return c.distance_m_mean - c.distance_m_ci95_lo, c.distance_m_ci95_hi - c.distance_m_mean


def study_figure(
    study: str,
    cells: Sequence[CellSummary],
    path: Path,
    cdfs: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> Path:
    """Draw the study's figure into ``path``. ``cdfs``: per label, (latency ms, |error|)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = 2 + (2 if cdfs else 0)
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 3.4))
    ax_d, ax_q = axes[0], axes[1]
    lines: dict[tuple[str, str, str], list[CellSummary]] = {}
    for c in cells:
        lines.setdefault((c.route, c.policy, c.x_name.partition("@")[2]), []).append(c)
    multi_route = len({c.route for c in cells}) > 1
    multi_policy = len({c.policy for c in cells}) > 1
    if study == "policies":
        labels = [f"{route_label(r)}\n{p}" if multi_route else p for (r, p, _) in lines]
        flat = [cs[0] for cs in lines.values()]
        pos = np.arange(len(flat))
        errs = np.array([_err(c) for c in flat]).T
        ax_d.bar(pos, [c.distance_m_mean for c in flat], yerr=errs, capsize=3)
        ax_q.bar(pos, [c.qon_mean for c in flat])
        for ax in (ax_d, ax_q):
            ax.set_xticks(pos, labels, fontsize=7, rotation=30)
    else:
        x_label = cells[0].x_name.partition("@")[0] if cells else ""
        for (route, policy, fixed), cs in lines.items():
            cs = sorted(cs, key=lambda c: c.x if c.x is not None else math.nan)
            parts = (route_label(route) if multi_route or not multi_policy else "",
                     policy if multi_policy else "", fixed)  # fmt: skip
            label = " ".join(s for s in parts if s)
            xs = [c.x for c in cs]
            errs = np.array([_err(c) for c in cs]).T
            ax_d.errorbar(
                xs, [c.distance_m_mean for c in cs], yerr=errs, marker="o", capsize=3, label=label
            )
            ax_q.plot(xs, [c.qon_mean for c in cs], marker="o", label=label)
        for ax in (ax_d, ax_q):
            ax.set_xlabel(x_label)
            ax.legend(fontsize=7)
    ax_d.set_ylabel("flight distance (m), mean and 95% CI")
    ax_q.set_ylabel("QoN")
    if cdfs:
        for label, (lat, err) in cdfs.items():
            for ax, v in ((axes[2], lat), (axes[3], err)):
                if v.size:
                    s = np.sort(v)
                    ax.plot(s, np.arange(1, s.size + 1) / s.size, label=label)
        axes[2].set_xlabel("end-to-end latency (ms)")
        axes[3].set_xlabel("prediction error |steering - truth| (rad)")
        for ax in axes[2:]:
            ax.set_ylabel("CDF over all drones' decisions")
            ax.legend(fontsize=7)
    fig.suptitle(f"a3d study {study}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
