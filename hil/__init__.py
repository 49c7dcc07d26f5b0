"""Everything that stands in for the world on a desk: routes and renderer, the mock PX4,
vehicle dynamics, link emulation, the scenario runner and the numerical training env.

Imports ``a3d``; the scenario runner starts ``onboard`` and ``groundstation`` as
processes, and the virtual-time harness imports their pure cores.
"""
