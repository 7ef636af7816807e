"""Input files of ``import`` and ``inspect``: a path, or ``example:NAME`` for a file shipped
with the package in ``waypoint_mpc/missions/examples/`` (docs/missions.md)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.interchange_limits import (
    MAX_MISSION_FILE_BYTES,
    MAX_MISSION_ITEMS,
    check_file_size,
)
from waypoint_mpc.scenarios.problems import ScenarioError

EXAMPLE_PREFIX = "example:"


def example_names() -> list[str]:
    """The shipped example files."""
    folder = resources.files("waypoint_mpc.missions") / "examples"
    return sorted(p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))


def read_input(
    name: str,
    what: str = "FILE",
    limit: int = MAX_MISSION_FILE_BYTES,
    kind: str = f"a mission file (of at most {MAX_MISSION_ITEMS} items)",
) -> tuple[str, str]:
    """The text of a path or ``example:NAME``, and its label; a ``ScenarioError`` (exit 2)
    when it cannot be read or holds more than ``limit`` bytes (checked before reading)."""
    if name.startswith(EXAMPLE_PREFIX):
        example = name.removeprefix(EXAMPLE_PREFIX)
        if example not in example_names():
            raise ScenarioError(
                [(what, name, f"no such shipped example; choose one of {example_names()}")], name
            )
        folder = resources.files("waypoint_mpc.missions") / "examples"
        return (folder / example).read_text(encoding="utf-8"), name
    path = Path(name)
    if not path.is_file():
        raise ScenarioError([(what, name, "file not found")], name)
    try:
        check_file_size(path, limit, kind, what)
    except ConfigError as exc:
        raise ScenarioError([(exc.field, exc.value, exc.reason)], name) from None
    try:
        return path.read_text(encoding="utf-8"), name
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([(what, name, f"cannot be read as text: {exc}")], name) from None


def input_stem(name: str) -> str:
    """The file's name without folder and suffix (for scenario names)."""
    return Path(name.removeprefix(EXAMPLE_PREFIX)).stem
