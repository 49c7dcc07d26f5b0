"""Imports run one way down the tree (docs/architecture.md, "The tree").

Every import statement of the shipped packages, at module level or inside a function, is
checked against the folder's row: a kernel that grows an import of the simulator, or a
pure rule that reaches for an asyncio shell, fails here rather than in a drone install
that lacks the simulator.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The packages whose imports are ruled. scripts/, bench/, experiments/ and tests/ may
# import everything, and so may a3d/cli/ (where a command meets the code that does it).
RULED = ("a3d", "onboard", "groundstation", "sim", "hil", "train", "studies", "firmware_params")
EVERYTHING_MAY = ("a3d.cli",)

# The pure parts of the edge server the simulator and the training env run in-process.
GROUNDSTATION_PURE = (
    "groundstation.allocator",
    "groundstation.defaults",
    "groundstation.regression",
    "groundstation.state_sync",
)

# folder (module prefix, longest match wins) -> the module prefixes it may import
# besides its own folder. Mirrors docs/architecture.md's table.
MAY_IMPORT: dict[str, tuple[str, ...]] = {
    "a3d": ("a3d",),
    "firmware_params": ("a3d.errors",),
    "onboard.core": ("a3d",),
    "onboard.config": ("a3d", "onboard.core"),
    "onboard": ("a3d", "onboard", "firmware_params"),
    "groundstation": ("a3d",),
    "sim": ("a3d", "onboard.core", "onboard.config", *GROUNDSTATION_PURE),
    "hil": ("a3d", "sim", "onboard.core", "onboard.config", "firmware_params", *GROUNDSTATION_PURE),
    "train": ("a3d", "onboard", "groundstation", "sim", "hil", "firmware_params"),
    "studies": ("a3d", "onboard", "groundstation", "sim", "hil", "train", "firmware_params"),
}
# Inside a3d, the kernel never reaches up into the command line.
NEVER: dict[str, tuple[str, ...]] = {"a3d": ("a3d.cli",), "onboard.core": ("onboard.io",)}


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _folder_of(module: str) -> str:
    return max((f for f in MAY_IMPORT if _within(module, f)), key=len)


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def _sources() -> list[Path]:
    return sorted(p for top in RULED for p in (ROOT / top).rglob("*.py"))


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def _violations(module: str, imports: list[tuple[int, str]]) -> list[str]:
    if any(_within(module, m) for m in EVERYTHING_MAY):
        return []
    folder = _folder_of(module)
    top = module.split(".")[0]
    allowed = MAY_IMPORT[folder]
    never = NEVER.get(folder, ())
    bad = []
    for line, target in imports:
        target_top = target.split(".")[0]
        if target_top not in RULED:
            continue  # the standard library and third-party packages
        if any(_within(target, n) for n in never):
            bad.append(f"{module}:{line} imports {target}")
        elif target_top == top and folder == top:
            continue  # within its own folder
        elif not any(_within(target, a) for a in allowed) and not _within(target, folder):
            bad.append(f"{module}:{line} imports {target}")
    return bad


def test_every_import_runs_down_the_tree() -> None:
    sources = _sources()
    assert len(sources) > 100, "the scan found too few sources: is ROOT right?"
    bad = [v for p in sources for v in _violations(_module_name(p), _imports(p))]
    assert not bad, "imports against docs/architecture.md's table:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("module", "target"),
    [
        ("a3d.qon", "sim.world.routes"),
        ("a3d.nav.engines", "a3d.cli.model"),
        ("onboard.core.supervisor", "onboard.io.flight.controller"),
        ("onboard.io.app", "sim.world.camera"),
        ("groundstation.server", "onboard.core.edge_fallback"),
        ("sim.flight.virtual_drone", "hil.sim_camera"),
        ("sim.flight.virtual_drone", "groundstation.server"),
        ("hil.scenario.runner", "train.nav.loop"),
        ("train.nav.loop", "studies.run"),
    ],
)
def test_an_import_the_wrong_way_is_caught(module: str, target: str) -> None:
    assert _violations(module, [(1, target)]) == [f"{module}:1 imports {target}"]


@pytest.mark.parametrize(
    ("module", "target"),
    [
        ("a3d.cli.hil_run", "hil.scenario.runner"),
        ("onboard.io.app", "onboard.core.decision_step"),
        ("sim.flight.virtual_drone", "groundstation.allocator"),
        ("hil.autopilot.server", "sim.dynamics"),
        ("studies.worker", "sim.flight.spec"),
        ("a3d.review.viewer", "a3d.flight_log"),
    ],
)
def test_an_import_down_the_tree_passes(module: str, target: str) -> None:
    assert _violations(module, [(1, target)]) == []
