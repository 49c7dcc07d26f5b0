"""The ``a3d`` command line: one entry point, one subcommand per job.

Each package contributes its subcommands through a ``register(subparsers)`` function
in its own ``cli`` module. They are looked up by name here, so the kernel has no
import-time dependency on ``onboard``, ``groundstation`` or ``hil``, and ``a3d --help``
stays fast: heavy imports (torch, MAVSDK) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from a3d import __version__
from a3d.errors import A3DError
from a3d.extras import install_hint
from a3d.options.types import A3DArgumentParser

# Modules with a ``register(subparsers)`` function, in the order their commands are listed.
COMMAND_MODULES: tuple[str, ...] = (
    "a3d.cli.review",
    "a3d.cli.onboard",
    "a3d.cli.edge",
    "a3d.cli.hil",
    "a3d.cli.model",
    "a3d.cli.scheduler",
    "a3d.cli.profile",
    "a3d.cli.study",
    "a3d.cli.params",
)

Handler = Callable[[argparse.Namespace], int]


@functools.cache
def build_parser() -> argparse.ArgumentParser:
    """The whole ``a3d`` parser (built once per process; parsing does not change it)."""
    parser = A3DArgumentParser(
        prog="a3d",
        description="A3D flight stack: edge-assisted autonomous drone navigation.",
    )
    parser.add_argument("--version", action="version", version=f"a3d {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more logging (-vv: debug, tracebacks)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version or a usage error (printed already)
        return exc.code if isinstance(exc.code, int) else 2
    level = logging.WARNING - 10 * min(ns.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    handler: Handler = ns.func
    try:
        return handler(ns)
    except A3DError as exc:
        return _fail(str(exc))
    except ValueError as exc:
        # A core's own check (e.g. a bound no option type covers): still the user's value.
        if ns.verbose >= 2:
            raise
        return _fail(f"invalid value: {exc}")
    except ModuleNotFoundError as exc:
        # A lean install (a drone's) without the extra this command needs.
        hint = install_hint(exc.name or "")
        if hint is None or ns.verbose >= 2:
            raise
        return _fail(f"{exc.name} is not installed; this command needs {hint}")
    except BrokenPipeError:
        # The reader went away (``a3d ... | head``): not an error of ours.
        sys.stderr.close()
        return 0
    except OSError as exc:
        if exc.filename is None or ns.verbose >= 2:
            raise
        return _fail(f"{exc.filename}: {exc.strerror}")
    except KeyboardInterrupt:
        print("a3d: interrupted", file=sys.stderr)
        return 130


def _fail(message: str) -> int:
    print(f"a3d: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
