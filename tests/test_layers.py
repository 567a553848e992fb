"""The package's layers, read from its imports (module level and inside functions alike).

kinematics, geometry <- gym_kadp <- policy / robots / teleoperators / envs / data <- experiments,
benchmarks, diagnostics <- cli. A layer imports only from the layers below it; the policy never
imports the simulator; nothing imports the CLIs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"lerobot_kadp": ROOT / "src" / "lerobot_kadp", "gym_kadp": ROOT / "envs" / "gym_kadp"}

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "lerobot_kadp.kinematics": ("lerobot", "lerobot_kadp.policy", "gym_kadp", "lerobot_policy_kadp"),
    "lerobot_kadp.geometry": ("lerobot", "torch", "lerobot_kadp.policy", "lerobot_kadp.kinematics", "gym_kadp"),
    "gym_kadp": ("lerobot", "lerobot_kadp.policy", "lerobot_kadp.robots", "lerobot_kadp.teleoperators",
                 "lerobot_kadp.envs", "lerobot_kadp.data", "lerobot_kadp.experiments", "lerobot_policy_kadp"),
    "lerobot_kadp.policy": ("gym_kadp", "lerobot_kadp.robots", "lerobot_kadp.teleoperators", "lerobot_kadp.envs",
                            "lerobot_kadp.data", "lerobot_kadp.experiments", "lerobot_kadp.benchmarks",
                            "lerobot_kadp.diagnostics", "lerobot_policy_kadp"),
}
"""Module prefix -> import prefixes it must not use."""


def _modules() -> list[tuple[str, Path]]:
    found = []
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            name = ".".join((package, *parts)).removesuffix(".__init__")
            found.append((name, path))
    return found


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


MODULES = _modules()


def test_the_tree_is_read():
    names = {name for name, _ in MODULES}
    assert {"lerobot_kadp.policy.modeling_kadp", "lerobot_kadp.kinematics.ik", "gym_kadp.base"} <= names


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_above_it(layer):
    broken = [
        f"{name} imports {imported}"
        for name, path in MODULES if _under(name, layer)
        for imported in sorted(_imports(path)) if any(_under(imported, banned) for banned in FORBIDDEN[layer])
    ]
    assert not broken, "\n".join(broken)


def test_nothing_imports_the_command_line_tools():
    broken = [
        f"{name} imports {imported}"
        for name, path in MODULES if not _under(name, "lerobot_kadp.cli")
        for imported in sorted(_imports(path)) if _under(imported, "lerobot_kadp.cli")
    ]
    assert not broken, "\n".join(broken)
