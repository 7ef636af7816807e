"""Judging a flight against moving obstacles (docs/moving.md §4): clearance and collisions
of the dense flown path against each obstacle's exact pose at the same times, and whether a
collision could have been escaped at all.

- *At the samples, exact*: the distance of each dense-path sample ``y(t_i)`` to the
  obstacle at ``t_i`` (``world.motion.MovingObstacle.distances``); a sample inside counts as
  a collision and its interval ``t_i - t_(i-1)`` as time inside.
- *Between samples, bounded*: the path seen from the obstacle, ``y(t) - o(t)``, moves at most
  ``(|v|_max + s)`` per second (``|v|_max`` the largest sampled vehicle speed, ``s`` the
  obstacle's top speed), and every time lies within half a sample interval of a sample; so
  the true clearance is at least the sampled one less ``error_bound_m = (|v|_max + s)
  dt_max / 2``, reported with it (a contact shallower than that bound could hide between
  samples).
- *Could not escape*: a collision with an obstacle is reported ``could_not_escape`` when
  no vehicle could have avoided it once warned. With ``t_c`` the first sample inside it,
  the warning time ``t_w`` is the last sample before ``t_c`` at which the vehicle was
  farther than ``R_w = beta + N T (v + s)`` from the obstacle (``beta`` the perception
  radius, ``N T`` the horizon, ``v`` the reference speed: nearer than that the horizon could
  reach it; 0 if never farther). A vehicle whose acceleration stays in the box ``[a_lo,
  a_hi]`` (the controller's acceleration box) is, ``tau = t - t_w`` later, exactly in the box
  ``p_w + v_w tau + (tau^2 / 2) [a_lo, a_hi]`` (the average acceleration lies in the box,
  and a constant one reaches every point); within the environment box ``E`` that is the box
  ``R(t)``. If for some sample ``t >= t_c`` every corner of ``R(t)`` is inside the obstacle
  at ``t`` (so all of ``R(t)`` is: both are convex), no escape existed. Exact for the point
  mass without wind, whose acceleration is the clipped command; for the quadrotor (attitude
  lag) and in wind an approximation. An obstacle that sweeps the whole free space, or
  outruns every reachable point, is flagged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.evaluation.analysis import RunSummary, Verdict
from waypoint_mpc.world.motion import MovingObstacle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class MovingObstacleReport:
    """One moving obstacle against the flown path (module docstring)."""

    name: str
    collided: bool
    time_inside_s: float
    max_penetration_m: float
    min_clearance_m: float
    """Exact at the samples; the true one is at least this less ``error_bound_m``."""
    error_bound_m: float
    top_speed_mps: float
    could_not_escape: bool
    first_contact_s: float | None


@dataclass(frozen=True, slots=True)
class MovingSummary:
    """``summary.json``'s ``moving_obstacles``: the least clearance over all of them, how
    many collided, how many of those could not be escaped, and one report each."""

    min_clearance_m: float
    collisions: int
    could_not_escape: int
    escapable_collisions: int
    obstacles: list[MovingObstacleReport]

    @property
    def clean(self) -> bool:
        """No collision with a moving obstacle."""
        return self.collisions == 0


def moving_report(
    obstacle: MovingObstacle,
    times: FloatArray,
    positions: FloatArray,
    velocities: FloatArray,
    warning_reach: float,
    acceleration: tuple[FloatArray, FloatArray],
    environment: tuple[FloatArray, FloatArray],
) -> MovingObstacleReport:
    """One obstacle's report along the dense path ``times`` (L,), ``positions``,
    ``velocities`` (L, 3); ``warning_reach`` is ``R_w = beta + N T (v + s)`` [m] and
    ``acceleration`` the acceleration box's corners ``a_lo, a_hi`` [m/s^2], ``environment``
    the environment box's (module docstring)."""
    distances = obstacle.distances(times, positions)
    depth = obstacle.penetrations(times, positions)
    inside = distances <= 0.0
    dt = np.diff(times, prepend=times[0])
    top = float(obstacle.motion.top_speed)
    fastest = float(np.linalg.norm(velocities, axis=1).max()) if len(times) else 0.0
    step = float(dt.max()) if len(times) > 1 else 0.0
    first = int(np.argmax(inside)) if inside.any() else None
    trapped = False
    if first is not None:
        far = np.flatnonzero(distances[:first] > warning_reach)
        w = int(far[-1]) if far.size else 0
        trapped = _no_escape(
            obstacle, times[first:], times[w], positions[w], velocities[w], acceleration,
            environment,
        )  # fmt: skip
    return MovingObstacleReport(
        name=obstacle.name,
        collided=bool(inside.any()),
        time_inside_s=float(dt[inside].sum()),
        max_penetration_m=float(depth.max()) if len(times) else 0.0,
        min_clearance_m=float(distances.min()) if len(times) else float("inf"),
        error_bound_m=0.5 * (fastest + top) * step,
        top_speed_mps=top,
        could_not_escape=trapped,
        first_contact_s=None if first is None else float(times[first]),
    )


