"""A minimal pymavlink ground station: what any MAVLink GCS does with a PX4.

It waits for the autopilot's heartbeat, downloads every parameter, sends commands and
waits for their COMMAND_ACK, sets parameters, streams offboard setpoints and reports
flight-mode changes. The tests use it to check the mock from the outside, through a
client that is not MAVSDK; run it by hand to watch a mock (or a real vehicle)::

    python -m hil.autopilot.gcs udpin:127.0.0.1:14550      # params, then mode changes
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from a3d.options.settings import add_options, build, option
from a3d.options.types import A3DArgumentParser, Number
from firmware_params import ParamType
from hil.autopilot.mavlink import mav
from hil.autopilot.params import decode_value
from hil.autopilot.px4_modes import Mode, decode_custom_mode, mode_from_main_sub


@dataclass(frozen=True)
class ParamEntry:
    name: str
    value: int | float
    type: ParamType
    index: int
    count: int


def _param_name(raw: Any) -> str:
    s = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return s.split("\x00", 1)[0]


class PymavlinkGcs:
    def __init__(self, url: str, source_system: int = 255) -> None:
        from pymavlink import mavutil

        self.conn: Any = mavutil.mavlink_connection(
            url, source_system=source_system, dialect="common"
        )
        self.target_system = 0
        self.target_component = 1
        self.heartbeats: list[Any] = []
        self.statustexts: list[str] = []

    def close(self) -> None:
        self.conn.close()

    # --- receiving -------------------------------------------------------------------------

    def recv(self, types: str | list[str] | None = None, timeout_s: float = 1.0) -> Any:
        """The next message of ``types`` (None on timeout); heartbeats and status texts are
        recorded on the way, whatever is asked for."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if m is None:
                continue
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.heartbeats.append(m)
            elif m.get_type() == "STATUSTEXT":
                self.statustexts.append(_param_name(m.text))
            if types is None or m.get_type() in ([types] if isinstance(types, str) else types):
                return m

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Any:
        hb = self.recv("HEARTBEAT", timeout_s)
        if hb is None:
            raise TimeoutError(f"no heartbeat within {timeout_s:g} s")
        self.target_system = hb.get_srcSystem()
        self.target_component = hb.get_srcComponent()
        return hb

    def mode(self, timeout_s: float = 3.0) -> tuple[Mode | None, bool]:
        """(flight mode, armed) from the next heartbeat."""
        hb = self.recv("HEARTBEAT", timeout_s)
        if hb is None:
            raise TimeoutError("no heartbeat")
        return mode_of(hb), bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    def wait_mode(self, mode: Mode, timeout_s: float) -> float:
        """Monotonic time of the first heartbeat reporting ``mode``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            hb = self.recv("HEARTBEAT", deadline - time.monotonic())
            if hb is not None and mode_of(hb) is mode:
                return time.monotonic()
        raise TimeoutError(f"mode {mode.name} not reported within {timeout_s:g} s")

    # --- parameters ------------------------------------------------------------------------

    def params(self, timeout_s: float = 10.0) -> dict[str, ParamEntry]:
        """Every parameter: PARAM_REQUEST_LIST, then any missing index read one by one."""
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        got: dict[int, ParamEntry] = {}
        count = -1
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and (count < 0 or len(got) < count):
            m = self.recv("PARAM_VALUE", 0.5)
            if m is None:
                if count > 0:  # ask for what did not arrive
                    for i in range(count):
                        if i not in got:
                            self.conn.mav.param_request_read_send(
                                self.target_system, self.target_component, b"", i
                            )
                continue
            count = m.param_count
            e = _entry(m)
            got[e.index] = e
        if count < 0 or len(got) < count:
            raise TimeoutError(f"got {len(got)} of {count} parameters in {timeout_s:g} s")
        return {e.name: e for e in got.values()}

    def read_param(
        self, name: str | None = None, index: int = -1, timeout_s: float = 3.0
    ) -> ParamEntry | None:
        self.conn.mav.param_request_read_send(
            self.target_system, self.target_component, (name or "").encode(), index
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.recv("PARAM_VALUE", deadline - time.monotonic())
            if m is not None and (name is None or _param_name(m.param_id) == name):
                return _entry(m)
        return None

    def set_param(
        self, name: str, value: int | float, ptype: ParamType, timeout_s: float = 3.0
    ) -> ParamEntry | None:
        from hil.autopilot.params import encode_value

        self.conn.mav.param_set_send(
            self.target_system,
            self.target_component,
            name.encode(),
            encode_value(value, ptype),
            int(ptype),
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.recv("PARAM_VALUE", deadline - time.monotonic())
            if m is not None and _param_name(m.param_id) == name:
                return _entry(m)
        return None

    # --- commands and setpoints ------------------------------------------------------------

    def command(
        self, command: int, *params: float, confirmation: int = 0, timeout_s: float = 3.0
    ) -> int | None:
        """Send a COMMAND_LONG; the MAV_RESULT of its ACK, or None without one."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(
            self.target_system, self.target_component, command, confirmation, *p
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.recv("COMMAND_ACK", deadline - time.monotonic())
            if m is not None and m.command == command:
                return int(m.result)
        return None

    def set_mode(self, mode: Mode, timeout_s: float = 3.0) -> int | None:
        return self.command(
            mav.MAV_CMD_DO_SET_MODE,
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            mode.main,
            mode.sub,
            timeout_s=timeout_s,
        )

    def send_velocity_body(
        self, forward: float, right: float, down: float, yaw_rate: float
    ) -> None:
        mask = (
            0b0000_0101_1100_0111  # ignore position, acceleration and yaw; use velocity + yaw rate
        )
        self.conn.mav.set_position_target_local_ned_send(
            0,
            self.target_system,
            self.target_component,
            mav.MAV_FRAME_BODY_NED,
            mask,
            0,
            0,
            0,
            forward,
            right,
            down,
            0,
            0,
            0,
            0,
            yaw_rate,
        )


