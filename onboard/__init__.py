"""The drone: camera sources, scheduler runtime, executor, flight controller, the app.

Imports ``a3d`` only; never ``hil`` (a simulated camera reaches the drone through a topic,
as a real one would) and never ``groundstation``.
"""
