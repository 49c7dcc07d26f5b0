"""Shipped route files (package data): ``campus.json``, ``coastline.json``.

Load them with :func:`sim.world.route_io.load_route`; the schema is ``docs/routes.md``.
"""
