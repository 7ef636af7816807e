"""The package's layers import one way only, and the public API is what it says it is."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import waypoint_mpc

PACKAGE = Path(waypoint_mpc.__file__).parent

LAYERS = (
    ("errors", "compilation"),
    ("atmosphere",),
    ("world",),
    ("planning",),
    ("guidance",),
    ("estimation",),
    ("vehicles",),
    ("mapping",),
    ("simulation",),
    ("fleet",),
    ("scenarios",),
    ("missions",),
    ("evaluation",),
    ("reports",),
    ("mavlink",),
    ("experiments",),
    ("cli",),
)
"""Bottom to top: a module may import its own layer and the layers below it, never above."""

RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if p.parent != PACKAGE or p.stem != "__init__")


def _layer_of(path: Path) -> str:
    part = path.relative_to(PACKAGE).parts[0]
    return part.removesuffix(".py")


def _imported_layers(path: Path) -> set[str]:
    """Top-level package parts this module imports, lazily (inside functions) included."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
            if node.module == "waypoint_mpc":
                names = [f"waypoint_mpc.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "waypoint_mpc" and len(parts) > 1:
                found.add(parts[1])
    return found


def test_every_module_belongs_to_a_known_layer() -> None:
    unknown = {_layer_of(p) for p in _modules()} - set(RANK)
    assert not unknown, f"add these to LAYERS: {unknown}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_flow_downwards_only(path: Path) -> None:
    own = RANK[_layer_of(path)]
    upward = {layer for layer in _imported_layers(path) if RANK.get(layer, -1) > own}
    assert not upward, f"{path.relative_to(PACKAGE)} imports higher layers {sorted(upward)}"


def test_the_package_docstring_lists_the_layers_in_their_order() -> None:
    doc = waypoint_mpc.__doc__ or ""
    block = doc.split("::\n\n", 1)[1].split("\n\n", 1)[0]
    # One line a layer: the names before the two spaces that start its description.
    listed = [tuple(line.strip().split("  ", 1)[0].split(", ")) for line in block.splitlines()]
    assert listed == list(LAYERS)


def test_guidance_never_imports_vehicles_simulation_or_reports() -> None:
    for path in (PACKAGE / "guidance").rglob("*.py"):
        banned = _imported_layers(path) & {"vehicles", "simulation", "reports", "scenarios"}
        assert not banned, f"{path.name} imports {banned}"


def test_public_api_names_resolve_to_their_modules() -> None:
    assert waypoint_mpc.__all__ == sorted(waypoint_mpc._EXPORTS)
    for name, module in waypoint_mpc._EXPORTS.items():
        value = getattr(waypoint_mpc, name)
        assert value is getattr(importlib.import_module(f"waypoint_mpc.{module}"), name)


def test_an_unknown_public_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'NoSuchThing'"):
        _ = waypoint_mpc.NoSuchThing  # type: ignore[attr-defined]
