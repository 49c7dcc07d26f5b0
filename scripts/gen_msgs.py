"""Regenerate the Python code of the message schemas in ``a3d/msgs``.

Run from anywhere: ``python scripts/gen_msgs.py``. The output is committed so that
``pip install`` needs no protobuf compiler; ``tests/a3d/test_msgs_generated.py`` fails
when the committed code is not what this script produces.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MSGS = REPO / "a3d" / "msgs"


def generate(out_dir: Path) -> list[Path]:
    """Compile every ``a3d/msgs/*.proto`` into ``out_dir`` (mirroring ``a3d/msgs``)."""
    from grpc_tools import protoc  # dev dependency: only needed to regenerate

    protos = sorted(MSGS.glob("*.proto"))
    if not protos:
        raise SystemExit(f"no .proto files in {MSGS}")
    out_dir.mkdir(parents=True, exist_ok=True)
    args = [
        "protoc",
        f"-I{REPO}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        *(str(p.relative_to(REPO)) for p in protos),
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed (see the messages above)")
    gen = out_dir / "a3d" / "msgs"
    return sorted(gen.glob("*_pb2.py*"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO, help="output root (default: repo)")
    ns = parser.parse_args(argv)
    for path in generate(ns.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
