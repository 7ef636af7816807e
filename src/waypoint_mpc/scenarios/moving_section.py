"""The ``moving_obstacles`` section of a scenario: convex shapes carried by a motion
(``world.motion``; docs/moving.md, docs/scenarios.md).

Each entry gives the shape about its reference point (``shape``: the forms of an
``obstacles`` entry: ``box``, ``vertices`` or ``halfspaces``) and exactly one motion of that
reference point: ``constant_velocity``, ``path`` (timed points) or ``orbit``; and how the
controller predicts it (``prediction``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.scenarios.field_types import (
    COORDINATE_LIMIT,
    MAX_NAME_LENGTH,
    MAX_TIME,
    Seconds,
    StrictModel,
    Vec3,
    number_range,
)
from waypoint_mpc.scenarios.obstacle_specs import ObstacleSpec
from waypoint_mpc.world.motion import (
    CircularOrbit,
    ConstantVelocity,
    MovingObstacle,
    PiecewiseLinear,
    Prediction,
)

MAX_MOVING_OBSTACLES = 1000
"""The most entries ``moving_obstacles`` may hold."""

MAX_PATH_POINTS = 10_000
"""The most timed points of one ``path``."""

MovingSpeed = Annotated[float, number_range(ge=-1000.0, le=1000.0)]


class ConstantVelocitySpec(StrictModel):
    """``o(t) = start + velocity t``."""

    start: Vec3
    """The reference point at t = 0 [m]."""
    velocity: tuple[MovingSpeed, MovingSpeed, MovingSpeed]
    """[m/s]."""


class PathSpec(StrictModel):
    """Timed points, straight between them; held at the first before its time and at the
    last after."""

    times: Annotated[list[Seconds], Field(min_length=2, max_length=MAX_PATH_POINTS)]
    """[s], strictly increasing."""
    points: Annotated[list[Vec3], Field(min_length=2, max_length=MAX_PATH_POINTS)]
    """[m], one per time."""

    @model_validator(mode="after")
    def _ordered(self) -> PathSpec:
        if len(self.points) != len(self.times):
            raise ValueError(
                f"points: {len(self.points)} points for {len(self.times)} times (one per time)"
            )
        for i in range(1, len(self.times)):
            if not self.times[i] > self.times[i - 1]:
                raise ValueError(
                    f"times.{i}: {self.times[i]:g} s does not follow {self.times[i - 1]:g} s "
                    "(times must be strictly increasing)"
                )
        return self


class OrbitSpec(StrictModel):
    """A horizontal circle about ``centre``: ``centre + radius (cos a, sin a, 0)``,
    ``a = phase + 2 pi t / period`` (counter-clockwise seen from above unless
    ``clockwise``)."""

    centre: Vec3
    """[m]."""
    radius: Annotated[float, number_range(ge=0.0, le=COORDINATE_LIMIT)]
    """[m] >= 0."""
    period_s: Annotated[float, number_range(gt=0.0, le=MAX_TIME)]
    """Time of one revolution [s] > 0."""
    phase_deg: Annotated[float, number_range(ge=-360.0, le=360.0)] = 0.0
    """Angle at t = 0 [deg], from +x towards +y."""
    clockwise: bool = False
    """Turn clockwise seen from above."""


class MovingObstacleSpec(StrictModel):
    """One moving obstacle: a shape about its reference point and exactly one motion."""

    name: Annotated[str, Field(max_length=MAX_NAME_LENGTH)] | None = None
    """Label used in reports; moving_obstacles.<index> if omitted."""
    shape: ObstacleSpec
    """The convex shape about the reference point (a box, vertices or half-spaces, as in
    ``obstacles``)."""
    constant_velocity: ConstantVelocitySpec | None = None
    """A straight line at a constant velocity."""
    path: PathSpec | None = None
    """A timed piecewise-linear path."""
    orbit: OrbitSpec | None = None
    """A circular orbit."""
    prediction: Prediction = Prediction.CONSTANT_VELOCITY
    """How the controller extrapolates it from its current pose and velocity:
    constant-velocity or stationary."""

    @model_validator(mode="after")
    def _one_motion(self) -> MovingObstacleSpec:
        given = [k for k in ("constant_velocity", "path", "orbit") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of constant_velocity, path, orbit (got {given or 'none'})"
            )
        return self

    def build(self, index: int) -> MovingObstacle:
        """The obstacle, item ``index`` of ``moving_obstacles``; errors name its field."""
        where = f"moving_obstacles.{index}"
        name = self.name or where
        try:
            shape = self.shape.model_copy(update={"name": name}).build(index, "moving_obstacles")
        except ConfigError as exc:  # moving_obstacles.3.box.max -> moving_obstacles.3.shape...
            field = exc.field.replace(f"{where}.", f"{where}.shape.", 1)
            raise type(exc)(field, exc.value, exc.reason) from None
        motion: ConstantVelocity | PiecewiseLinear | CircularOrbit
        try:
            if self.constant_velocity is not None:
                motion = ConstantVelocity(
                    np.array(self.constant_velocity.start),
                    np.array(self.constant_velocity.velocity),
                )
            elif self.path is not None:
                motion = PiecewiseLinear(np.array(self.path.times), np.array(self.path.points))
            else:
                assert self.orbit is not None
                o = self.orbit
                motion = CircularOrbit(
                    np.array(o.centre),
                    o.radius,
                    -o.period_s if o.clockwise else o.period_s,
                    math.radians(o.phase_deg),
                )
        except ConfigError as exc:
            raise type(exc)(f"{where}.{exc.field}", exc.value, exc.reason) from None
        return MovingObstacle(shape, motion, name, self.prediction)


def build_moving_obstacles(specs: Sequence[MovingObstacleSpec]) -> tuple[MovingObstacle, ...]:
    """Every entry of ``moving_obstacles``, in order."""
    return tuple(spec.build(i) for i, spec in enumerate(specs))


def start_problems(
    obstacles: Sequence[MovingObstacle], start: Sequence[float]
) -> list[tuple[str, object, str]]:
    """``(field, value, reason)`` for each obstacle that holds the vehicle's start position
    at t = 0 (it would start in a collision)."""
    p = np.asarray(start, dtype=float)
    out: list[tuple[str, object, str]] = []
    for i, o in enumerate(obstacles):
        if o.penetrations([0.0], p[None, :])[0] > 0.0 or o.distances([0.0], p[None, :])[0] == 0.0:
            out.append(
                (
                    f"moving_obstacles.{i}",
                    o.name,
                    f"holds the vehicle's start position {p.tolist()} at t = 0: move it or "
                    "its motion so that the vehicle starts outside it",
                )
            )
    return out
