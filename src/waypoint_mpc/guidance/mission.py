"""Waypoint missions: the reference horizon and the switching rule (METHOD §5)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class Mission:
    """A sequence of waypoints flown at a reference speed.

    Attributes:
        waypoints: ``w_1..w_q`` [m], shape (q, 3), q >= 2, ground frame.
        speed: reference speed ``v`` [m/s], > 0.
        detection_radius: ``lambda`` [m], > 0: the target passes to the next waypoint once
            the position is within this distance of the current one.

    Consecutive duplicate waypoints are refused rather than merged: the leg between them has
    no direction, and a silent merge would hide a typo in a mission file.
    """

    waypoints: FloatArray
    speed: float
    detection_radius: float

    def __post_init__(self) -> None:
        try:
            w = np.array(self.waypoints, dtype=float)
        except (TypeError, ValueError):  # ragged or non-numeric rows
            raise ConfigError(
                "mission.waypoints", self.waypoints, "need at least two 3-D waypoints, shape (q, 3)"
            ) from None
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ConfigError(
                "mission.waypoints",
                np.shape(self.waypoints),
                "need at least two 3-D waypoints, shape (q, 3)",
            )
        if not np.all(np.isfinite(w)):
            bad = int(np.argmax(~np.all(np.isfinite(w), axis=1)))
            raise ConfigError(
                f"mission.waypoints[{bad}]", w[bad].tolist(), "must be finite numbers [m]"
            )
        steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if np.any(steps == 0.0):
            i = int(np.argmax(steps == 0.0))
            raise ConfigError(
                f"mission.waypoints[{i + 1}]",
                w[i + 1].tolist(),
                f"repeats waypoint {i}: consecutive waypoints must differ (remove the duplicate)",
            )
        if not (np.isfinite(self.speed) and self.speed > 0.0):
            raise ConfigError(
                "mission.speed", self.speed, "reference speed must be a finite number > 0 [m/s]"
            )
        if not (np.isfinite(self.detection_radius) and self.detection_radius > 0.0):
            raise ConfigError(
                "mission.detection_radius", self.detection_radius, "must be a finite number > 0 [m]"
            )
        w.setflags(write=False)
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "detection_radius", float(self.detection_radius))

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def leg_lengths(self) -> FloatArray:
        """Length [m] of each leg ``w_j -> w_{j+1}``, shape (q - 1,)."""
        return np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)


@dataclass(frozen=True, slots=True)
class TargetState:
    """Progress along a mission.

    Attributes:
        target: 0-based index of the current target waypoint (starts at 1, i.e. ``w_2``).
        finished: True once the last waypoint has been reached; the reference then hovers.
    """

    target: int = 1
    finished: bool = False


def advance_target(state: TargetState, position: ArrayLike, mission: Mission) -> TargetState:
    """Apply the switching rule [4.27]: pass to the next waypoint inside the ball ``lambda``.

    Several waypoints can be passed in one call when their balls overlap the position, so
    the result does not depend on the sampling period. The last waypoint is never left.
    """
    if state.finished:
        return state
    p = [float(c) for c in np.asarray(position, dtype=float)]
    target = state.target
    last = mission.n_waypoints - 1
    while math.dist(mission.waypoints[target], p) <= mission.detection_radius:
        if target == last:
            return TargetState(target=last, finished=True)
        target += 1
    return state if target == state.target else TargetState(target=target, finished=False)


def reference_horizon(
    position: ArrayLike, target: ArrayLike, speed: float, period: float, horizon: int, hover: bool
) -> FloatArray:
    """Future reference positions ``yref_{k+1..k+N|k}`` [m], shape (N, 3) (METHOD §5, 4.24-4.25).

    A straight line from ``position`` towards ``target`` at ``speed`` [m/s], sampled every
    ``period`` [s], clipped at the target (no overshoot); all at ``target`` when ``hover``.
    """
    p = np.asarray(position, dtype=float)
    w = np.asarray(target, dtype=float)
    if hover:
        return np.tile(w, (horizon, 1))
    offset = w - p
    distance = math.sqrt(float(offset @ offset))
    if distance == 0.0:
        return np.tile(w, (horizon, 1))
    travelled = np.minimum(_steps(horizon) * (speed * period), distance)
    travelled /= distance
    return p + travelled[:, None] * offset


@functools.lru_cache(maxsize=8)
def _steps(horizon: int) -> FloatArray:
    """``[1, 2, ..., N]`` (read-only, cached: the reference is built every step)."""
    steps = np.arange(1.0, horizon + 1.0)
    steps.setflags(write=False)
    return steps
