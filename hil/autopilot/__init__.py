"""The mock PX4 autopilot: real MAVLink 2 on the outside, a pure simulation inside.

Pure core (time is an argument, no sockets): :mod:`.px4_modes`, :mod:`.params`,
:mod:`.setpoints`, :mod:`.navigator` (flight tasks), :mod:`.commander` and
:mod:`.failsafe` (the state machine), :mod:`.battery`, :mod:`.geo`, :mod:`.faults`,
:mod:`.vehicle` (:class:`~hil.autopilot.vehicle.MockPx4`, one autopilot across reboots),
:mod:`.telemetry`, :mod:`.streams`, :mod:`.protocol` and :mod:`.commands` (MAVLink in
and out), with the airframe in :mod:`sim.dynamics`. IO shells: :mod:`.links` (UDP, TCP,
pty), :mod:`.server` (the asyncio process), :mod:`.control` (the fault socket's client),
:mod:`.cli` (``a3d hil autopilot``, ``a3d hil fault``), :mod:`.process` (run one as a
child), :mod:`.gcs` (a pymavlink ground station). See ``docs/autopilot.md``.
"""
