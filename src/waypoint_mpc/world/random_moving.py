"""Seeded random moving obstacles for a random world's mission (docs/moving.md §6).

:func:`random_moving_obstacles` draws from its own stream, ``numpy.random.Generator(PCG64(
[seed, 21]))`` (so the static world of ``random_worlds.random_world`` with the same seed is
unchanged), in this order:

1. **Number** ``n``: an integer uniform in ``n_moving = (lo, hi)``, both included.
2. **Each obstacle** ``j`` (``L = min(X, Y)`` of the environment):

   - its shape, a box about its reference point with half extents uniform in ``[0.01,
     0.03] L`` on each axis (1.2 to 3.6 m sides in the default 60 m world);
   - its speed ``u`` uniform in ``[0.25, 1] top_speed``;
   - a crossing point ``C`` on a leg: the leg uniform over the mission's legs, ``C = w_i +
     s (w_(i+1) - w_i)``, ``s`` uniform in ``[0.2, 0.8]``;
   - its motion, with probability 1/2 each: a **patrol**, back and forth at ``u`` through
     ``C`` along a horizontal direction uniform in angle, between ``C -+ h d`` (``h`` uniform
     in ``[0.15, 0.35] L``, both ends clipped into the environment shrunk by ``margin``),
     starting at a point uniform along it, as a timed path covering ``duration`` seconds;
     or an **orbit** through ``C``: radius uniform in ``[0.05, 0.15] L``, centre ``C``
     less the radius along a direction uniform in angle, period ``2 pi r / u``, clockwise
     with probability 1/2, starting at a phase uniform in ``[0, 360)`` deg;
   - redrawn (from its shape, at most 100 times, then left out) while it comes within
     ``margin`` of the mission's first waypoint at t = 0 (it would start on the vehicle),
     or while clipping leaves a patrol shorter than ``h``.

Every obstacle is named ``f"moving-{j}"`` and predicted at constant velocity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.motion import CircularOrbit, MovingObstacle, PiecewiseLinear
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

STREAM = 21
"""The second word of the moving obstacles' seed, ``PCG64([seed, STREAM])``."""

_TRIES = 100


def _patrol(
    rng: np.random.Generator,
    centre: FloatArray,
    speed: float,
    span: float,
    environment: EnvironmentBox,
    margin: float,
    duration: float,
) -> PiecewiseLinear | None:
    """The patrol, or None when clipping leaves it shorter than ``span`` (redrawn)."""
    angle = rng.uniform(0.0, 2.0 * math.pi)
    d = np.array([math.cos(angle), math.sin(angle), 0.0])
    lo, hi = environment.lower + margin, environment.upper - margin
    a = np.clip(centre - span * d, lo, hi)
    b = np.clip(centre + span * d, lo, hi)
    length = float(np.linalg.norm(b - a))
    if length < span:
        return None
    start = a + rng.uniform(0.0, 1.0) * (b - a)
    points, times = [start], [0.0]
    ends = (b, a)
    k = 0
    while times[-1] < duration:
        nxt = ends[k % 2]
        step = float(np.linalg.norm(nxt - points[-1]))
        times.append(times[-1] + max(step, 1e-3 * length) / speed)
        points.append(nxt)
        k += 1
    return PiecewiseLinear(np.array(times), np.array(points))


def _orbit(rng: np.random.Generator, through: FloatArray, speed: float, L: float) -> CircularOrbit:
    radius = rng.uniform(0.05, 0.15) * L
    angle = rng.uniform(0.0, 2.0 * math.pi)
    centre = through - radius * np.array([math.cos(angle), math.sin(angle), 0.0])
    period = 2.0 * math.pi * radius / speed
    clockwise = rng.uniform() < 0.5
    phase = math.radians(rng.uniform(0.0, 360.0))
    return CircularOrbit(centre, radius, -period if clockwise else period, phase)


def random_moving_obstacles(
    seed: int,
    waypoints: FloatArray,
    environment: EnvironmentBox,
    *,
    n_moving: tuple[int, int] = (10, 10),
    top_speed: float = 1.5,
    margin: float = 1.5,
    duration: float = 600.0,
) -> tuple[MovingObstacle, ...]:
    """Moving obstacles crossing the legs of ``waypoints`` (q, 3) [m] in ``environment``,
    deterministic per ``seed`` (module docstring): ``top_speed`` [m/s] their fastest,
    ``margin`` [m] their least distance from the first waypoint at t = 0, ``duration`` [s]
    what a patrol's path covers (held at its last point after)."""
    lo_n, hi_n = n_moving
    if not 0 <= lo_n <= hi_n:
        raise ConfigError("random_moving.n_moving", n_moving, "need 0 <= lo <= hi")
    if not (math.isfinite(top_speed) and top_speed > 0.0):
        raise ConfigError("random_moving.top_speed", top_speed, "must be > 0 [m/s]")
    w = np.asarray(waypoints, dtype=float)
    rng = np.random.Generator(np.random.PCG64([seed, STREAM]))
    n = int(rng.integers(lo_n, hi_n + 1))
    dims = environment.upper - environment.lower
    L = float(min(dims[0], dims[1]))
    out: list[MovingObstacle] = []
    for j in range(n):
        for _ in range(_TRIES):
            half = rng.uniform(0.01, 0.03, size=3) * L
            shape = Polytope.from_box(-half, half, name=f"moving-{j}")
            speed = rng.uniform(0.25, 1.0) * top_speed
            leg = int(rng.integers(w.shape[0] - 1))
            through = w[leg] + rng.uniform(0.2, 0.8) * (w[leg + 1] - w[leg])
            if rng.uniform() < 0.5:
                span = rng.uniform(0.15, 0.35) * L
                patrol = _patrol(rng, through, speed, span, environment, margin, duration)
                if patrol is None:
                    continue
                motion: PiecewiseLinear | CircularOrbit = patrol
            else:
                motion = _orbit(rng, through, speed, L)
            obstacle = MovingObstacle(shape, motion, f"moving-{j}")
            if obstacle.distances([0.0], w[:1])[0] >= margin:
                out.append(obstacle)
                break
    return tuple(out)


def moving_obstacle_sections(obstacles: Sequence[MovingObstacle]) -> list[dict[str, object]]:
    """``obstacles`` as the scenario's ``moving_obstacles`` entries (boxes, paths, orbits)."""
    out: list[dict[str, object]] = []
    for o in obstacles:
        assert o.shape.box_bounds is not None
        lo, hi = o.shape.box_bounds
        entry: dict[str, object] = {
            "name": o.name,
            "shape": {"box": {"min": lo.tolist(), "max": hi.tolist()}},
        }
        m = o.motion
        if isinstance(m, PiecewiseLinear):
            entry["path"] = {"times": m.times.tolist(), "points": m.points.tolist()}
        elif isinstance(m, CircularOrbit):
            entry["orbit"] = {
                "centre": m.centre.tolist(),
                "radius": m.radius_m,
                "period_s": abs(m.period_s),
                "phase_deg": math.degrees(m.phase_rad),
                "clockwise": m.period_s < 0.0,
            }
        else:
            entry["constant_velocity"] = {
                "start": m.start.tolist(),
                "velocity": m.velocity_mps.tolist(),
            }
        out.append(entry)
    return out
