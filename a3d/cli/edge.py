"""``a3d edge serve|profile`` and ``a3d keys gen``: the ground station's commands.

Heavy imports (zmq, numpy, the model) happen inside the handlers so ``a3d --help`` stays
fast.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from a3d.curve_keys import check_key_name
from a3d.options.settings import add_config_options, add_options, build
from a3d.options.types import add_aliased, output_file, output_path, parsed_by

if TYPE_CHECKING:
    from groundstation.config import EdgeServerConfig

_log = logging.getLogger("groundstation.server")

_SERVE_EPILOG = """\
security: by default both sockets are CURVE servers. Make keys with
  a3d keys gen edge --out keys/          (keys/edge.key_secret stays on the edge)
  a3d keys gen drone1 --out drone-keys/  (copy drone-keys/drone1.key to the edge's allowlist)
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
    gen.add_argument(
        "names",
        nargs="+",
        metavar="NAME",
        type=parsed_by(check_key_name, "key name"),
        help="key name = drone id, or 'edge'",
    )
    add_aliased(
        gen,
        "--out",
        ("--dir",),
        type=output_path("key folder", folder=True),
        default=Path("keys"),
        help="folder to write the keys into",
    )
    gen.add_argument("--force", action="store_true", help="replace existing key files")
    gen.set_defaults(func=_keys_gen)


def _register_serve(esub: Any) -> None:
    from groundstation.config import EdgeServerConfig

    p = esub.add_parser(
        "serve",
        help="serve offloaded inference to drones",
        description="Serve navigation-model inference to drones over ZeroMQ: one serving "
        "container per drone with a kernel-enforced CPU share set by the resource allocator "
        "every tau (the paper's Algorithm 1 or a baseline), pushed to the drones (state sync).",
        epilog=_SERVE_EPILOG,
    )
    add_options(p, EdgeServerConfig)
    add_config_options(p)
    p.set_defaults(func=_serve)


def _register_profile(esub: Any) -> None:
    from groundstation.config import ProfileSettings

    p = esub.add_parser(
        "profile",
        help="measure inference latency against cores",
        description="Measure the model's inference latency against allocated cores (0.5 to "
        "this machine's cores, 0.1 steps with cgroups) for 448/224/112 px through the real "
        "serving container, and write an edge device profile (the paper's Fig. 12 left).",
    )
    add_aliased(
        p,
        "--out",
        ("--output", "-o"),
        type=output_file("profile"),
        required=True,
        help="profile .json to write",
    )
    add_options(p, ProfileSettings)
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--json", action="store_true", help="print the written profile as JSON")
    p.set_defaults(func=_profile)


def _serve(ns: argparse.Namespace) -> int:
    from groundstation.config import EdgeServerConfig

    logging.getLogger("groundstation").setLevel(logging.DEBUG if ns.verbose >= 2 else logging.INFO)
    return run_server(build(EdgeServerConfig, ns))


def _profile(ns: argparse.Namespace) -> int:
    from a3d.device_profile import parse_profile, profile_to_json
    from a3d.safe_output import check_new_output, write_atomic
    from groundstation.config import ProfileSettings
    from groundstation.latency_profile import run_profile

    logging.getLogger("groundstation").setLevel(logging.INFO)
    check_new_output(ns.out, "profile", overwrite=ns.overwrite, flag="--out")  # before timing
    prof = run_profile(build(ProfileSettings, ns))
    data = profile_to_json(prof)
    parse_profile(data, str(ns.out))  # what we write must load
    write_atomic(ns.out, json.dumps(data, indent=2) + "\n", overwrite=ns.overwrite)
    if ns.json:
        print(json.dumps({"out": str(ns.out), "profile": data}, indent=2))
    else:
        print(f"wrote {ns.out}: {len(prof.cores)} core counts x {len(prof.latency_s)} resolutions")
    return 0


def _keys_gen(ns: argparse.Namespace) -> int:
    from a3d.curve_keys import check_new_keypair, generate_keypair
    from a3d.errors import ConfigError

    twice = sorted({n for n in ns.names if ns.names.count(n) > 1})
    if twice:  # the second pair would replace the first one just written
        raise ConfigError(f"key name {twice[0]!r} given twice: one pair per name")
    for name in ns.names:  # all checked before any is written: nothing half done
        check_new_keypair(ns.out, name, overwrite=ns.force)
    for name in ns.names:
        files = generate_keypair(ns.out, name, overwrite=ns.force)
        print(f"{files.public}  (public)\n{files.secret}  (secret, keep it here)")
    return 0


async def serve(config: EdgeServerConfig) -> None:
    """Start, serve until SIGINT/SIGTERM, shut down in order (every cgroup freed)."""
    import signal

    from groundstation.server import EdgeServer

    server = EdgeServer(config)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()

    def on_signal(sig: signal.Signals) -> None:
        if stop.is_set():
            _log.warning("%s again: already stopping", sig.name)
            return
        _log.info("%s: shutting down", sig.name)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal, sig)
    try:
        await server.start()
        await server.serve_until(stop)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await server.stop()


def run_server(config: EdgeServerConfig) -> int:
    asyncio.run(serve(config))
    return 0
