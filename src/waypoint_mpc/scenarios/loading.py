"""Loading scenarios: a built-in by name or a YAML file, ``--set key.path=value`` overrides
(list items by index, e.g. ``obstacles.0.box.max=[4, 11, 12]``), then validation into a
:class:`Scenario` with every problem in one :class:`ScenarioError`."""

from __future__ import annotations

import os
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ValidationError,
)

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.scenarios.budget import budget_problems
from waypoint_mpc.scenarios.obstacle_files import (
    FIELD as OBSTACLES_FILE_FIELD,
)
from waypoint_mpc.scenarios.problems import MISSING, ScenarioError, validation_problems
from waypoint_mpc.scenarios.safe_yaml import read_text_file, safe_load
from waypoint_mpc.scenarios.schema import Scenario


def scenario_from_dict(data: object, source: str = "scenario", build: bool = True) -> Scenario:
    """Validate raw data (from YAML) into a :class:`Scenario`, then build it once.

    Every field is checked against its range and the run's size against its budget
    (:func:`budget_problems`), each error with its field path, all in one
    :class:`ScenarioError`. ``build=False`` stops there: domain problems (a repeated
    waypoint, a thrust box that cannot hold hover) then stay in the scenario for
    ``check_scenario`` to report, all at once, instead of raising. An ``obstacles_file``
    is read, checked and built here either way: a file that cannot be used is refused (a
    ScenarioError naming ``obstacles_file``, the file and its first bad entry).
    """
    if not isinstance(data, dict):
        raise ScenarioError(
            [("(top level)", type(data).__name__, "a scenario is a mapping of sections")], source
        )
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(validation_problems(exc), source) from None
    except RecursionError:
        raise ScenarioError(
            [("(top level)", MISSING, "nested too deeply to be a scenario")], source
        ) from None
    try:
        scenario.file_obstacles()  # read, checked and built once, before anything else
    except ConfigError as exc:
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    budget = budget_problems(scenario)
    if budget:
        raise ScenarioError(budget, source)
    if not build:
        return scenario
    try:
        scenario.validate_run()
    except ConfigError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    return scenario


def builtin_names() -> list[str]:
    folder = resources.files("waypoint_mpc.scenarios") / "data"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def builtin_text(name: str) -> str:
    if name not in builtin_names():
        raise ScenarioError(
            [("scenario", name, f"no such built-in; choose one of {builtin_names()}")]
        )
    return (resources.files("waypoint_mpc.scenarios") / "data" / f"{name}.yaml").read_text()


def load_raw(name_or_path: str) -> tuple[dict[str, Any], str]:
    """Raw scenario data and its source label, from a built-in name or a YAML path (read
    by :func:`read_text_file` and :func:`safe_load`, within their limits)."""
    path = Path(name_or_path)
    from_file = path.suffix in (".yaml", ".yml") or os.path.lexists(path)
    if from_file:
        text, source = read_text_file(path), str(path)
    else:
        text, source = builtin_text(name_or_path), name_or_path
    data = safe_load(text, source)
    if not isinstance(data, dict):
        raise ScenarioError(
            [("(top level)", type(data).__name__, "a scenario is a mapping of sections")], source
        )
    if from_file:
        _resolve_obstacles_file(data, path)
    return data, source


def _resolve_obstacles_file(data: dict[str, Any], scenario_path: Path) -> None:
    """A relative ``obstacles_file`` of the file ``scenario_path`` made absolute, against
    that file's folder (so a copy of the scenario, a sweep's worker or a run folder's
    ``scenario.yaml`` still finds it); anything else is left for validation to judge."""
    value = data.get(OBSTACLES_FILE_FIELD)
    if isinstance(value, str) and value and "\x00" not in value and not os.path.isabs(value):
        folder = os.path.dirname(os.path.abspath(scenario_path))
        data[OBSTACLES_FILE_FIELD] = os.path.join(folder, value)


def apply_override(data: dict[str, Any], assignment: str) -> dict[str, Any]:
    """Apply one ``key.path=value`` (value in YAML syntax) to raw data; returns a new dict."""
    import copy

    if "=" not in assignment:
        raise ScenarioError([("--set", assignment, "expected key.path=value")], "--set")
    key, _, raw_value = assignment.partition("=")
    key = key.strip()
    value = safe_load(raw_value, "--set", key or "--set")
    out = copy.deepcopy(data)
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError([("--set", assignment, "empty key path")], "--set")
    node: Any = out
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    [(where, part, f"list index out of range (length {len(node)})")], "--set"
                )
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise ScenarioError(
                [(where, node, "is not a section: cannot set a field inside it")], "--set"
            )
        model_fields = _fields_at(parts[:depth])
        if part not in node and model_fields is not None and part not in model_fields:
            raise ScenarioError(
                [(where, raw_value, f"unknown field; known here: {sorted(model_fields)}")], "--set"
            )
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
    return out


def _fields_at(parts: list[str]) -> set[str] | None:
    """Field names of the model at a (list-index-free part of a) path, None if unknown."""
    model: Any = Scenario
    for part in parts:
        if part.isdigit():
            continue
        field = model.model_fields.get(part)
        if field is None:
            return None
        annotation = field.annotation
        candidates = [annotation, *getattr(annotation, "__args__", ())]
        nested = [c for c in candidates if isinstance(c, type) and issubclass(c, BaseModel)]
        for c in candidates:
            nested += [
                a
                for a in getattr(c, "__args__", ())
                if isinstance(a, type) and issubclass(a, BaseModel)
            ]
        if not nested:
            return None
        model = nested[0]
    return set(model.model_fields)


def load_scenario(name_or_path: str, overrides: Sequence[str] = (), build: bool = True) -> Scenario:
    """Load a built-in (by name) or a YAML file, apply ``--set`` overrides, validate
    (``build``: see :func:`scenario_from_dict`)."""
    data, source = load_raw(name_or_path)
    for assignment in overrides:
        data = apply_override(data, assignment)
    return scenario_from_dict(data, source, build)
