"""The route drawn top-down for ``a3d review``: the ``map.json`` every flight log carries
(real-time and virtual flights alike)."""

from __future__ import annotations

import math

from sim.world.route import Route


def route_map_json(route: Route) -> dict[str, object]:
    """The route drawn top-down for ``a3d review`` (the log's ``map.json``)."""
    import numpy as np

    cl = route.centreline
    s = np.linspace(0.0, route.length_m, max(2, int(route.length_m / 1.0)))
    poses = [cl.pose_at(float(x)) for x in s]
    hw = route.half_width_m
    centre = [[p.north_m, p.east_m] for p in poses]

    def edge(side: float) -> list[list[float]]:
        return [
            [
                p.north_m - side * hw * math.sin(p.heading_rad),
                p.east_m + side * hw * math.cos(p.heading_rad),
            ]
            for p in poses
        ]

    polys = []
    for i, o in enumerate(route.obstacles):
        r = max(o.radius_m, o.width_m / 2, o.length_m / 2, 0.2)
        ang = np.linspace(0, 2 * math.pi, 12, endpoint=False)
        polys.append(
            {
                "name": f"{o.kind}-{i}",
                "color": [220, 80, 60],
                "height_m": o.height_m,
                "points_ne_m": [
                    [o.north_m + r * math.cos(a), o.east_m + r * math.sin(a)] for a in ang
                ],
            }
        )
    return {
        "frame": "local_ned",
        "route": route.name,
        "lines": [
            {"name": "centreline", "points_ne_m": centre, "color": [200, 200, 80]},
            {"name": "left_edge", "points_ne_m": edge(-1), "color": [150, 150, 150]},
            {"name": "right_edge", "points_ne_m": edge(1), "color": [150, 150, 150]},
        ],
        "polygons": polys,
    }
