"""A drone installs only what flies: the bare package runs the onboard app, the edge
server and the model, and a command that needs an extra says which, in one line.

The extras' modules are hidden from a child interpreter (an import of any of them fails
as on an install without them), which is what `pip install .` on an UP Core gives.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from a3d.extras import EXTRA_OF_MODULE

_HIDE = f"""
import importlib.abc, sys
HIDDEN = {sorted({*EXTRA_OF_MODULE, "keras"})!r}
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, Hide())
"""


def _lean(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", _HIDE + code], capture_output=True, text=True, timeout=120
    )


def test_what_flies_imports_without_the_extras() -> None:
    res = _lean(
        "import onboard.io.app, onboard.io.flight.controller, groundstation.server\n"
        "from a3d.nav.engines import load_engine\n"
        "load_engine('onnx').close()\n"
    )
    assert res.returncode == 0, res.stderr


DRONE_COMMANDS = [
    ["--help"],
    ["onboard", "fly", "--help"],
    ["edge", "serve", "--help"],
    ["model", "info"],
]


@pytest.mark.parametrize("argv", DRONE_COMMANDS)
def test_the_drone_commands_work_without_the_extras(argv: list[str]) -> None:
    res = _lean(f"from a3d.cli import main\nraise SystemExit(main({argv!r}))")
    assert res.returncode == 0, res.stderr


def test_a_command_without_its_extra_names_the_install() -> None:
    res = _lean(
        "from a3d.cli import main\n"
        "raise SystemExit(main(['scheduler', 'train', '--timesteps', '10', '--out', '/tmp/x']))"
    )
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'a3d[train]'" in lines[0], res.stderr
