"""The simulated world: routes (roads, obstacles), a camera renderer, labels, datasets.

Frame: PX4 local NED (x north, y east, z down); yaw 0 = north, clockwise positive;
lateral offsets and steering angles are positive to the right (DroNet convention).

* :mod:`sim.world.route_io` - route files (``load_route``), schema in ``docs/routes.md``
* :mod:`sim.world.route` - the route model and its geometry questions (project, check)
* :mod:`sim.world.generator` - seeded training routes (``generate_route``)
* :mod:`sim.world.renderer` - the pinhole camera renderer (``Renderer``)
* :mod:`sim.world.labels` - ground-truth steering and collision labels
* :mod:`train.nav.dataset` - labelled frames for the model; :mod:`train.nav.shards` -
  datasets on disk; :mod:`train.scheduler.recorded_flight` - a camera flying a route

Camera model and appearance: ``docs/world.md``.
"""

from sim.world.geometry import Pose2D, Projection
from sim.world.route import FlightEnd, Obstacle, Route, RouteCheck
from sim.world.route_io import load_route, parse_route, route_to_json, shipped_routes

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
