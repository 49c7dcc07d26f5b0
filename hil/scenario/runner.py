"""``a3d hil run``: a whole flight on a desk, every real part in its own process.

One edge server; per drone a shaped link, a mock autopilot at the drone's start on the
route, a simulated camera, and the onboard app (which flies through MAVSDK, offloads over
the link and writes the flight log). The runner watches each drone's true pose and ends
its flight at the route's end, on a deviation, or on the time limit: it sends the onboard
app SIGTERM, which lands the drone and closes its log. Then it stops everything (also
after Ctrl-C or any part crashing), computes the ground truth and QoN, writes the final
logs and returns the summary.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import logging
import math
import shutil
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zmq

from a3d.bus import Subscriber, wait_any
from a3d.clock import NS_PER_S
from a3d.curve_keys import KeyPair, new_keypair, secret_pipe, write_public_key
from a3d.errors import A3DError, ConfigError
from a3d.signals import interrupt_name
from a3d.topics import topic
from hil.link.netns_link import NetnsLink
from hil.scenario.drone_result import DroneRun, finish_drone
from hil.scenario.processes import Child, ProcessGroup, a3d_command, free_port, wait_until
from hil.scenario.work_dirs import new_work_dir, remove_dead_work_dirs
from sim.flight.monitor import FlightMonitor
from sim.flight.route_map import route_map_json
from sim.flight.spec import (
    ONBOARD_KILLED,
    START_SPACING_M,
    FlightSpec,
    FlightSummary,
    kill_target,
)
from sim.traces.spec import resolve_trace
from sim.traces.trace import BandwidthTrace
from sim.world.route import Route
from sim.world.route_io import load_route

log = logging.getLogger(__name__)
READY_TIMEOUT_S = 90.0
WATCH_TICK_S = 0.02  # the watch loop's longest wait between checks of the processes


@dataclass(frozen=True)
class _DroneNet:
    prefix: list[str]  # command prefix: run inside the drone's namespace, or nothing
    edge: str  # the edge as the drone dials it
    edge_pub: str
    pose_bind: str  # where the autopilot binds /sim/vehicle_pose
    pose_local: str  # where the drone's own processes read it
    pose_runner: str  # where the runner reads it


def _opts(**kw: object) -> list[str]:
    """``--key value`` arguments (underscores become dashes)."""
    out: list[str] = []
    for k, v in kw.items():
        out += [f"--{k.replace('_', '-')}", str(v)]
    return out


class HilFlight:
    def __init__(self, spec: FlightSpec, route: Route | None = None) -> None:
        self.spec = spec
        self.route = route if route is not None else load_route(spec.route)
        final = spec.log_path()
        spec.check_logs(final)  # before anything starts
        remove_dead_work_dirs()  # a SIGKILLed runner's
        self.work = new_work_dir()
        self.proc_dir = final.with_suffix("").with_name(final.stem + ".processes")
        self.group = ProcessGroup(self.proc_dir)
        self.final_log = final
        self.drones: list[DroneRun] = []
        self.edge: Child | None = None
        self.killed: dict[str, int] = {}  # parts killed on purpose (fault injection) -> when
        self.crash = ""  # a part that died by itself, and what it said
        self.netns: list[NetnsLink] = []
        self._replay_stops: list[Callable[[], None]] = []
        self._replay_threads: list[threading.Thread] = []
        self._zctx = zmq.Context()
        self._secrets: dict[str, KeyPair] = {}

    # -- set-up ------------------------------------------------------------------------
    def _keys(self) -> tuple[Path, Path]:
        """The flight's key pairs, made in memory: the public keys go to ``keys/`` and
        the edge's allowlist, each secret only to its process, through a pipe
        (:meth:`_secret_arg`), so a SIGKILLed runner leaves no secret on disk."""
        keys = self.work / "keys"
        allow = self.work / "allow"
        for name in ["edge", *(f"d{i}" for i in range(self.spec.drones))]:
            pair = new_keypair()
            self._secrets[name] = pair
            write_public_key(keys, name, pair.public)
            if name != "edge":
                write_public_key(allow, name, pair.public)
        return keys, allow

    def _secret_arg(self, name: str, fds: list[int]) -> str:
        """``/dev/fd/N`` of a new pipe holding ``name``'s secret; N joins ``fds``, the
        descriptors the process about to start inherits."""
        fd = secret_pipe(self._secrets[name])
        fds.append(fd)
        return f"/dev/fd/{fd}"

    def _start_edge(self, keys: Path, allow: Path) -> tuple[str, str]:
        s = self.spec
        ready = self.work / "edge-ready.json"
        # In namespaces the drones reach the edge over their veth pairs: listen on all.
        host = "0.0.0.0" if s.netem else "127.0.0.1"
        args = [
            "edge",
            "serve",
            *_opts(
                bind=f"tcp://{host}:*",
                pub_bind=f"tcp://{host}:*",
                allocator=s.allocator,
                edge_cores=s.edge_cores,
                edge_profile=s.edge_profile,
                ready_file=ready,
                **({"weights": s.weights} if s.weights else {}),
                stats_interval_s=30,
            ),
        ]
        fds: list[int] = []
        if s.insecure:
            args.append("--insecure")
        else:
            args += _opts(server_key=self._secret_arg("edge", fds), allow_keys=allow)
        self.edge = self.group.start("edge", a3d_command(*args), give_fds=fds)
        wait_until(ready.exists, READY_TIMEOUT_S, "the edge server to be ready", self.group)
        info = json.loads(ready.read_text())
        return info["offload"], info["pub"]

    def _plan_drones(self) -> None:
        s = self.spec
        self.final_log.parent.mkdir(parents=True, exist_ok=True)
        for i in range(s.drones):
            start = min(i * START_SPACING_M, max(0.0, self.route.length_m - 50.0))
            trace, offset = s.trace_for(i)
            name = f"d{i}"
            final = s.drone_log(self.final_log, i)
            self.drones.append(
                DroneRun(
                    index=i,
                    drone_id=name,
                    start_s_m=start,
                    trace=trace,
                    trace_offset_s=offset,
                    mavlink_port=free_port(),
                    pose_endpoint=f"tcp://127.0.0.1:{free_port()}",
                    frame_endpoint=f"tcp://127.0.0.1:{free_port()}",
                    link_port=free_port(),
                    # The onboard app writes its log where the user asked for it, so a flight
                    # whose runner dies (even SIGKILLed) leaves its log up to that moment
                    # there; the analysis later rewrites it in place, whole.
                    raw_log=final,
                    final_log=final,
                    monitor=FlightMonitor(self.route, start, s.time_limit(self.route.length_m)),
                )
            )

    def _drone_network(self, d: DroneRun, edge_ep: str, edge_pub: str, t0_ns: int) -> _DroneNet:
        """How this drone reaches the edge: a shaping proxy on loopback, or (``--netem``)
        its own network namespace, its uplink shaped by tc, the trace replayed onto it."""
        s = self.spec
        port = edge_ep.rsplit(":", 1)[1]
        pub_port = edge_pub.rsplit(":", 1)[1]
        if not s.netem:
            self.group.start(
                f"{d.drone_id}-link",
                a3d_command(
                    "hil",
                    "link",
                    *_opts(
                        listen=f"127.0.0.1:{d.link_port}",
                        upstream=f"127.0.0.1:{port}",
                        trace=d.trace,
                        trace_offset_s=d.trace_offset_s,
                        t0_ns=t0_ns,
                        delay_ms=s.delay_ms,
                        seed=s.seed + d.index,
                    ),
                ),
            )
            return _DroneNet(
                [],
                f"tcp://127.0.0.1:{d.link_port}",
                f"tcp://127.0.0.1:{pub_port}",
                d.pose_endpoint,
                d.pose_endpoint,
                d.pose_endpoint,
            )
        from hil.link.netns_link import NetnsLink

        trace = resolve_trace(d.trace).shifted(d.trace_offset_s)
        link = NetnsLink(index=d.index, delay_s=s.delay_ms / 1000, management=True)
        link.create(initial_rate_mbit_s=trace.rate_at(0.0))
        self.netns.append(link)
        self._replay_trace(link, trace, t0_ns)
        pose_port = d.pose_endpoint.rsplit(":", 1)[1]
        return _DroneNet(
            link.exec_prefix(),
            f"tcp://{link.host_ip}:{port}",
            f"tcp://{link.host_ip}:{pub_port}",
            f"tcp://0.0.0.0:{pose_port}",
            f"tcp://127.0.0.1:{pose_port}",
            f"tcp://{link.management_ip}:{pose_port}",
        )

    def _replay_trace(self, link: NetnsLink, trace: BandwidthTrace, t0_ns: int) -> None:
        from hil.link.netns_link import replay_trace

        def run() -> None:
            loop = asyncio.new_event_loop()
            task = loop.create_task(replay_trace(link, trace, t0_ns))

            def stop() -> None:
                loop.call_soon_threadsafe(task.cancel)

            self._replay_stops.append(stop)
            with contextlib.suppress(asyncio.CancelledError, A3DError):
                loop.run_until_complete(task)
            loop.close()

        t = threading.Thread(target=run, name=f"trace-{link.namespace}", daemon=True)
        t.start()
        self._replay_threads.append(t)

    def _start_drone(
        self, d: DroneRun, edge_ep: str, edge_pub: str, keys: Path, t0_ns: int, map_path: Path
    ) -> None:
        s, g = self.spec, self.group
        net = self._drone_network(d, edge_ep, edge_pub, t0_ns)
        start = self.route.pose_at(d.start_s_m)
        g.start(
            f"{d.drone_id}-autopilot",
            net.prefix
            + a3d_command(
                "hil",
                "autopilot",
                *_opts(
                    instance=d.index,
                    offboard_port=d.mavlink_port,
                    # any free local port: PX4 SITL's fixed 14580+N would collide with
                    # another flight on the same machine
                    offboard_local_port=0,
                    gcs_port=0,
                    control_endpoint="",
                    pose_endpoint=net.pose_bind,
                    start_north_m=f"{start.north_m:.3f}",
                    start_east_m=f"{start.east_m:.3f}",
                    start_yaw_deg=f"{math.degrees(start.heading_rad):.3f}",
                    seed=s.seed + d.index,
                ),
            ),
        )
        g.start(
            f"{d.drone_id}-camera",
            net.prefix
            + a3d_command(
                "hil",
                "camera",
                *_opts(
                    route=s.route,
                    pose_endpoint=net.pose_local,
                    frame_endpoint=d.frame_endpoint,
                    seed=s.seed,
                    appearance=s.appearance,
                    camera_id=f"{d.drone_id}-cam",
                ),
            ),
        )
        d.subscriber = Subscriber(self._zctx, net.pose_runner, topic("/sim/vehicle_pose"))
        args = [
            "onboard",
            "fly",
            *_opts(
                connect=f"udpin://0.0.0.0:{d.mavlink_port}",
                camera=f"topic:{d.frame_endpoint}",
                edge=net.edge,
                edge_pub=net.edge_pub,
                drone_id=d.drone_id,
                policy=s.policy,
                v_max=s.v_max_m_s,
                yaw_gain=s.yaw_gain_per_s,
                command_law=s.command_law,
                altitude=s.altitude_m,
                onboard_profile=s.device_profile,
                edge_profile=s.edge_profile,
                log=d.raw_log,
                record=f"/sim/vehicle_pose@{net.pose_local}",
                attach=map_path,
                max_flight_s=d.monitor.time_limit_s + 120.0,
                camera_timeout_s=s.camera_timeout_s,
            ),
            "--meta",
            f"route={s.route}",
            "--meta",
            f"trace={d.trace}",
            "--meta",
            f"seed={s.seed}",
            "--meta",
            f"link={'netns' if s.netem else 'proxy'}",
            *s.extra_onboard_args,
        ]
        if s.action:
            args += _opts(action=s.action)
        if s.weights:
            args += _opts(weights=s.weights)
        if s.log_frames:
            args += _opts(log_frames=s.log_frames)
        if s.overwrite:
            args.append("--overwrite")
        fds: list[int] = []
        if not s.insecure:
            args += _opts(
                edge_key=keys / "edge.key", drone_secret=self._secret_arg(d.drone_id, fds)
            )
        d.onboard = g.start(f"{d.drone_id}-onboard", net.prefix + a3d_command(*args), give_fds=fds)

    # -- the flight --------------------------------------------------------------------
    def _watch(self) -> None:
        """Follow every drone's true pose until all flights have ended."""
        by_name = {c.name: c for c in self.group.children}
        kills = []
        for part, after in sorted(self.spec.kills, key=lambda k: k[1]):
            drone, kind = kill_target(part, len(self.drones))
            name = kind if drone is None else f"d{drone}-{kind}"
            if name not in by_name:  # before take-off: nothing has flown yet
                raise ConfigError(
                    f"--kill {part}: no such part in this flight (have {sorted(by_name)})"
                )
            kills.append((name, after))
        while True:
            now = time.monotonic_ns()
            crash = self.group.crash_except(
                {d.onboard.name for d in self.drones if d.onboard} | set(self.killed)
            )
            if crash is not None and not self.crash:
                self.crash = crash
                if any(d.monitor.airborne for d in self.drones):  # landing takes a while
                    log.error("%s: landing", crash)  # (else the end says it, at once)
                for d in self.drones:
                    d.monitor.stop(crash, now)
            for d in self.drones:
                assert d.subscriber is not None and d.onboard is not None
                while (state := d.subscriber.recv(timeout_s=0)) is not None:
                    if d.monitor.on_pose(state, now):
                        log.warning("%s: %s", d.drone_id, d.monitor.reason)
                if d.monitor.on_time(now):  # also when no pose comes any more
                    log.warning("%s: %s", d.drone_id, d.monitor.reason)
                self._on_onboard_exit(d, now)
                if d.monitor.ended and not d.stop_sent_ns:
                    d.stop_sent_ns = now
                    self.group.signal(d.onboard)  # SIGTERM: it lands and closes its log
            first = self.drones[0].monitor
            while kills and first.airborne and now - first.airborne_ns >= kills[0][1] * NS_PER_S:
                name, after = kills.pop(0)
                log.warning("fault injection: killing %s %.0f s after take-off", name, after)
                self.killed[name] = time.monotonic_ns()
                self.group.kill(by_name[name])
            if all(d.onboard is not None and d.onboard.returncode is not None for d in self.drones):
                for d in self.drones:  # e.g. killed just now: its flight ends here
                    self._on_onboard_exit(d, time.monotonic_ns())
                return
            # the next pose wakes the loop at once; process exits and time limits are
            # checked at least every WATCH_TICK_S
            wait_any([d.subscriber for d in self.drones if d.subscriber is not None], WATCH_TICK_S)

    def _on_onboard_exit(self, d: DroneRun, now_ns: int) -> None:
        """A drone whose app has exited has ended its flight, and says why."""
        assert d.onboard is not None
        code = d.onboard.returncode
        if code is None or d.monitor.ended:
            return
        killed = d.onboard.name in self.killed
        d.monitor.stop(
            ONBOARD_KILLED if killed else f"the onboard app exited (code {code})", now_ns
        )

    def run(self) -> FlightSummary:
        """Fly, then end everything; the work folder goes however the flight ends."""
        try:
            return self._fly()
        finally:
            shutil.rmtree(self.work, ignore_errors=True)

    def _fly(self) -> FlightSummary:
        s = self.spec
        t_start = time.monotonic()
        try:
            keys, allow = self._keys()
            edge_ep, edge_pub = self._start_edge(keys, allow)
            self._plan_drones()
            map_path = self.work / "map.json"
            map_path.write_text(json.dumps(route_map_json(self.route)))
            t0 = time.monotonic_ns()
            for d in self.drones:
                self._start_drone(d, edge_ep, edge_pub, keys, t0, map_path)
            self._watch()
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (a3d.signals)
            for d in self.drones:
                d.monitor.stop(f"interrupted ({interrupt_name(exc)})", time.monotonic_ns())
            for d in self.drones:
                if d.onboard is not None:
                    self.group.stop(d.onboard, grace_s=60.0)  # let it land
        finally:
            codes = self.group.stop_all(grace_s=15.0)
            for stop in self._replay_stops:
                stop()
            for t in self._replay_threads:
                t.join(5.0)
            for link in self.netns:
                link.destroy()
            for d in self.drones:
                if d.subscriber is not None:
                    d.subscriber.close()
            self._zctx.term()
        log.info("processes ended: %s", codes)
        if self.crash and not all(d.flew for d in self.drones):
            # died before a drone had a log to analyse: the crash is the whole story
            raise A3DError(f"{self.crash}; the flight ended before it began")
        summaries = [
            finish_drone(d, self.route, self.spec, self.proc_dir, self.killed) for d in self.drones
        ]
        summary = FlightSummary.of(s, summaries)
        if self.crash:  # named once: each drone's own reason is that same crash
            reasons = summary.end_reason
            summary.end_reason = self.crash if self.crash in reasons else f"{self.crash}; {reasons}"
            summary.exit_code = 1
        summary.duration_s = (
            summary.duration_s if math.isfinite(summary.duration_s) else time.monotonic() - t_start
        )
        return summary


