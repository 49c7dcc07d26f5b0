"""A drone's serving container: one process that decodes offloaded frames and runs the model.

Started by the edge server (``python -m groundstation.worker``) inside the drone's cgroup;
it talks to the front end over a private ZeroMQ PAIR socket (``ipc://``) with typed
messages, one kind byte then protobuf frames:

* front end -> worker: ``C`` + ``EdgeWorkerConfig`` (threads, enforced share, padding
  cores), ``J`` + ``OffloadRequest`` + JPEG (a request already checked by the front end);
* worker -> front end: ``S`` + ``EdgeWorkerStatus`` (ready after a config, or why it
  cannot serve), ``R`` + ``OffloadReply`` (result or decode error, with its times).

The engine's thread count follows the share (ceil); a change of thread count reloads the
engine. With a device profile the inference is padded (by sleeping, which costs no CPU
quota) up to the profile's latency at the container's share. The process dies with the
server (``PR_SET_PDEATHSIG``) so no worker outlives a crashed front end.

A corrupt JPEG that still decodes (libjpeg fills the missing part with grey and prints
"Corrupt JPEG data: ..." on fd 2, its only channel) is answered ERROR_BAD_IMAGE: it is
not the frame the drone saw. Every one is counted through its reply; the log gets at
most one line per :data:`CORRUPT_LOG_INTERVAL_S` saying how many there were since.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import cv2

from a3d.device_profile import EdgeProfile, load_edge_profile
from a3d.engine_kinds import ENGINE_KINDS
from a3d.errors import A3DError
from a3d.msgs import OffloadReply, OffloadRequest
from a3d.msgs.edge_pb2 import EdgeWorkerConfig, EdgeWorkerStatus
from a3d.nav.edge_view import decode_gray_jpeg
from a3d.nav.engines import FastestEngine, NavEngine, load_engine
from a3d.options.settings import add_options, build, option
from a3d.options.types import COUNT, A3DArgumentParser
from a3d.wire import PROTOCOL_VERSION

log = logging.getLogger("groundstation.worker")

KIND_CONFIG = b"C"
KIND_JOB = b"J"
KIND_STATUS = b"S"
KIND_RESULT = b"R"
_PR_SET_PDEATHSIG = 1
CORRUPT_LOG_INTERVAL_S = 10.0

EngineLoader = Callable[[str, int], NavEngine]
T = TypeVar("T")


def resolved_kind(engine: NavEngine) -> str:
    """The concrete engine kind, so a reload need not time both engines again."""
    if isinstance(engine, FastestEngine):
        kinds = {e.kind for e in engine.choice.values()}
        return kinds.pop() if len(kinds) == 1 else "fastest"
    return engine.kind


class LogThrottle:
    """At most one log line per ``interval_s`` for a repeating event; pure (the time is
    an argument). ``admit`` answers how many events the admitted line stands for."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._last_s = -math.inf
        self._held = 0

    def admit(self, now_s: float) -> int | None:
        """None: stay quiet; else the number of events (this one included) to report."""
        self._held += 1
        if now_s - self._last_s < self.interval_s:
            return None
        n, self._held, self._last_s = self._held, 0, now_s
        return n


class DecoderMessages:
    """What a C decoder prints on fd 2 while it runs, caught for that one call.

    libjpeg reports a corrupt but decodable image only by printing to stderr; fd 2 is
    pointed at a pipe for the call and back at once, so nothing else is caught (a write
    by another thread in that window that does not look like the decoder's is passed on).
    """

    def __init__(self) -> None:
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)
        self._stderr = os.dup(2)

    def call(self, fn: Callable[[], T]) -> tuple[T, str]:
        sys.stderr.flush()
        os.dup2(self._write, 2)
        try:
            result = fn()
        finally:
            os.dup2(self._stderr, 2)
        chunks = []
        while True:
            try:
                chunk = os.read(self._read, 65536)
            except BlockingIOError:
                break
            if not chunk:
                break
            chunks.append(chunk)
        text = b"".join(chunks).decode(errors="replace")
        if text and "jpeg" not in text.lower():
            os.write(self._stderr, text.encode())  # not the decoder's: pass it on
            text = ""
        return result, " ".join(text.split())


