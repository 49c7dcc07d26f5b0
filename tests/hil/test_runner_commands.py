"""The command lines ``a3d hil run`` starts its parts with are ones the ``a3d`` parser
takes as they are: every flag the current spelling, none of the deprecated old ones (a
user's scripts may still use those; the project itself does not)."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from a3d.cli import build_parser
from hil.scenario.runner import HilFlight
from sim.flight.spec import FlightSpec


class _Recorder:
    """A process group that records each part's command line instead of starting it,
    and keeps the secret pipes open until the lines are parsed."""

    def __init__(self, edge_ready: Path) -> None:
        self.edge_ready = edge_ready
        self.argv: dict[str, list[str]] = {}
        self.fds: list[int] = []

    def start(
        self, name: str, argv: Sequence[str], *, give_fds: Sequence[int] = (), **_: Any
    ) -> None:
        self.argv[name] = list(argv)
        self.fds += give_fds
        if name == "edge":  # as the edge server says where it listens once it is up
            self.edge_ready.write_text(
                json.dumps({"offload": "tcp://127.0.0.1:5555", "pub": "tcp://127.0.0.1:5556"})
            )


@pytest.mark.parametrize("insecure", [False, True])
def test_every_part_is_started_with_current_flags(
    insecure: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = FlightSpec(
        log=tmp_path / "flight.mcap",
        drones=2,
        insecure=insecure,
        policy="fixed",
        action="224/edge-q60",
        log_frames="jpeg",
    )
    flight = HilFlight(spec)
    group = _Recorder(flight.work / "edge-ready.json")
    flight.group = group  # type: ignore[assignment]
    try:
        keys, allow = flight._keys()
        edge, edge_pub = flight._start_edge(keys, allow)
        flight._plan_drones()
        map_path = flight.work / "map.json"
        map_path.write_text("{}")
        for d in flight.drones:
            flight._start_drone(d, edge, edge_pub, keys, 0, map_path)
        assert set(group.argv) == {
            "edge",
            *(
                f"d{i}-{part}"
                for i in range(2)
                for part in ("link", "autopilot", "camera", "onboard")
            ),
        }
        capsys.readouterr()
        old: list[str] = []
        for name, argv in group.argv.items():
            assert argv[1:3] == ["-m", "a3d.cli"], name
            build_parser().parse_args(argv[3:])
            old += [f"{name}: {line}" for line in capsys.readouterr().err.splitlines()]
        assert old == [], "\n".join(old)
    finally:
        for fd in group.fds:
            os.close(fd)
        for d in flight.drones:
            if d.subscriber is not None:
                d.subscriber.close()
        flight._zctx.term()
        shutil.rmtree(flight.work, ignore_errors=True)
