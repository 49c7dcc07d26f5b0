"""PX4 parameter files in QGroundControl's ``.params`` format, and the shipped ones.

A ``.params`` file is what QGroundControl saves and loads: one parameter a line,
tab-separated ``vehicle-id component-id name value type``, ``#`` starts a comment::

    # Vehicle-Id Component-Id Name Value Type
    1	1	MPC_XY_VEL_MAX	5	9

The type is a ``MAV_PARAM_TYPE``: 6 = INT32, 9 = REAL32 (PX4 uses only these two). The
vehicle id is the MAVLink system id of the vehicle the file is for: QGroundControl refuses
to load a file whose id differs from the connected vehicle's, so a file for another drone
of a fleet is the same parameters with another id (:func:`with_vehicle_id`); MAVSDK's
``a3d params`` ignores the column. Both the mock autopilot (``hil``) and the flight
computer (``onboard``) read these files, so the format lives here, beside the files; it
imports only the kernel's errors.
"""

from __future__ import annotations

import functools
import json
import math
import re
import struct
from dataclasses import dataclass, replace
from enum import IntEnum
from importlib import resources
from pathlib import Path

from a3d.errors import ConfigError

#: The A3D settings for a Holybro PX4 Vision kit (see the comment above each line).
PX4_VISION_A3D = "px4_vision_a3d.params"
#: PX4's documented [min, max] of the parameters the mock models, with their sources.
PX4_RANGES = "px4_ranges.json"

_HEADER = "# Vehicle-Id Component-Id Name Value Type"
_MAX_NAME_LEN = 16  # MAVLink param_id is char[16]
SYS_ID_PARAM = "MAV_SYS_ID"
MAX_SYS_ID = 250  # PX4's MAV_SYS_ID range is 1..250

# Parameters PX4 reads only at boot: ``reboot_required`` in their PX4 definitions. Serial
# port assignments (``*_CONFIG``/``*_CFG``, PX4's serial port configuration) and baud
# rates (``SER_*_BAUD``); the MAVLink instances' mode, rate, forwarding and link settings
# (src/modules/mavlink/module.yaml); the system and component ids; the airframe
# (SYS_AUTOSTART); the battery model (src/lib/battery/module.yaml).
_REBOOT_REQUIRED = re.compile(
    r"SYS_AUTOSTART|MAV_(SYS|COMP)_ID"
    r"|MAV_\d_(MODE|RATE|FORWARD|RADIO_CTL|FLOW_CTRL|UDP_PRT|REMOTE_PRT|HL_FREQ)"
    r"|SER_\w+_BAUD|\w+_(CONFIG|CFG)"
    r"|BAT\d_(N_CELLS|V_EMPTY|V_CHARGED|V_LOAD_DROP|R_INTERNAL|CAPACITY|SOURCE)"
)


