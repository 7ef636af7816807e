"""Seeded random missions in random worlds, for tests, sweeps and benchmarks.

:func:`random_world` draws, from ``numpy.random.Generator(PCG64(seed))`` and in this order:

1. **Environment**: the box ``[0, size]`` [m] (``size = (X, Y, Z)``, default 60 x 60 x 30);
   z = 0 is the ground.
2. **Number of obstacles** ``n``: an integer uniform in ``n_obstacles = (lo, hi)``, both
   included (default 3..15).
3. **Each obstacle** ``j``: its kind uniform over ``kinds``; ``L = min(X, Y)``; the centre's
   x, y uniform in ``[0.1, 0.9] X`` and ``[0.1, 0.9] Y``. Then:

   - ``box`` (axis-aligned): side lengths x, y uniform in ``[0.05, 0.2] L``, height uniform
     in ``[0.15, 0.6] Z``; on the ground with probability 0.6, else floating with its base
     uniform in ``[0.1, 0.4] Z``.
   - ``rotated_box``: half side lengths uniform in ``[0.025, 0.1] L`` (x, y) and
     ``[0.075, 0.3] Z`` (z); yaw uniform in ``[0, pi)``; tilted with probability 0.3 by a roll
     and a pitch each uniform in ``[-0.3, 0.3]`` rad (rotation ``Rz(yaw) Ry(pitch)
     Rx(roll)``); on the ground (lowest vertex at z = 0) with probability 0.6, else its
     centre's z uniform in ``[0.25, 0.6] Z``.
   - ``hull``: the convex hull of ``m`` points, ``m`` uniform in 6..12: a radius ``R``
     uniform in ``[0.04, 0.12] L``, per-axis stretches uniform in ``[0.6, 1.4]``, points
     ``centre + R stretch * u`` with ``u`` uniform in the unit ball; the centre's z uniform in
     ``[0.2, 0.6] Z``; a hull reaching below the ground is lifted to sit on it.

   Every obstacle is named ``f"{kind}-{j}"``. An obstacle reaching above ``0.95 Z`` is
   lowered to end there (so the ceiling never seals the world).
4. **Waypoints**: their number ``q`` uniform in ``n_waypoints`` (default 3..7); each uniform
   in the environment shrunk by ``margin`` (default 1.5 m) on every side, redrawn until it
   lies at least ``margin`` from every obstacle (exact distance) and at least
   ``min_leg`` (default ``0.2 L``) from the previous waypoint.
5. **Leg class**: ``"any"`` accepts the waypoints; ``"clear"`` requires every leg to keep
   at least ``clear_distance`` (default 1 m) from every obstacle (tested conservatively: the
   leg misses every obstacle whose face planes are offset by that distance, which implies
   the exact distance); ``"crossing"`` requires at least one leg to cross an obstacle's
   interior. Step 4 is repeated until the class holds, at most ``max_tries`` times (then a
   :class:`ConfigError` says which class could not be met and what to relax).

The obstacles are drawn once per seed (step 3 does not depend on the leg class), so the
same seed gives the same world for every leg class. Same arguments, same mission, bit for bit.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.motion import MovingObstacle
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

ObstacleKind = Literal["box", "hull", "rotated_box"]
LegClass = Literal["crossing", "clear", "any"]

KINDS: tuple[ObstacleKind, ...] = ("box", "hull", "rotated_box")
_WAYPOINT_TRIES = 2000
"""Draws per waypoint before the set is given up (a world packed with obstacles)."""


@dataclass(frozen=True, slots=True, eq=False)
class RandomMission:
    """A random world and a mission in it.

    Attributes:
        seed: the seed that made it.
        environment: the flight volume ``[0, size]`` [m].
        obstacles: the obstacles, named ``f"{kind}-{j}"``.
        waypoints: the mission's waypoints [m] (q, 3), read-only.
        crossing_legs: indices ``i`` of the legs ``w_i -> w_{i+1}`` that cross an obstacle.
        leg_class: the class the waypoints were drawn for.
        tries: how many waypoint sets were drawn until the class held.
        moving: moving obstacles crossing its legs (``world.random_moving``; none unless
            drawn for it, e.g. by the sweeps' ``worlds.n_moving``).
    """

    seed: int
    environment: EnvironmentBox
    obstacles: tuple[Polytope, ...]
    waypoints: FloatArray
    crossing_legs: tuple[int, ...]
    leg_class: LegClass
    tries: int
    moving: tuple[MovingObstacle, ...] = ()


def _rotation(yaw: float, pitch: float, roll: float) -> FloatArray:
    cz, sz = np.cos(yaw), np.sin(yaw)
    cy, sy = np.cos(pitch), np.sin(pitch)
    cx, sx = np.cos(roll), np.sin(roll)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return Rz @ Ry @ Rx


def _fit_height(points: FloatArray, top: float) -> FloatArray:
    """Lift points below the ground onto it and lower points above ``top`` to it (as a
    rigid shift; a body taller than ``top`` is squashed vertically to fit)."""
    out = points.copy()
    if out[:, 2].min() < 0.0:
        out[:, 2] -= out[:, 2].min()
    if out[:, 2].max() > top:
        low = out[:, 2].min()
        height = out[:, 2].max() - low
        if height > top:
            out[:, 2] = (out[:, 2] - low) * (top / height)
        else:
            out[:, 2] -= out[:, 2].max() - top
    return out


def _draw_obstacle(
    rng: np.random.Generator, kind: ObstacleKind, j: int, size: FloatArray
) -> Polytope:
    X, Y, Z = (float(v) for v in size)
    L = min(X, Y)
    cx = rng.uniform(0.1, 0.9) * X
    cy = rng.uniform(0.1, 0.9) * Y
    name = f"{kind}-{j}"
    top = 0.95 * Z
    if kind == "box":
        sx, sy = rng.uniform(0.05, 0.2, size=2) * L
        height = rng.uniform(0.15, 0.6) * Z
        base = 0.0 if rng.uniform() < 0.6 else rng.uniform(0.1, 0.4) * Z
        lo = np.array([cx - sx / 2, cy - sy / 2, base])
        hi = np.array([cx + sx / 2, cy + sy / 2, min(base + height, top)])
        return Polytope.from_box(lo, hi, name=name)
    if kind == "rotated_box":
        half = np.array(
            [rng.uniform(0.025, 0.1) * L, rng.uniform(0.025, 0.1) * L, rng.uniform(0.075, 0.3) * Z]
        )
        yaw = rng.uniform(0.0, np.pi)
        roll = pitch = 0.0
        if rng.uniform() < 0.3:
            roll, pitch = rng.uniform(-0.3, 0.3, size=2)
        on_ground = rng.uniform() < 0.6
        cz = rng.uniform(0.25, 0.6) * Z
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        corners = (signs * half) @ _rotation(yaw, float(pitch), float(roll)).T
        corners += np.array([cx, cy, cz])
        if on_ground:
            corners[:, 2] -= corners[:, 2].min()
        return Polytope.from_vertices(_fit_height(corners, top), name=name)
    m = int(rng.integers(6, 13))
    radius = rng.uniform(0.04, 0.12) * L
    stretch = rng.uniform(0.6, 1.4, size=3)
    cz = rng.uniform(0.2, 0.6) * Z
    directions = rng.standard_normal((m, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(size=m) ** (1.0 / 3.0)  # uniform in the ball
    points = np.array([cx, cy, cz]) + radius * stretch * directions * radii[:, None]
    return Polytope.from_vertices(_fit_height(points, top), name=name)


def _segment_enters(a: FloatArray, b: FloatArray, normals: FloatArray, offsets: FloatArray) -> bool:
    """Does ``a -> b`` enter the interior of ``{x : normals x <= offsets}`` (Cyrus-Beck)?"""
    d = b - a
    num = offsets - normals @ a
    den = normals @ d
    t0, t1 = 0.0, 1.0
    for n_i, d_i in zip(num.tolist(), den.tolist(), strict=True):
        if d_i == 0.0:
            if n_i <= 0.0:
                return False
        elif d_i > 0.0:
            t1 = min(t1, n_i / d_i)
        else:
            t0 = max(t0, n_i / d_i)
        if t0 >= t1:
            return False
    return True


def random_world(
    seed: int,
    *,
    size: Sequence[float] = (60.0, 60.0, 30.0),
    n_obstacles: tuple[int, int] = (3, 15),
    kinds: Sequence[ObstacleKind] = KINDS,
    n_waypoints: tuple[int, int] = (3, 7),
    leg_class: LegClass = "crossing",
    margin: float = 1.5,
    clear_distance: float = 1.0,
    min_leg: float | None = None,
    max_tries: int = 200,
) -> RandomMission:
    """A random mission in a random world, deterministic per ``seed``.

    The distribution is spelled out in the module docstring. ``size`` [m] (3,),
    ``n_obstacles`` and ``n_waypoints`` are inclusive ranges, ``margin`` [m] is the least
    distance of every waypoint from the obstacles and the box faces, ``clear_distance`` [m]
    what ``"clear"`` legs keep, ``min_leg`` [m] the least leg length (default ``0.2 min(X,
    Y)``), ``max_tries`` the waypoint sets drawn at most.

    Raises:
        ConfigError: a malformed argument, or no waypoint set met the leg class.
    """
    dims = np.asarray(size, dtype=float)
    if dims.shape != (3,) or not np.all(np.isfinite(dims)) or np.any(dims <= 2.0 * margin):
        raise ConfigError("random_world.size", tuple(size), "must be 3 lengths > 2 margin [m]")
    for field, (lo, hi), least in (
        ("n_obstacles", n_obstacles, 0),
        ("n_waypoints", n_waypoints, 2),
    ):
        if not (least <= lo <= hi):
            raise ConfigError(f"random_world.{field}", (lo, hi), f"need {least} <= lo <= hi")
    unknown = set(kinds) - set(KINDS)
    if not kinds or unknown:
        raise ConfigError("random_world.kinds", tuple(kinds), f"choose among {KINDS}")
    if leg_class not in ("crossing", "clear", "any"):
        raise ConfigError("random_world.leg_class", leg_class, "crossing, clear or any")
    rng = np.random.Generator(np.random.PCG64(seed))
    environment = EnvironmentBox(np.zeros(3), dims)
    n = int(rng.integers(n_obstacles[0], n_obstacles[1] + 1))
    obstacles = tuple(
        _draw_obstacle(rng, kinds[int(rng.integers(len(kinds)))], j, dims) for j in range(n)
    )
    least_leg = 0.2 * float(min(dims[0], dims[1])) if min_leg is None else float(min_leg)
    inflated = [(p.normals, p.offsets + clear_distance) for p in obstacles]
    for attempt in range(1, max_tries + 1):
        q = int(rng.integers(n_waypoints[0], n_waypoints[1] + 1))
        waypoints = _draw_waypoints(rng, q, obstacles, dims, margin, least_leg)
        if waypoints is None:
            continue
        legs = list(itertools.pairwise(waypoints))
        crossing = tuple(
            i
            for i, (a, b) in enumerate(legs)
            if any(_segment_enters(a, b, p.normals, p.offsets) for p in obstacles)
        )
        if leg_class == "crossing" and not crossing:
            continue
        if leg_class == "clear" and any(
            _segment_enters(a, b, normals, offsets)
            for a, b in legs
            for normals, offsets in inflated
        ):
            continue
        waypoints.setflags(write=False)
        return RandomMission(seed, environment, obstacles, waypoints, crossing, leg_class, attempt)
    raise ConfigError(
        "random_world.leg_class",
        leg_class,
        f"no waypoint set met the class in {max_tries} tries (seed {seed}, {n} obstacles): "
        "raise max_tries, use fewer obstacles or a larger world, or relax the class",
    )


def _draw_waypoints(
    rng: np.random.Generator,
    q: int,
    obstacles: Sequence[Polytope],
    dims: FloatArray,
    margin: float,
    least_leg: float,
) -> FloatArray | None:
    points: list[FloatArray] = []
    for _ in range(q):
        for _ in range(_WAYPOINT_TRIES):
            w = rng.uniform(margin, dims - margin)
            if points and float(np.linalg.norm(w - points[-1])) < least_leg:
                continue
            if all(p.distance(w) >= margin for p in obstacles):
                points.append(w)
                break
        else:
            return None
    return np.array(points)
