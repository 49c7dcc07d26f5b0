"""The mock autopilot's parameter table and PX4's encoding of values on the wire.

MAVLink's PARAM_VALUE and PARAM_SET carry every value in one ``float`` field. PX4 puts an
INT32 there *byte-wise* (the four bytes of the integer reinterpreted as a float,
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``), not converted; ArduPilot converts.
Ground stations decide by the autopilot type, so the mock must do as PX4 does.

Like PX4, the table is indexed in name order: ``param_index`` is a parameter's position
in the sorted list, the same on every request.

Ranges: PX4's parameter reference documents a [min, max] for most parameters
(``firmware_params/px4_ranges.json``), but the firmware does not enforce it on PARAM_SET
(``mavlink_parameters.cpp`` checks the name and the type, then ``param_set`` stores any
value); QGroundControl refuses out-of-range values in its editor. So does this table
where a user configures it (a ``.params`` file, ``--param``), while a PARAM_SET over
MAVLink is stored as PX4 stores it, with a warning in the mock's log.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from a3d.errors import ConfigError
from firmware_params import (
    Param,
    ParamType,
    float32,
    load_params,
    out_of_range,
    parse_value,
    validate_name,
)

log = logging.getLogger(__name__)

FACTORY_TABLE = Path(__file__).with_name("px4_vision_factory.params")


def encode_value(value: int | float, ptype: ParamType) -> float:
    """The float to put in PARAM_VALUE.param_value for ``value`` (PX4's byte-wise rule)."""
    if ptype is ParamType.INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float32(float(value))


def decode_value(wire: float, ptype: ParamType) -> int | float:
    """The value a PARAM_SET/PARAM_VALUE float field carries for a parameter of ``ptype``."""
    if ptype is ParamType.INT32:
        return int(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float32(wire)


@dataclass(frozen=True)
class SetResult:
    ok: bool
    param: Param
    reason: str = ""
    warning: str = ""  # stored, but outside PX4's documented range


class ParamTable:
    """Named, typed parameters; ``set`` refuses a wrong type and non-finite floats."""

    def __init__(self, params: Iterable[Param]) -> None:
        self._params: dict[str, Param] = {}
        for p in params:
            self._params[p.name] = replace(p, comment="")
        self._order: list[str] = sorted(self._params)

    @classmethod
    def load(cls, *files: Path, overrides: Iterable[str] = ()) -> ParamTable:
        """The factory table, then each file in turn, then ``NAME=VALUE`` overrides.

        A file may set a parameter the factory table lacks (a real PX4 has ~1000), so a
        user's file is never rejected for naming one the mock does not model.
        """
        table = cls(load_params(FACTORY_TABLE))
        for f in files:
            for p in load_params(f):
                table._put(p)
        for text in overrides:
            name, sep, value = text.partition("=")
            name = name.strip()
            if not sep:
                raise ConfigError(f"--param {text!r}: expected NAME=VALUE")
            validate_name(name, f"--param {text!r}")
            existing = table.get(name)
            if existing is None:
                raise ConfigError(
                    f"--param {text!r}: no parameter {name}; give its type with a file instead"
                )
            v = parse_value(value.strip(), existing.type, f"--param {name}")
            why = out_of_range(name, v)
            if why is not None:
                raise ConfigError(f"--param {text!r}: {why}")
            table._put(replace(existing, value=v))
        return table

    def _put(self, p: Param) -> None:
        if p.name not in self._params:
            self._order.append(p.name)
            self._order.sort()
        self._params[p.name] = replace(p, comment="")

    def __len__(self) -> int:
        return len(self._order)

    def __iter__(self) -> Iterator[Param]:
        return (self._params[n] for n in self._order)

    def get(self, name: str) -> Param | None:
        return self._params.get(name)

    def index_of(self, name: str) -> int:
        return self._order.index(name)

    def by_index(self, index: int) -> Param | None:
        if 0 <= index < len(self._order):
            return self._params[self._order[index]]
        return None

    def value(self, name: str) -> int | float:
        """A parameter the mock needs; a missing one is a bug in the factory table."""
        p = self._params.get(name)
        if p is None:
            raise KeyError(f"the factory table has no {name}")
        return p.value

    def real(self, name: str) -> float:
        return float(self.value(name))

    def integer(self, name: str) -> int:
        return int(self.value(name))

    def set(self, name: str, value: int | float, ptype: ParamType | None = None) -> SetResult:
        """Set an existing parameter, as PX4 does: the type must match, floats finite; a
        value outside PX4's documented range is stored too (PX4 does not check it) and
        logged as a warning."""
        p = self._params.get(name)
        if p is None:
            raise KeyError(name)
        if ptype is not None and ptype is not p.type:
            return SetResult(False, p, f"{name} is {p.type.name}, not {ptype.name}")
        if p.type is ParamType.REAL32:
            v: int | float = float32(float(value))
            if not math.isfinite(v):
                return SetResult(False, p, f"{name}: {value} is not a finite number")
        else:
            v = int(value)
        new = replace(p, value=v)
        self._params[name] = new
        warning = out_of_range(name, v) or ""
        if warning:
            log.warning(
                "PARAM_SET stored %s; PX4 stores it too, QGroundControl refuses it", warning
            )
        return SetResult(True, new, warning=warning)