class ParamType(IntEnum):
    """The ``MAV_PARAM_TYPE`` values PX4 uses."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True)
class Param:
    """One parameter: its value is an ``int`` for INT32 and a ``float`` for REAL32."""

    name: str
    value: int | float
    type: ParamType
    vehicle_id: int = 1
    component_id: int = 1
    comment: str = ""  # the ``#`` lines just above it in the file, without the ``#``

    def same_value(self, other: int | float) -> bool:
        """Whether ``other`` is this parameter's value as the vehicle stores it.

        REAL32 values compare after rounding both to float32, because that is all a
        vehicle keeps: ``0.1`` written and read back is ``0.10000000149011612``.
        """
        if self.type is ParamType.INT32:
            return isinstance(other, int) and int(self.value) == other
        a, b = float32(float(self.value)), float32(float(other))
        return a == b or (math.isnan(a) and math.isnan(b))


def needs_reboot(name: str) -> bool:
    """Whether PX4 applies a new value of ``name`` only after a reboot."""
    return _REBOOT_REQUIRED.fullmatch(name) is not None


def with_vehicle_id(params: list[Param], vehicle_id: int) -> list[Param]:
    """The same parameters for vehicle ``vehicle_id`` (the file's first column)."""
    check_sys_id(vehicle_id)
    return [replace(p, vehicle_id=vehicle_id) for p in params]


def check_sys_id(sys_id: int, what: str = "vehicle id") -> int:
    if not 1 <= sys_id <= MAX_SYS_ID:
        raise ConfigError(f"{what} {sys_id} must be within 1..{MAX_SYS_ID} (PX4's MAV_SYS_ID)")
    return sys_id


def sys_id_param(sys_id: int) -> Param:
    """``MAV_SYS_ID`` = ``sys_id``: a drone's identity in a fleet, set per drone."""
    check_sys_id(sys_id, "--sys-id")
    return Param(
        SYS_ID_PARAM,
        sys_id,
        ParamType.INT32,
        vehicle_id=sys_id,
        comment="The vehicle's MAVLink system id (per drone; reboot required).",
    )


def float32(x: float) -> float:
    """``x`` rounded to the nearest IEEE-754 single, as a Python float."""
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def validate_name(name: str, where: str = "") -> str:
    at = f"{where}: " if where else ""
    if not name or len(name) > _MAX_NAME_LEN:
        raise ConfigError(f"{at}parameter name {name!r} must have 1 to 16 characters")
    if not all(c.isalnum() or c == "_" for c in name):
        raise ConfigError(f"{at}parameter name {name!r} may hold only A-Z, 0-9 and _")
    return name


def parse_value(text: str, ptype: ParamType, where: str = "") -> int | float:
    """A value of type ``ptype`` from its text, with a clear error naming ``where``."""
    at = f"{where}: " if where else ""
    try:
        if ptype is ParamType.INT32:
            as_float = float(text)
            if not as_float.is_integer():
                raise ValueError
            value = int(as_float)
            if not -(2**31) <= value < 2**31:
                raise ConfigError(f"{at}INT32 value {text!r} is out of range")
            return value
        return float(text)
    except ValueError:
        raise ConfigError(f"{at}{text!r} is not a valid {ptype.name} value") from None


@dataclass(frozen=True)
class ParamRange:
    """A parameter's documented bounds in PX4's parameter reference (None: unbounded)."""

    min: float | None
    max: float | None
    source: str

    def contains(self, value: float) -> bool:
        return (self.min is None or value >= self.min) and (self.max is None or value <= self.max)

    def describe(self) -> str:
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        return f"[{lo}, {hi}]"


@functools.cache
def px4_ranges() -> dict[str, ParamRange]:
    """The shipped table of PX4's documented parameter ranges (``px4_ranges.json``)."""
    data = json.loads(resources.files(__name__).joinpath(PX4_RANGES).read_text("utf-8"))
    return {
        name: ParamRange(r.get("min"), r.get("max"), r["source"])
        for name, r in data["params"].items()
    }


def out_of_range(name: str, value: int | float) -> str | None:
    """Why ``value`` is outside PX4's documented range for ``name`` (None: it is not, or
    PX4 documents none)."""
    r = px4_ranges().get(name)
    if r is None or (math.isfinite(float(value)) and r.contains(float(value))):
        return None
    return f"{name} = {value:g} is outside PX4's range {r.describe()} ({r.source})"


def parse_params(text: str, source: str = "<params>") -> list[Param]:
    """Parse a ``.params`` file's text; errors name ``source`` and the line."""
    params: list[Param] = []
    seen: dict[str, int] = {}
    comment: list[str] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        where = f"{source}:{lineno}"
        if not line:
            comment = []
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            # Section rulers (``# --- Battery ---``) and the header are not a reason.
            if body and line != _HEADER and not body.startswith("---"):
                comment.append(body)
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) != 5:
            raise ConfigError(
                f"{where}: expected 5 tab-separated fields "
                f"(vehicle-id component-id name value type), got {len(fields)}: {raw!r}"
            )
        vid_s, cid_s, name, value_s, type_s = (f.strip() for f in fields)
        try:
            vid, cid, type_code = int(vid_s), int(cid_s), int(type_s)
        except ValueError:
            raise ConfigError(
                f"{where}: vehicle id, component id and type must be integers: {raw!r}"
            ) from None
        try:
            ptype = ParamType(type_code)
        except ValueError:
            raise ConfigError(
                f"{where}: type {type_code} of {name} is not one PX4 uses (6 = INT32, 9 = REAL32)"
            ) from None
        validate_name(name, where)
        if name in seen:
            raise ConfigError(f"{where}: {name} is already set on line {seen[name]}")
        seen[name] = lineno
        value = parse_value(value_s, ptype, where)
        why = out_of_range(name, value)
        if why is not None:
            raise ConfigError(f"{where}: {why}")
        params.append(Param(name, value, ptype, vid, cid, " ".join(comment)))
        comment = []
    return params


def load_params(path: str | Path) -> list[Param]:
    """Read a ``.params`` file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"parameter file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read parameter file {p}: {exc}") from None
    params = parse_params(text, str(p))
    if not params:
        # A check against nothing passes on nothing: an empty file is a mistake.
        raise ConfigError(f"parameter file {p} holds no parameters (only comments or blank)")
    return params


def format_value(value: int | float, ptype: ParamType) -> str:
    if ptype is ParamType.INT32:
        return str(int(value))
    # The shortest text that reads back as the same float32, as QGroundControl writes it.
    v = float32(float(value))
    for digits in range(1, 18):
        text = f"{v:.{digits}g}"
        if float32(float(text)) == v:
            return text
    return repr(v)


def format_params(params: list[Param], title: str = "") -> str:
    """The text of a ``.params`` file holding ``params`` (with their comments)."""
    lines = [f"# {title}" if title else "# Onboard parameters", "#", _HEADER]
    for p in params:
        if p.comment:
            lines.append("")
            lines.append(f"# {p.comment}")
        value = format_value(p.value, p.type)
        lines.append(f"{p.vehicle_id}\t{p.component_id}\t{p.name}\t{value}\t{int(p.type)}")
    return "\n".join(lines) + "\n"


def shipped_path(name: str = PX4_VISION_A3D) -> Path:
    """The path of a parameter file shipped in this package."""
    path = Path(str(resources.files(__name__).joinpath(name)))
    if not path.is_file():
        shipped = sorted(p.name for p in Path(str(resources.files(__name__))).glob("*.params"))
        raise ConfigError(f"no shipped parameter file {name!r}; shipped: {', '.join(shipped)}")
    return path
