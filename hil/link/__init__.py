"""Drone-edge link emulation: a pure link model, a user-space shaping proxy, and Linux
network namespaces with ``tc netem`` replaying a bandwidth trace."""
