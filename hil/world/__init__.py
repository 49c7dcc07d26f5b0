"""The simulated world: routes (roads, obstacles), a camera renderer, labels, datasets.

Frame: PX4 local NED (x north, y east, z down); yaw 0 = north, clockwise positive;
lateral offsets and steering angles are positive to the right (DroNet convention).

* :mod:`hil.world.route_io` - route files (``load_route``), schema in ``docs/routes.md``
* :mod:`hil.world.route` - the route model and its geometry questions (project, check)
* :mod:`hil.world.generator` - seeded training routes (``generate_route``)
* :mod:`hil.world.renderer` - the pinhole camera renderer (``Renderer``)
* :mod:`hil.world.labels` - ground-truth steering and collision labels
* :mod:`hil.world.dataset` - labelled frames for the model; :mod:`hil.world.shards` -
  datasets on disk; :mod:`hil.world.recorded_flight` - a camera flying a route

Camera model and appearance: ``docs/world.md``.
"""

from hil.world.geometry import Pose2D, Projection
from hil.world.route import FlightEnd, Obstacle, Route, RouteCheck
from hil.world.route_io import load_route, parse_route, route_to_json, shipped_routes

__all__ = [
    "FlightEnd",
    "Obstacle",
    "Pose2D",
    "Projection",
    "Route",
    "RouteCheck",
    "load_route",
    "parse_route",
    "route_to_json",
    "shipped_routes",
]
