"""``a3d edge serve|profile`` and ``a3d keys gen``: the ground station's commands.

Their options are the fields of :class:`~groundstation.config.EdgeServerConfig`,
:class:`~groundstation.config.ProfileSettings` (and ``ProfileOutput``) and
:class:`~a3d.curve_keys.KeyGenSettings`. Heavy imports (zmq, numpy, the model) happen
inside the handlers so ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

from a3d.curve_keys import KeyGenSettings
from a3d.options.settings import add_config_options, add_options, build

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
    add_options(gen, KeyGenSettings)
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
    from groundstation.config import ProfileOutput, ProfileSettings

    p = esub.add_parser(
        "profile",
        help="measure inference latency against cores",
        description="Measure the model's inference latency against allocated cores (0.5 to "
        "this machine's cores, 0.1 steps with cgroups) for 448/224/112 px through the real "
        "serving container, and write an edge device profile (the paper's Fig. 12 left).",
    )
    add_options(p, ProfileOutput, skip=("overwrite", "json"))
    add_options(p, ProfileSettings)
    add_options(p, ProfileOutput, skip=("out",))
    p.set_defaults(func=_profile)


def _serve(ns: argparse.Namespace) -> int:
    from groundstation.config import EdgeServerConfig
    from groundstation.serve import run_server

    logging.getLogger("groundstation").setLevel(logging.DEBUG if ns.verbose >= 2 else logging.INFO)
    return run_server(build(EdgeServerConfig, ns))


def _profile(ns: argparse.Namespace) -> int:
    from groundstation.config import ProfileOutput, ProfileSettings
    from groundstation.latency_profile import write_profile

    logging.getLogger("groundstation").setLevel(logging.INFO)
    write_profile(build(ProfileSettings, ns), build(ProfileOutput, ns))
    return 0


def _keys_gen(ns: argparse.Namespace) -> int:
    from a3d.curve_keys import generate_keys

    generate_keys(build(KeyGenSettings, ns))
    return 0
