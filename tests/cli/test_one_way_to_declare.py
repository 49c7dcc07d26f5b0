"""One way to declare a command's options: the fields of a settings dataclass marked with
``option()`` (``a3d.options.settings``). The ``a3d`` parser's own test
(``test_help.test_every_option_is_a_settings_field``) checks every ``a3d`` subcommand's
parsed options; this one checks the source of the shipped packages, so a command that is
not under ``a3d`` (the edge's worker process, the pymavlink GCS) or a new ``a3d/cli``
module cannot add a plain ``add_argument`` either."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ("a3d", "onboard", "groundstation", "sim", "hil", "train", "studies", "firmware_params")
# Where argparse is called by design: the machinery itself, and the top-level ``a3d``
# parser's --version and --verbose (no command's settings).
ALLOWED = ("a3d/options/", "a3d/cli/__init__.py")


def _add_argument_calls(path: Path) -> list[int]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "add_argument"
    ]


def test_no_command_declares_an_option_with_plain_argparse() -> None:
    found = []
    files = [p for pkg in SHIPPED for p in sorted((ROOT / pkg).rglob("*.py"))]
    assert len(files) > 100  # the packages are where this test looks for them
    for path in files:
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(ALLOWED):
            continue
        found += [f"{rel}:{line}" for line in _add_argument_calls(path)]
    assert found == [], "declare these as option() fields of a settings dataclass: " + ", ".join(
        found
    )


def test_the_check_finds_a_plain_add_argument(tmp_path: Path) -> None:
    cmd = tmp_path / "cmd.py"
    cmd.write_text("import argparse\np = argparse.ArgumentParser()\np.add_argument('--x')\n")
    assert _add_argument_calls(cmd) == [3]