def _entry(m: Any) -> ParamEntry:
    ptype = ParamType(m.param_type)
    return ParamEntry(
        _param_name(m.param_id),
        decode_value(m.param_value, ptype),
        ptype,
        m.param_index,
        m.param_count,
    )


def mode_of(hb: Any) -> Mode | None:
    if not hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    return mode_from_main_sub(*decode_custom_mode(hb.custom_mode))


@dataclass(frozen=True, kw_only=True)
class GcsArgs:
    url: str = field(
        metadata=option("pymavlink connection, e.g. udpin:127.0.0.1:14550", positional=True)
    )
    watch_s: float = field(
        default=math.inf,
        metadata=option(
            "watch mode changes this long", type=Number(lo=0.0, unit="s", allow_inf=True)
        ),
    )


def main(argv: list[str] | None = None) -> int:
    ap = A3DArgumentParser(
        prog="python -m hil.autopilot.gcs",
        description="A minimal pymavlink GCS: parameters, then mode changes.",
    )
    add_options(ap, GcsArgs)
    ns: GcsArgs = build(GcsArgs, ap.parse_args(argv))
    gcs = PymavlinkGcs(ns.url)
    try:
        hb = gcs.wait_heartbeat()
        print(f"vehicle: system {gcs.target_system}, autopilot {hb.autopilot}, type {hb.type}")
        params = gcs.params()
        for name in sorted(params):
            e = params[name]
            print(f"  {name:16s} {e.value!s:>12} {e.type.name}")
        print(f"{len(params)} parameters")
        last = None
        deadline = time.monotonic() + ns.watch_s
        while time.monotonic() < deadline:
            hb = gcs.recv("HEARTBEAT", 2.0)
            if hb is None:
                continue
            now = (mode_of(hb), bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED))
            if now != last:
                print(
                    f"mode {now[0].name if now[0] else '?'} {'armed' if now[1] else 'disarmed'}",
                    flush=True,
                )
                last = now
    except KeyboardInterrupt:
        pass
    finally:
        gcs.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
