"""MAVLink in, MAVLink out: commands, parameters, setpoints and streams of the mock.

:class:`Protocol` answers each decoded message as PX4 would and produces the periodic
streams; it knows nothing of sockets. Rules it keeps:

* every COMMAND_LONG/COMMAND_INT addressed to us gets a COMMAND_ACK on the link it came
  from; a command we do not know is UNSUPPORTED, one we know but cannot do now DENIED (or
  TEMPORARILY_REJECTED);
* a command repeated with bit-identical parameters within :data:`RETRY_WINDOW_S` of an
  ACCEPTED one is a retry (MAVSDK resends every 0.5 s, three times, while it has no ACK:
  the ACK may be what got lost): it gets the same answer and is not executed again. A
  refused command is evaluated afresh: nothing happened, so nothing can happen twice, and
  a client that has fixed the cause deserves a new answer;
* parameters: list, read by name or index, set with a PARAM_VALUE echo on every link;
  INT32 travels byte-wise in the float field, as PX4 does;
* anything malformed, unknown or addressed to someone else is counted and dropped.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from firmware_params import ParamType
from hil.autopilot.commands import CommandExecutor
from hil.autopilot.events import MavResult
from hil.autopilot.mavlink import MAVLinkMessage, mav
from hil.autopilot.navigator import Sticks
from hil.autopilot.params import decode_value, encode_value
from hil.autopilot.setpoints import SetpointRejected, decode_local_ned
from hil.autopilot.streams import LinkStreams, Reply
from hil.autopilot.telemetry import Telemetry
from hil.autopilot.vehicle import MockPx4

RETRY_WINDOW_S = 1.6  # MAVSDK: 3 retries at 0.5 s
MAV_TYPE_GCS = 6


@dataclass
class Counters:
    received: int = 0
    bad_data: int = 0
    not_for_us: int = 0
    unhandled: int = 0
    commands: int = 0
    command_retries: int = 0
    setpoints: int = 0
    setpoints_rejected: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


@dataclass
class _LastCommand:
    key: bytes
    t_s: float
    ack: MAVLinkMessage


def _name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


class Protocol:
    def __init__(
        self,
        px4: MockPx4,
        telemetry: Telemetry,
        links: dict[str, LinkStreams],
        *,
        sys_id: int,
        comp_id: int = 1,
    ) -> None:
        self.px4 = px4
        self.telemetry = telemetry
        self.links = links
        self.sys_id = sys_id
        self.comp_id = comp_id
        self.counters = Counters()
        self._last_cmd: dict[tuple[int, int, int], _LastCommand] = {}
        self.commands = CommandExecutor(px4, telemetry, links)
        self._last_mode = (
            None if px4.commander is None else (px4.commander.mode, px4.commander.armed)
        )

    # --- helpers ---------------------------------------------------------------------------

    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if target_system not in (0, self.sys_id):
            return False
        return target_component is None or target_component in (0, self.comp_id)

    def _param_value(self, index: int) -> MAVLinkMessage | None:
        p = self.px4.params.by_index(index)
        if p is None:
            return None
        return mav.MAVLink_param_value_message(
            param_id=p.name.encode(),
            param_value=encode_value(p.value, p.type),
            param_type=int(p.type),
            param_count=len(self.px4.params),
            param_index=index,
        )

    # --- input -----------------------------------------------------------------------------

    def handle(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        """The replies to one received message (the simulation is stepped to ``t_s`` first)."""
        c = self.counters
        c.received += 1
        mtype = msg.get_type()
        c.by_type[mtype] = c.by_type.get(mtype, 0) + 1
        if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN"):
            c.bad_data += 1
            return []
        self.px4.step(t_s)
        if self.px4.commander is None:
            return []  # rebooting: nobody listens
        handler = _HANDLERS.get(mtype)
        if handler is None:
            c.unhandled += 1
            return []
        return handler(self, msg, link, t_s)

    def _heartbeat(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if msg.type == MAV_TYPE_GCS and self.px4.commander is not None:
            self.px4.commander.gcs_heartbeat(t_s)
        return []

    def _setpoint_local(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.not_for_us += 1
            return []
        c = self.px4.commander
        assert c is not None
        s = c.state
        try:
            sp = decode_local_ned(
                received_s=t_s,
                frame=msg.coordinate_frame,
                type_mask=msg.type_mask,
                position=(msg.x, msg.y, msg.z),
                velocity=(msg.vx, msg.vy, msg.vz),
                yaw=msg.yaw,
                yaw_rate=msg.yaw_rate,
                vehicle_position_ned_m=s.position_ned_m,
                vehicle_yaw_rad=s.yaw_rad,
            )
        except SetpointRejected as exc:
            self.counters.setpoints_rejected += 1
            c.reject_setpoint(str(exc), t_s)
            return []
        self.counters.setpoints += 1
        c.offboard_setpoint(sp)
        return []

    def _setpoint_global(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.not_for_us += 1
            return []
        c = self.px4.commander
        assert c is not None
        frame = msg.coordinate_frame
        if frame not in (mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            c.reject_setpoint(f"global frame {frame} is not supported", t_s)
            self.counters.setpoints_rejected += 1
            return []
        alt = msg.alt
        if frame == mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
            alt += self.px4.origin.alt_m - c.home_ned_m[2]
        n, e, d = self.px4.origin.to_local(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt)
        try:
            sp = decode_local_ned(
                received_s=t_s,
                frame=mav.MAV_FRAME_LOCAL_NED,
                type_mask=msg.type_mask,
                position=(n, e, d),
                velocity=(msg.vx, msg.vy, msg.vz),
                yaw=msg.yaw,
                yaw_rate=msg.yaw_rate,
                vehicle_position_ned_m=c.state.position_ned_m,
                vehicle_yaw_rad=c.state.yaw_rad,
            )
        except SetpointRejected as exc:
            self.counters.setpoints_rejected += 1
            c.reject_setpoint(str(exc), t_s)
            return []
        self.counters.setpoints += 1
        c.offboard_setpoint(sp)
        return []

    def _attitude_target(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if self._for_us(msg.target_system, msg.target_component) and self.px4.commander:
            self.counters.setpoints_rejected += 1
            self.px4.commander.reject_setpoint(
                "attitude setpoints are not supported by the mock", t_s
            )
        return []

    def _manual_control(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if msg.target not in (0, self.sys_id) or self.px4.commander is None:
            return []
        vals = [msg.x, msg.y, msg.z, msg.r]
        if not all(math.isfinite(v) and -1000 <= v <= 1000 for v in vals):
            return []
        # MANUAL_CONTROL: x pitch (forward), y roll (right), z throttle 0..1000, r yaw.
        sticks = Sticks(msg.x / 1000.0, msg.y / 1000.0, (msg.z - 500.0) / 500.0, msg.r / 1000.0)
        self.px4.commander.manual_control(sticks, t_s)
        return []

    def _set_mode_msg(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        """SET_MODE (deprecated, still sent by some ground stations): as DO_SET_MODE."""
        if msg.target_system != self.sys_id or self.px4.commander is None:
            return []
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        out = self.px4.commander.set_mode(float(msg.base_mode), float(main), float(sub))
        ack = mav.MAVLink_command_ack_message(
            command=mav.MAV_CMD_DO_SET_MODE,
            result=int(out.result),
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
        )
        return [Reply(link, ack)]

    def _timesync(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if msg.tc1 != 0:
            return []
        now_ns = round(self.px4.boot_time_s() * 1e9)
        return [Reply(link, mav.MAVLink_timesync_message(tc1=now_ns, ts1=msg.ts1))]

    # --- parameters ----------------------------------------------------------------------------

    def _param_request_list(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        out = []
        for i in range(len(self.px4.params)):
            pv = self._param_value(i)
            if pv is not None:
                out.append(Reply(link, pv))
        return out

    def _param_request_read(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        params = self.px4.params
        index = msg.param_index
        if index < 0:
            name = _name(msg.param_id)
            if params.get(name) is None:
                return self._say_unknown_param(name)
            index = params.index_of(name)
        pv = self._param_value(index)
        return [Reply(link, pv)] if pv is not None else []

    def _say_unknown_param(self, name: str) -> list[Reply]:
        text = f"[pm] unknown param: {name}"[:50]
        return [Reply(None, mav.MAVLink_statustext_message(severity=4, text=text.encode()))]

    def _param_set(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        params = self.px4.params
        name = _name(msg.param_id)
        p = params.get(name)
        if p is None:
            return self._say_unknown_param(name)
        try:
            sent_type = ParamType(msg.param_type)
        except ValueError:
            sent_type = p.type
        value = decode_value(msg.param_value, sent_type)
        result = params.set(name, value)
        if not result.ok:
            text = f"[pm] {result.reason}"[:50]
            out = [Reply(None, mav.MAVLink_statustext_message(severity=4, text=text.encode()))]
        else:
            out = []
        # The echo (the stored value, whether or not it changed) goes out on every link.
        pv = self._param_value(params.index_of(name))
        assert pv is not None
        return [*out, Reply(None, pv)]

    # --- missions: none, but ground stations ask ----------------------------------------------

    def _mission_request_list(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        m = mav.MAVLink_mission_count_message(
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
            count=0,
            mission_type=getattr(msg, "mission_type", 0),
        )
        return [Reply(link, m)]

    def _mission_ack(self, msg: MAVLinkMessage, link: str, t_s: float, result: int) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        m = mav.MAVLink_mission_ack_message(
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
            type=result,
            mission_type=getattr(msg, "mission_type", 0),
        )
        return [Reply(link, m)]

    def _mission_count(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        return self._mission_ack(msg, link, t_s, mav.MAV_MISSION_UNSUPPORTED)

    def _mission_clear_all(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        return self._mission_ack(msg, link, t_s, mav.MAV_MISSION_ACCEPTED)

    # --- commands ------------------------------------------------------------------------------

    def _command(self, msg: MAVLinkMessage, link: str, t_s: float) -> list[Reply]:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.not_for_us += 1
            return []
        is_int = msg.get_type() == "COMMAND_INT"
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if is_int:
            extra = (msg.frame, msg.x, msg.y, msg.z)
            key = struct.pack("<HB4fiif", msg.command, msg.frame, *params, msg.x, msg.y, msg.z)
        else:
            extra = (0, msg.param5, msg.param6, msg.param7)
            key = struct.pack("<H7f", msg.command, *params, msg.param5, msg.param6, msg.param7)
        src = (msg.get_srcSystem(), msg.get_srcComponent(), msg.command)
        last = self._last_cmd.get(src)
        if (
            last is not None
            and last.key == key
            and last.ack.result == MavResult.ACCEPTED
            and t_s - last.t_s <= RETRY_WINDOW_S
        ):
            self.counters.command_retries += 1
            last.t_s = t_s
            return [Reply(link, last.ack)]
        self.counters.commands += 1
        extras: list[Reply] = []
        outcome = self.commands.execute(msg.command, params, extra, is_int, link, extras)
        ack = mav.MAVLink_command_ack_message(
            command=msg.command,
            result=int(outcome.result),
            progress=0,
            result_param2=0,
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
        )
        self._last_cmd[src] = _LastCommand(key, t_s, ack)
        return [Reply(link, ack), *extras]

    # --- output --------------------------------------------------------------------------------

    def tick(self, t_s: float) -> list[Reply]:
        """Due stream messages per link, status texts, and a HEARTBEAT at each mode change."""
        self.px4.step(t_s)
        c = self.px4.commander
        if c is None:
            return []
        out: list[Reply] = []
        for st in self.px4.drain_statustexts():
            text = st.text.encode("ascii", errors="replace")[:50]
            out.append(
                Reply(None, mav.MAVLink_statustext_message(severity=int(st.severity), text=text))
            )
        now = (c.mode, c.armed)
        changed = now != self._last_mode
        self._last_mode = now
        boot_s = self.px4.boot_time_s()
        for name, link in self.links.items():
            due = link.schedule.due(t_s)
            if changed and mav.MAVLINK_MSG_ID_HEARTBEAT not in due:
                # MAVSDK decides "still in offboard" from heartbeats: report a change at once.
                due.append(mav.MAVLINK_MSG_ID_HEARTBEAT)
            cache: dict[int, MAVLinkMessage | None] = {}
            for msg_id in due:
                if msg_id not in cache:
                    cache[msg_id] = self.telemetry.build(msg_id, c, boot_s)
                m = cache[msg_id]
                if m is not None:
                    out.append(Reply(name, m))
        return out


_HANDLERS: dict[str, Callable[[Protocol, MAVLinkMessage, str, float], list[Reply]]] = {
    "HEARTBEAT": Protocol._heartbeat,
    "SET_POSITION_TARGET_LOCAL_NED": Protocol._setpoint_local,
    "SET_POSITION_TARGET_GLOBAL_INT": Protocol._setpoint_global,
    "SET_ATTITUDE_TARGET": Protocol._attitude_target,
    "MANUAL_CONTROL": Protocol._manual_control,
    "TIMESYNC": Protocol._timesync,
    "SET_MODE": Protocol._set_mode_msg,
    "COMMAND_LONG": Protocol._command,
    "COMMAND_INT": Protocol._command,
    "PARAM_REQUEST_LIST": Protocol._param_request_list,
    "PARAM_REQUEST_READ": Protocol._param_request_read,
    "PARAM_SET": Protocol._param_set,
    "MISSION_REQUEST_LIST": Protocol._mission_request_list,
    "MISSION_COUNT": Protocol._mission_count,
    "MISSION_CLEAR_ALL": Protocol._mission_clear_all,
}