def check_flight(spec: FlightSpec) -> Route:
    """Everything the flight reads, checked before anything starts (a bad trace is one
    line now, not a dead link process after the edge and the autopilot are up): its
    route, its traces, its device profiles and where its logs go."""
    from a3d.device_profile import load_edge_profile, load_onboard_profile

    route = load_route(spec.route)
    for i in range(spec.drones):
        resolve_trace(spec.trace_for(i)[0])
    load_onboard_profile(spec.device_profile)
    load_edge_profile(spec.edge_profile)
    spec.check_logs(spec.log_path())
    if spec.netem and spec.clock != "virtual":
        from hil.link.netns_link import kernel_link_features

        why = kernel_link_features().unavailable
        if why is not None:
            raise ConfigError(f"--netem needs network namespaces and tc: {why}")
    return route


def run_flight(spec: FlightSpec, announce: Callable[[Path], None] | None = None) -> FlightSummary:
    """Fly ``spec`` in its clock; ``announce(log)`` once every input is checked, before
    the flight starts."""
    if spec.log is None:  # one name for the whole run (it carries the start time)
        spec = dataclasses.replace(spec, log=spec.log_path())
    route = check_flight(spec)
    if announce is not None:
        announce(spec.log_path())
    if spec.clock == "virtual":
        from sim.flight.virtual_flight import run_virtual_flight

        return run_virtual_flight(spec, route=route)
    return HilFlight(spec, route).run()
