"""``a3d params check|apply``: the vehicle's parameters against a ``.params`` file.

Through MAVSDK's Param plugin, so the same code works against the mock and a real Pixhawk
(``serial:///dev/ttyACM0:921600``). ``check`` reads every parameter once (one
PARAM_REQUEST_LIST) and reports each line of the file the vehicle does not match: a
different value (REAL32 compared as float32, all a vehicle stores), a different type, or
a parameter the vehicle does not have. ``apply`` writes the differing ones, then checks
again, so it reports only what really stuck.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass

from firmware_params import Param, ParamType, format_value
from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle


@dataclass(frozen=True)
class Mismatch:
    param: Param
    actual: int | float | None  # None: the vehicle has no such parameter
    actual_type: ParamType | None

    def describe(self) -> str:
        p = self.param
        want = f"{format_value(p.value, p.type)} ({p.type.name})"
        if self.actual is None or self.actual_type is None:
            return f"{p.name}: missing on the vehicle (file: {want})"
        got = f"{format_value(self.actual, self.actual_type)} ({self.actual_type.name})"
        return f"{p.name}: vehicle {got}, file {want}"


def compare(
    expected: list[Param], ints: dict[str, int], floats: dict[str, float]
) -> list[Mismatch]:
    """Every parameter of ``expected`` the vehicle's values do not match, in file order."""
    out = []
    for p in expected:
        if p.name in ints:
            actual: int | float = ints[p.name]
            atype = ParamType.INT32
        elif p.name in floats:
            actual, atype = floats[p.name], ParamType.REAL32
        else:
            out.append(Mismatch(p, None, None))
            continue
        if atype is not p.type or not p.same_value(actual):
            out.append(Mismatch(p, actual, atype))
    return out


async def read_params(
    vehicle: MavsdkVehicle, timeout_s: float
) -> tuple[dict[str, int], dict[str, float]]:
    ints, floats = await asyncio.wait_for(vehicle.get_all_params(), timeout_s)
    if not ints and not floats:
        # MAVSDK answers an empty set when the download failed (it has no error for it).
        raise TimeoutError("the vehicle sent no parameters")
    return ints, floats


async def check(vehicle: MavsdkVehicle, expected: list[Param], timeout_s: float) -> list[Mismatch]:
    ints, floats = await read_params(vehicle, timeout_s)
    return compare(expected, ints, floats)


async def apply(
    vehicle: MavsdkVehicle, expected: list[Param], timeout_s: float
) -> tuple[list[Mismatch], list[Mismatch]]:
    """Write every differing parameter; returns (what was written, what still differs)."""
    ints, floats = await read_params(vehicle, timeout_s)
    todo = compare(expected, ints, floats)
    for m in todo:
        if m.actual is None:
            continue  # PX4 cannot create a parameter: reported as still differing below
        await asyncio.wait_for(
            vehicle.set_param(m.param.name, m.param.value, m.param.type is ParamType.INT32),
            timeout_s,
        )
    ints, floats = await read_params(vehicle, timeout_s)
    return todo, compare(expected, ints, floats)
