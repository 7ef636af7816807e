"""Moving obstacles: a convex shape and a motion giving its exact translation at any time
(docs/moving.md).

Three motions, each a frozen value object with ``translation(t)`` [m] and ``velocity(t)``
[m/s] (vectorised over an array of times):

- :class:`ConstantVelocity`: ``o(t) = o_0 + v t``.
- :class:`PiecewiseLinear`: through timed points ``(t_i, o_i)`` with ``t_i`` strictly
  increasing, held at the first point before ``t_0`` and at the last after ``t_n`` (the
  velocity is the segment's, 0 outside).
- :class:`CircularOrbit`: about a centre in a horizontal plane, ``o(t) = c + r (cos(phi_0 +
  omega t), sin(phi_0 + omega t), 0)``, ``omega = 2 pi / period`` (a negative period turns
  clockwise).

A :class:`MovingObstacle` is the shape, about its reference point, placed at the motion's
translation: the obstacle at ``t`` is ``shape + o(t)``. The motion is the truth the
simulator flies against; the controller is told the current translation and velocity only
and predicts (``guidance.moving``, constant velocity by default).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


def _times(t: ArrayLike) -> FloatArray:
    return np.atleast_1d(np.asarray(t, dtype=np.float64))


def _vector(value: ArrayLike, field: str) -> FloatArray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(field, value, "must be 3 finite numbers")
    v = v.copy()
    v.setflags(write=False)
    return v


@dataclass(frozen=True, slots=True, eq=False)
class ConstantVelocity:
    """``o(t) = start + velocity t`` [m]."""

    start: FloatArray
    velocity_mps: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _vector(self.start, "constant_velocity.start"))
        object.__setattr__(
            self, "velocity_mps", _vector(self.velocity_mps, "constant_velocity.velocity")
        )

    def translation(self, t: ArrayLike) -> FloatArray:
        """(m, 3) [m] at the times ``t`` (m,)."""
        return self.start + _times(t)[:, None] * self.velocity_mps

    def velocity(self, t: ArrayLike) -> FloatArray:
        return np.tile(self.velocity_mps, (_times(t).shape[0], 1))

    @property
    def top_speed(self) -> float:
        return float(np.linalg.norm(self.velocity_mps))


@dataclass(frozen=True, slots=True, eq=False)
class PiecewiseLinear:
    """Through the timed points ``points[i]`` [m] at ``times[i]`` [s] (strictly increasing),
    held before the first and after the last."""

    times: FloatArray
    points: FloatArray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        points = np.asarray(self.points, dtype=np.float64)
        if times.ndim != 1 or times.shape[0] < 2 or not np.all(np.isfinite(times)):
            raise ConfigError("path.times", self.times, "must be at least 2 finite times [s]")
        if points.shape != (times.shape[0], 3) or not np.all(np.isfinite(points)):
            raise ConfigError(
                "path.points", self.points, f"must be {times.shape[0]} finite 3-vectors [m]"
            )
        order = np.diff(times)
        if np.any(order <= 0.0):
            i = int(np.argmax(order <= 0.0))
            raise ConfigError(
                f"path.times.{i + 1}",
                float(times[i + 1]),
                f"times must be strictly increasing: {times[i + 1]:g} s does not follow "
                f"{times[i]:g} s",
            )
        times.setflags(write=False)
        points.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)

    def translation(self, t: ArrayLike) -> FloatArray:
        tt = _times(t)
        return np.stack([np.interp(tt, self.times, self.points[:, a]) for a in range(3)], axis=1)

    def velocity(self, t: ArrayLike) -> FloatArray:
        tt = _times(t)
        rates = np.diff(self.points, axis=0) / np.diff(self.times)[:, None]
        segment = np.searchsorted(self.times, tt, side="right") - 1
        inside = (segment >= 0) & (segment < rates.shape[0])
        out = np.zeros((tt.shape[0], 3))
        out[inside] = rates[segment[inside]]
        return out

    @property
    def top_speed(self) -> float:
        rates = np.diff(self.points, axis=0) / np.diff(self.times)[:, None]
        return float(np.linalg.norm(rates, axis=1).max())


@dataclass(frozen=True, slots=True, eq=False)
class CircularOrbit:
    """``o(t) = centre + radius (cos a, sin a, 0)``, ``a = phase + 2 pi t / period``
    (``radius`` >= 0 [m], ``period`` != 0 [s], negative: clockwise; ``phase`` [rad])."""

    centre: FloatArray
    radius_m: float
    period_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vector(self.centre, "orbit.centre"))
        if not (math.isfinite(self.radius_m) and self.radius_m >= 0.0):
            raise ConfigError("orbit.radius", self.radius_m, "must be a finite number >= 0 [m]")
        if not (math.isfinite(self.period_s) and self.period_s != 0.0):
            raise ConfigError("orbit.period", self.period_s, "must be a finite non-zero number [s]")
        if not math.isfinite(self.phase_rad):
            raise ConfigError("orbit.phase", self.phase_rad, "must be finite [rad]")

    @property
    def angular_speed(self) -> float:
        """``omega`` [rad/s] (negative: clockwise)."""
        return 2.0 * math.pi / self.period_s

    def translation(self, t: ArrayLike) -> FloatArray:
        a = self.phase_rad + self.angular_speed * _times(t)
        ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        return self.centre + self.radius_m * ring

    def velocity(self, t: ArrayLike) -> FloatArray:
        w = self.angular_speed
        a = self.phase_rad + w * _times(t)
        return self.radius_m * w * np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], axis=1)

    @property
    def top_speed(self) -> float:
        return abs(self.radius_m * self.angular_speed)


Motion = ConstantVelocity | PiecewiseLinear | CircularOrbit


class Prediction(enum.StrEnum):
    """How the controller extrapolates a moving obstacle from its current pose and velocity
    over the horizon (it is never told the motion itself)."""

    CONSTANT_VELOCITY = "constant-velocity"
    """``o_k = o + k T v`` (the default)."""
    STATIONARY = "stationary"
    """``o_k = o``: held where it is now (a baseline: the obstacle as if it stood still)."""


@dataclass(frozen=True, slots=True, eq=False)
class MovingObstacle:
    """A convex ``shape`` about its reference point, carried by ``motion``: at ``t`` it is
    ``shape + motion.translation(t)``."""

    shape: Polytope
    motion: Motion
    name: str = "moving"
    prediction: Prediction = Prediction.CONSTANT_VELOCITY

    def translation(self, t: float) -> FloatArray:
        """(3,) [m] at the time ``t``."""
        return self.motion.translation(t)[0]

    def at(self, t: float) -> Polytope:
        """The obstacle at the time ``t`` as a polytope (for checks and plots)."""
        o = self.translation(t)
        return Polytope.from_halfspaces(
            self.shape.normals, self.shape.offsets + self.shape.normals @ o, name=self.name
        )

    def distances(self, times: ArrayLike, points: ArrayLike) -> FloatArray:
        """Exact distance [m] of each point (m, 3) to the obstacle at its time (m,): 0
        inside."""
        q = np.asarray(points, dtype=float) - self.motion.translation(times)
        return self.shape.distances(q)

    def penetrations(self, times: ArrayLike, points: ArrayLike) -> FloatArray:
        """How deep [m] each point is inside the obstacle at its time (0 outside)."""
        q = np.asarray(points, dtype=float) - self.motion.translation(times)
        return self.shape.penetrations(q)


def told_state(obstacles: Sequence[MovingObstacle], t: float) -> tuple[FloatArray, FloatArray]:
    """What the controller is told at ``t``: every obstacle's translation [m] and the
    velocity [m/s] its prediction extrapolates with (its true velocity; 0 for a stationary
    prediction), (n, 3) each: the current pose, never the future."""
    if not obstacles:
        return np.zeros((0, 3)), np.zeros((0, 3))
    translations = np.array([o.motion.translation(t)[0] for o in obstacles])
    velocities = np.array(
        [
            o.motion.velocity(t)[0] if o.prediction is Prediction.CONSTANT_VELOCITY else np.zeros(3)
            for o in obstacles
        ]
    )
    return translations, velocities
