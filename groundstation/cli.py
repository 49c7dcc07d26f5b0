"""``a3d edge serve|profile`` and ``a3d keys gen``: the ground station's commands.

Heavy imports (zmq, numpy, the model) happen inside the handlers so ``a3d --help`` stays
fast.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from a3d.timing import TAU_S
from groundstation.defaults import (
    ALLOCATOR_NAMES,
    DEFAULT_BIND,
    DEFAULT_LOWER_BOUND_CORES,
    DEFAULT_MAX_JPEG_BYTES,
    DEFAULT_PUB_BIND,
    DEFAULT_STEP_CORES,
    DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
    DEFAULT_UPPER_BOUND_CORES,
)

_SERVE_EPILOG = """\
security: by default both sockets are CURVE servers. Make keys with
  a3d keys gen edge --dir keys/          (keys/edge.key_secret stays on the edge)
  a3d keys gen drone1 --dir drone-keys/  (copy drone-keys/drone1.key to the edge's allowlist)
then: a3d edge serve --server-key keys/edge.key_secret --allow-keys allowlist/
A drone is known when its key is in --allow-keys and its header's drone_id is the name
the key is filed under; with --insecure, when it is in --allow-drone (any id if none).

bad input (malformed frames, unknown protocol_version, non-JPEG or truncated bytes,
images over 448 px or --max-jpeg-bytes, decompression bombs, unknown drones, floods)
gets an error reply or is dropped, and is counted: see the stats line every
--stats-interval-s, EdgeStats on the PUB socket (/edge/stats) and --stats-json.
"""


def register(sub: Any) -> None:
    edge = sub.add_parser(
        "edge",
        help="the ground-station edge server",
        description="The edge server that serves navigation inference to drones.",
    )
    esub = edge.add_subparsers(dest="edge_command", metavar="COMMAND", required=True)
    _register_serve(esub)
    _register_profile(esub)
    keys = sub.add_parser(
        "keys", help="CURVE key pairs", description="CURVE key pairs for the drone-edge link."
    )
    ksub = keys.add_subparsers(dest="keys_command", metavar="COMMAND", required=True)
    gen = ksub.add_parser(
        "gen",
        help="make key pairs",
        description="Write NAME.key (public: give it to the other side) and NAME.key_secret "
        "(keep it; mode 0600) for each NAME.",
    )
    gen.add_argument("names", nargs="+", metavar="NAME", help="key name = drone id, or 'edge'")
    gen.add_argument("--dir", type=Path, default=Path("keys"), help="output directory (keys/)")
    gen.add_argument("--force", action="store_true", help="replace existing key files")
    gen.set_defaults(func=_keys_gen)


def _register_serve(esub: Any) -> None:
    p = esub.add_parser(
        "serve",
        help="serve offloaded inference to drones",
        description="Serve navigation-model inference to drones over ZeroMQ: one serving "
        "container per drone with a kernel-enforced CPU share set by the resource allocator "
        "every tau (the paper's Algorithm 1 or a baseline), pushed to the drones (state sync).",
        epilog=_SERVE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    net = p.add_argument_group("network and security")
    net.add_argument("--bind", default=DEFAULT_BIND, help="offload ROUTER endpoint (%(default)s)")
    net.add_argument(
        "--pub-bind",
        default=DEFAULT_PUB_BIND,
        help="state-sync PUB endpoint: allocations and stats (%(default)s)",
    )
    net.add_argument("--server-key", type=Path, help="the edge's CURVE .key_secret file")
    net.add_argument(
        "--allow-keys", type=Path, help="directory of allowed drones' public .key files"
    )
    net.add_argument(
        "--insecure", action="store_true", help="plain TCP, no encryption or authentication"
    )
    net.add_argument(
        "--allow-drone",
        action="append",
        metavar="ID",
        help="with --insecure: a drone id to serve (repeatable; default: any id)",
    )
    net.add_argument(
        "--max-drones", type=int, default=32, help="drones served at once (%(default)s)"
    )
    al = p.add_argument_group("resource allocation")
    al.add_argument(
        "--allocator",
        choices=ALLOCATOR_NAMES,
        default="a3d",
        help="a3d = Algorithm 1; even; agnostic (told lambda, split evenly); nobounds "
        "(Eq. 5 only) (default %(default)s)",
    )
    al.add_argument(
        "--cores",
        type=float,
        help="lambda, the cores the allocator divides (default: this machine's); more than "
        "the machine has scales the kernel quotas down in proportion (use with "
        "--device-profile)",
    )
    al.add_argument(
        "--upper-bound", type=float, default=DEFAULT_UPPER_BOUND_CORES, help="h (%(default)s)"
    )
    al.add_argument(
        "--lower-bound", type=float, default=DEFAULT_LOWER_BOUND_CORES, help="l (%(default)s)"
    )
    al.add_argument(
        "--step",
        type=float,
        default=DEFAULT_STEP_CORES,
        help="share granularity in cores (%(default)s, as Docker --cpus)",
    )
    al.add_argument("--tau", type=float, default=TAU_S, help="seconds between rounds (%(default)s)")
    al.add_argument(
        "--regression",
        type=Path,
        help="R(b) JSON from scripts/fit_offload_regression.py (default: the shipped fit)",
    )
    al.add_argument(
        "--unknown-bandwidth",
        type=float,
        default=DEFAULT_UNKNOWN_BANDWIDTH_MBIT_S,
        help="Mbit/s assumed for a drone that reported none (%(default)s)",
    )
    co = p.add_argument_group("serving containers")
    co.add_argument(
        "--containers",
        choices=["auto", "cgroup", "threads"],
        default="auto",
        help="cgroup: kernel CPU quotas (error if impossible); threads: thread limits "
        "only; auto: cgroup, else threads with a warning (%(default)s)",
    )
    co.add_argument(
        "--engine",
        choices=["fastest", "onnx", "torchscript"],
        default="fastest",
        help="inference engine of the workers (%(default)s)",
    )
    co.add_argument(
        "--device-profile",
        help="edge profile (name or .json): pad each inference up to its latency at the "
        "container's share (a desk standing in for the paper's workstation)",
    )
    co.add_argument(
        "--idle-timeout",
        type=float,
        default=30.0,
        help="release a drone's container after this many silent seconds (%(default)s)",
    )
    co.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        help="seconds a worker may take to load the model (%(default)s)",
    )
    co.add_argument(
        "--job-timeout",
        type=float,
        default=10.0,
        help="a worker silent this long on one request is killed and restarted (%(default)s)",
    )
    rb = p.add_argument_group("robustness")
    rb.add_argument(
        "--max-jpeg-bytes",
        type=int,
        default=DEFAULT_MAX_JPEG_BYTES,
        help="larger JPEGs get ERROR_TOO_LARGE (%(default)s)",
    )
    rb.add_argument(
        "--max-rate",
        type=float,
        default=100.0,
        help="requests/s per drone: beyond it ERROR_OVERLOADED, beyond twice it dropped "
        "without reply; counted (%(default)s)",
    )
    rb.add_argument("--burst", type=int, default=20, help="rate-limit burst (%(default)s)")
    lc = p.add_argument_group("life cycle and observability")
    lc.add_argument(
        "--shutdown-timeout",
        type=float,
        default=2.0,
        help="on SIGINT/SIGTERM, seconds to finish in-flight requests (%(default)s)",
    )
    lc.add_argument(
        "--stats-interval",
        type=float,
        default=10.0,
        help="seconds between stats lines and EdgeStats messages (%(default)s)",
    )
    lc.add_argument("--stats-json", type=Path, help="keep the latest EdgeStats in this file")
    lc.add_argument(
        "--ready-file",
        type=Path,
        help="write {offload, pub, pid, ...} endpoints here once serving (for scripts)",
    )
    p.set_defaults(func=_serve)


def _register_profile(esub: Any) -> None:
    p = esub.add_parser(
        "profile",
        help="measure inference latency against cores",
        description="Measure the model's inference latency against allocated cores (0.5 to "
        "this machine's cores, 0.1 steps with cgroups) for 448/224/112 px through the real "
        "serving container, and write an edge device profile (the paper's Fig. 12 left).",
    )
    p.add_argument("--output", "-o", type=Path, required=True, help="profile .json to write")
    p.add_argument("--name", default="this_edge", help="profile name (%(default)s)")
    p.add_argument("--engine", choices=["fastest", "onnx", "torchscript"], default="fastest")
    p.add_argument("--cores-min", type=float, default=0.5, help="(%(default)s)")
    p.add_argument("--cores-max", type=float, help="(default: this machine's cores)")
    p.add_argument("--step", type=float, default=0.1, help="(%(default)s)")
    p.add_argument(
        "--seconds-per-point",
        type=float,
        default=1.0,
        help="back-to-back stream length per core count and resolution (%(default)s)",
    )
    p.add_argument("--containers", choices=["auto", "cgroup", "threads"], default="auto")
    p.set_defaults(func=_profile)


def _serve(ns: argparse.Namespace) -> int:
    from groundstation.allocator import AllocatorKind
    from groundstation.config import EdgeServerConfig
    from groundstation.protocol import Limits
    from groundstation.server import run_server

    logging.getLogger("groundstation").setLevel(logging.DEBUG if ns.verbose >= 2 else logging.INFO)
    cfg = EdgeServerConfig(
        bind=ns.bind,
        pub_bind=ns.pub_bind,
        insecure=ns.insecure,
        server_key=ns.server_key,
        allow_keys=ns.allow_keys,
        allowed_drones=frozenset(ns.allow_drone) if ns.allow_drone else None,
        max_drones=ns.max_drones,
        allocator=AllocatorKind(ns.allocator),
        total_cores=ns.cores,
        upper_bound=ns.upper_bound,
        lower_bound=ns.lower_bound,
        step_cores=ns.step,
        tau_s=ns.tau,
        regression=ns.regression,
        unknown_bandwidth_mbit_s=ns.unknown_bandwidth,
        containers=ns.containers,
        engine=ns.engine,
        device_profile=ns.device_profile,
        idle_timeout_s=ns.idle_timeout,
        start_timeout_s=ns.start_timeout,
        job_timeout_s=ns.job_timeout,
        limits=Limits(max_jpeg_bytes=ns.max_jpeg_bytes),
        max_rate_hz=ns.max_rate,
        burst=ns.burst,
        shutdown_timeout_s=ns.shutdown_timeout,
        stats_interval_s=ns.stats_interval,
        stats_json=ns.stats_json,
        ready_file=ns.ready_file,
    )
    return run_server(cfg)


def _profile(ns: argparse.Namespace) -> int:
    from a3d.device_profile import parse_profile, profile_to_json
    from groundstation.profiler import ProfileSettings, run_profile

    logging.getLogger("groundstation").setLevel(logging.INFO)
    prof = run_profile(
        ProfileSettings(
            name=ns.name,
            engine=ns.engine,
            cores_min=ns.cores_min,
            cores_max=ns.cores_max,
            step=ns.step,
            seconds_per_point=ns.seconds_per_point,
            containers=ns.containers,
        )
    )
    data = profile_to_json(prof)
    parse_profile(data, str(ns.output))  # what we write must load
    ns.output.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {ns.output}: {len(prof.cores)} core counts x {len(prof.latency_s)} resolutions")
    return 0


def _keys_gen(ns: argparse.Namespace) -> int:
    from a3d.curve_keys import generate_keypair

    for name in ns.names:
        files = generate_keypair(ns.dir, name, overwrite=ns.force)
        print(f"{files.public}  (public)\n{files.secret}  (secret, keep it here)")
    return 0