class WorkerCore:
    """Decode + infer + pad, for one drone; the socket loop lives in ``serve``."""

    def __init__(
        self, engine_kind: str, profile: EdgeProfile | None, loader: EngineLoader = load_engine
    ) -> None:
        self.engine_kind = engine_kind
        self.profile = profile
        self._loader = loader
        self.engine: NavEngine | None = None
        self.threads = 0
        self.enforced_cores = math.nan
        self.profile_cores = math.nan
        self._decoder: DecoderMessages | None = None
        self._corrupt_log = LogThrottle(CORRUPT_LOG_INTERVAL_S)
        cv2.setNumThreads(1)

    def configure(self, cfg: EdgeWorkerConfig) -> EdgeWorkerStatus:
        threads = max(1, int(cfg.threads))
        if self.engine is None or threads != self.threads:
            if self.engine is not None:
                self.engine.close()
            self.engine = self._loader(self.engine_kind, threads)
            self.engine_kind = resolved_kind(self.engine)
            self.threads = threads
        self.enforced_cores = cfg.enforced_cores
        self.profile_cores = cfg.profile_cores
        return EdgeWorkerStatus(
            timestamp_ns=time.monotonic_ns(),
            pid=os.getpid(),
            engine=self.engine_kind,
            threads=self.threads,
            enforced_cores=self.enforced_cores,
        )

    def serve(self, header: OffloadRequest, jpeg: bytes) -> OffloadReply:
        reply = OffloadReply(
            protocol_version=PROTOCOL_VERSION,
            drone_id=header.drone_id,
            sequence=header.sequence,
            capture_time_ns=header.capture_time_ns,
            steering_rad=math.nan,
            collision_prob=math.nan,
            worker_threads=self.threads,
        )
        if self.engine is None:
            reply.error = OffloadReply.ERROR_INTERNAL
            reply.error_detail = "worker has no engine (no configuration received)"
            return reply
        cpu0 = time.process_time_ns()
        t0 = time.perf_counter_ns()
        if self._decoder is None:
            self._decoder = DecoderMessages()
        image, complaint = self._decoder.call(lambda: decode_gray_jpeg(jpeg))
        t1 = time.perf_counter_ns()
        reply.decode_time_ns = t1 - t0
        r = header.resolution_px
        if complaint:
            reply.inference_cpu_time_ns = time.process_time_ns() - cpu0
            reply.error = OffloadReply.ERROR_BAD_IMAGE
            reply.error_detail = f"corrupt JPEG: {complaint}"[:200]
            n = self._corrupt_log.admit(time.monotonic())
            if n is not None:
                log.warning(
                    "%d corrupt JPEG(s) from %s since the last such line (latest: %s)",
                    n,
                    header.drone_id,
                    complaint,
                )
            return reply
        if image is None or image.shape != (r, r):
            reply.inference_cpu_time_ns = time.process_time_ns() - cpu0
            reply.error = OffloadReply.ERROR_BAD_IMAGE
            got = "nothing" if image is None else f"{image.shape[1]}x{image.shape[0]} px"
            reply.error_detail = f"JPEG decoded to {got}, expected {r}x{r} px"
            return reply
        try:
            out = self.engine.infer(image, r)
        except A3DError as exc:
            reply.inference_cpu_time_ns = time.process_time_ns() - cpu0
            reply.error = OffloadReply.ERROR_BAD_IMAGE
            reply.error_detail = str(exc)
            return reply
        t2 = time.perf_counter_ns()
        reply.inference_cpu_time_ns = time.process_time_ns() - cpu0
        pad_ns = self._padding_ns(r, t2 - t1)
        t3 = t2  # no padding is 0 ns of it, not the scheduler's noise between two clock reads
        if pad_ns > 0:
            time.sleep(pad_ns / 1e9)
            t3 = time.perf_counter_ns()
        reply.padding_time_ns = t3 - t2
        reply.inference_time_ns = t3 - t1
        reply.steering_rad = out.steering_rad
        reply.collision_prob = out.collision_prob
        return reply

    def _padding_ns(self, resolution_px: int, measured_ns: int) -> int:
        if self.profile is None or not self.profile_cores > 0:
            return 0
        target_ns = round(self.profile.latency(resolution_px, self.profile_cores) * 1e9)
        return max(0, target_ns - measured_ns)