def _no_escape(
    obstacle: MovingObstacle,
    times: FloatArray,
    warned: float,
    position: FloatArray,
    velocity: FloatArray,
    acceleration: tuple[FloatArray, FloatArray],
    environment: tuple[FloatArray, FloatArray],
) -> bool:
    """Whether at some of ``times`` every corner of the reachable box ``R(t)`` from the
    state at ``warned`` lies inside the obstacle at ``t`` (module docstring)."""
    tau = (times - warned)[:, None]
    coast = position + velocity * tau
    lower = np.maximum(coast + 0.5 * tau * tau * acceleration[0], environment[0])
    upper = np.minimum(coast + 0.5 * tau * tau * acceleration[1], environment[1])
    o = obstacle.motion.translation(times)
    for k in range(times.shape[0]):
        if np.any(lower[k] > upper[k]):
            continue  # nothing reachable inside the environment: not judged
        corners = np.array(
            [[(lower[k], upper[k])[b >> a & 1][a] for a in range(3)] for b in range(8)]
        )
        sd = (corners - o[k]) @ obstacle.shape.normals.T - obstacle.shape.offsets
        if float(sd.max()) <= 0.0:
            return True
    return False


def moving_summary(
    obstacles: Sequence[MovingObstacle],
    times: FloatArray,
    positions: FloatArray,
    velocities: FloatArray,
    perception_radius: float,
    horizon_s: float,
    reference_speed: float,
    acceleration: tuple[FloatArray, FloatArray],
    environment: tuple[FloatArray, FloatArray],
) -> MovingSummary:
    """The reports of every moving obstacle (module docstring); ``horizon_s`` is ``N T``."""
    reports = [
        moving_report(
            o,
            times,
            positions,
            velocities,
            perception_radius + horizon_s * (reference_speed + o.motion.top_speed),
            acceleration,
            environment,
        )
        for o in obstacles
    ]
    collided = [r for r in reports if r.collided]
    trapped = sum(r.could_not_escape for r in collided)
    return MovingSummary(
        min_clearance_m=min((r.min_clearance_m for r in reports), default=float("inf")),
        collisions=len(collided),
        could_not_escape=trapped,
        escapable_collisions=len(collided) - trapped,
        obstacles=reports,
    )


def with_moving(summary: RunSummary, moving: MovingSummary) -> RunSummary:
    """``summary`` with its ``moving_obstacles`` figures, a collision with a moving obstacle
    counted as a collision in the verdict (named in the headline)."""
    summary = dataclasses.replace(summary, moving_obstacles=moving)
    if not moving.collisions:
        return summary
    hit = [r for r in moving.obstacles if r.collided]
    names = ", ".join(r.name for r in hit[:3]) + (", ..." if len(hit) > 3 else "")
    text = f"collided with moving {names}"
    if moving.could_not_escape:
        text += f" ({moving.could_not_escape} could not be escaped)"
    failures = list(summary.failures)
    if Verdict.COLLIDED not in failures:
        rank = [v for v in Verdict]
        failures.append(Verdict.COLLIDED)
        failures.sort(key=rank.index)
    headline = text if summary.verdict is Verdict.COMPLETE else f"{summary.verdict_message}; {text}"
    return dataclasses.replace(
        summary,
        collided=True,
        failures=failures,
        verdict=failures[0],
        verdict_message=headline,
    )
