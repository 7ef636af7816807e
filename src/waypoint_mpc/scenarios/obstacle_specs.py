"""The ``obstacles`` entries of a scenario (box, vertices or H-form) and how a list of them
becomes one :class:`ObstacleSet`: every run of boxes in one vectorised step, the other
obstacles one by one, in file order."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import (
    Field,
    model_validator,
)

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.scenarios.field_types import (
    MAX_NAME_LENGTH,
    NormalComponent,
    Offset,
    StrictModel,
    Vec3,
)
from waypoint_mpc.scenarios.problems import dotted_path
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope


class BoxSpec(StrictModel):
    min: Vec3
    """Lower corner [m]."""
    max: Vec3
    """Upper corner [m]."""


class HalfspaceSpec(StrictModel):
    Theta: list[tuple[NormalComponent, NormalComponent, NormalComponent]]
    """Face normals, one row per face: the obstacle is Theta r <= theta."""
    theta: list[Offset]
    """Face offsets [m], one per row of Theta."""


class ObstacleSpec(StrictModel):
    """One convex obstacle: exactly one of ``box``, ``vertices`` or ``halfspaces``."""

    name: Annotated[str, Field(max_length=MAX_NAME_LENGTH)] | None = None
    """Label used in reports; obstacles.<index> if omitted."""
    box: BoxSpec | None = None
    """An axis-aligned box."""
    vertices: list[Vec3] | None = None
    """Vertices [m]; the obstacle is their convex hull."""
    halfspaces: HalfspaceSpec | None = None
    """H-form Theta r <= theta."""

    @model_validator(mode="after")
    def _one_form(self) -> ObstacleSpec:
        given = [k for k in ("box", "vertices", "halfspaces") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of box, vertices, halfspaces (got {given or 'none'})"
            )
        return self

    def build(self, index: int, path: str = "obstacles") -> Polytope:
        """The obstacle, item ``index`` of the list at ``path`` (``obstacles``, or
        ``obstacles_file`` for the entries of a YAML obstacles file); named ``name``, else
        ``path.index``; errors name ``path.index.box.max`` and the like."""
        name = self.name or f"{path}.{index}"
        try:
            if self.box is not None:
                return Polytope.from_box(self.box.min, self.box.max, name=name)
            if self.vertices is not None:
                return Polytope.from_vertices(self.vertices, name=name)
            assert self.halfspaces is not None
            return Polytope.from_halfspaces(self.halfspaces.Theta, self.halfspaces.theta, name=name)
        except ConfigError as exc:
            raise type(exc)(
                self._scenario_path(index, name, exc.field, path), exc.value, exc.reason
            ) from None

    def _scenario_path(self, index: int, name: str, field: str, path: str = "obstacles") -> str:
        """The scenario path of a geometry error, which the geometry names after the
        obstacle (``building-1.max``) rather than after its place in the file."""
        suffix = field.removeprefix(name)
        if self.box is not None:
            form = "box" + (suffix if suffix in (".min", ".max") else "")
        elif self.vertices is not None:
            form = "vertices"
        else:
            form = "halfspaces" + (
                dotted_path(suffix) if suffix.startswith((".Theta", ".theta")) else ""
            )
        return f"{path}.{index}.{form}"


def build_obstacle_specs(specs: Sequence[ObstacleSpec], path: str = "obstacles") -> ObstacleSet:
    """The obstacles ``specs`` (items of the list at ``path``), stacked in their order: each
    run of consecutive boxes in one vectorised step, the other obstacles one by one.

    The same obstacles as ``[spec.build(i, path) for i, spec in enumerate(specs)]`` (the
    reference), and the same error: when the fast path meets a bad obstacle, the reference
    runs, so that the first bad one in file order raises its own error.
    """
    try:
        return _stack_specs(specs, path)
    except ConfigError:
        for i, spec in enumerate(specs):
            spec.build(i, path)
        raise


def _stack_specs(specs: Sequence[ObstacleSpec], path: str) -> ObstacleSet:
    parts: list[ObstacleSet] = []
    runs = itertools.groupby(enumerate(specs), key=lambda item: item[1].box is not None)
    for is_box, run in runs:
        items = list(run)
        if not is_box:
            parts.append(ObstacleSet.from_polytopes([spec.build(i, path) for i, spec in items]))
            continue
        boxes = [spec.box for _, spec in items if spec.box is not None]
        parts.append(
            ObstacleSet.from_boxes(
                np.array([box.min for box in boxes], dtype=float),
                np.array([box.max for box in boxes], dtype=float),
                names=[spec.name or f"{path}.{i}" for i, spec in items],
            )
        )
    return ObstacleSet.concatenate(parts)