def _die_with_parent(parent_pid: int) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the parent-pid check in the loop still ends us
    if os.getppid() != parent_pid:
        sys.exit(0)


def serve(endpoint: str, core: WorkerCore, parent_pid: int) -> int:
    import zmq

    ctx = zmq.Context()
    sock = ctx.socket(zmq.PAIR)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)
    try:
        while True:
            if not sock.poll(1000):
                if os.getppid() != parent_pid:
                    return 0
                continue
            frames = sock.recv_multipart()
            kind = frames[0]
            if kind == KIND_CONFIG and len(frames) == 2:
                cfg = EdgeWorkerConfig()
                cfg.ParseFromString(frames[1])
                try:
                    status = core.configure(cfg)
                except A3DError as exc:
                    status = EdgeWorkerStatus(pid=os.getpid(), error=str(exc))
                    sock.send_multipart([KIND_STATUS, status.SerializeToString()])
                    return 3
                sock.send_multipart([KIND_STATUS, status.SerializeToString()])
            elif kind == KIND_JOB and len(frames) == 3:
                header = OffloadRequest()
                header.ParseFromString(frames[1])
                reply = core.serve(header, frames[2])
                sock.send_multipart([KIND_RESULT, reply.SerializeToString()])
            else:
                log.error("unexpected message from the front end: kind %r", kind[:1])
                return 4
    finally:
        sock.close(0)
        ctx.term()


@dataclass(frozen=True, kw_only=True)
class WorkerArgs:
    """The worker's command line, as the edge server's container starts it
    (:meth:`argv`; the values are the server's settings, declared there)."""

    endpoint: str = field(metadata=option("the front end's ipc:// PAIR endpoint"))
    drone_id: str = field(metadata=option("the drone this container serves"))
    engine: str = field(metadata=option("inference engine", choices=ENGINE_KINDS))
    edge_profile: str | None = field(
        default=None, metadata=option("edge device profile to pad inference to (name or .json)")
    )
    parent_pid: int = field(metadata=option("the front end's pid: die with it", type=COUNT))
    weights: str | None = field(
        default=None, metadata=option("weight-set folder (default: shipped)")
    )

    def argv(self) -> list[str]:
        out = [
            *("--endpoint", self.endpoint),
            *("--drone-id", self.drone_id),
            *("--engine", self.engine),
            *("--parent-pid", str(self.parent_pid)),
        ]
        if self.edge_profile:
            out += ["--edge-profile", self.edge_profile]
        if self.weights:
            out += ["--weights", self.weights]
        return out


def parse_worker_args(argv: list[str] | None = None) -> WorkerArgs:
    parser = A3DArgumentParser(
        prog="groundstation.worker", description="A drone's serving container (internal)."
    )
    add_options(parser, WorkerArgs)
    args: WorkerArgs = build(WorkerArgs, parser.parse_args(argv))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_worker_args(argv)
    logging.basicConfig(level=logging.WARNING, format=f"worker[{args.drone_id}] %(message)s")
    _die_with_parent(args.parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the front end decides when we stop
    try:
        profile = load_edge_profile(args.edge_profile) if args.edge_profile else None
    except A3DError as exc:
        log.error("%s", exc)
        return 2
    weights = args.weights

    def loader(kind: str, threads: int) -> NavEngine:
        return load_engine(kind, threads, weights_dir=weights)

    return serve(args.endpoint, WorkerCore(args.engine, profile, loader), args.parent_pid)


if __name__ == "__main__":
    sys.exit(main())
