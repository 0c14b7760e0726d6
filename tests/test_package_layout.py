"""The package's layers: which folder of ``mca_gym`` may import which (README, "Layout of the code").

Imports are read from each module's syntax tree; those under ``if TYPE_CHECKING:`` name types
only and are not followed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mca_gym"

#: layer -> the mca_gym layers its modules may import at run time (besides itself).
ALLOWED: dict[str, set[str]] = {
    "validation": set(),
    "simulator": {"validation"},
    "scenarios": {"validation", "simulator", "tasks"},
    "evaluation": set(),
}


def _layer(path: Path) -> str:
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else path.stem


def _is_type_checking_block(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def runtime_imports(source: str) -> set[str]:
    """Top-level names of the modules ``source`` imports at run time (``mca_gym.x.y`` -> ``mca_gym.x``)."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking_block(child):
                continue
            if isinstance(child, ast.Import):
                found.update(".".join(a.name.split(".")[:2]) for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                found.add(".".join(child.module.split(".")[:2]))
            visit(child)

    visit(ast.parse(source))
    return found


def test_runtime_imports_skips_type_checking_blocks() -> None:
    source = "from typing import TYPE_CHECKING\nimport mca_gym.tasks.waypoint\nif TYPE_CHECKING:\n    from mca_gym.envs import waypoint\n"
    assert runtime_imports(source) == {"typing", "mca_gym.tasks"}


MODULES = sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_mca_gym_never_imports_baselines(path: Path) -> None:
    assert not any(name.split(".")[0] == "baselines" for name in runtime_imports(path.read_text()))


@pytest.mark.parametrize(
    "path", [p for p in MODULES if _layer(p) in ALLOWED], ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_lower_layers_import_only_what_they_may(path: Path) -> None:
    layer = _layer(path)
    used = {name.split(".")[1] for name in runtime_imports(path.read_text()) if name.startswith("mca_gym.")}
    assert used - {layer} <= ALLOWED[layer], f"{path.name} ({layer}) imports {sorted(used - {layer} - ALLOWED[layer])}"
