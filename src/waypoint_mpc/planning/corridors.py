"""Safe flight corridors: one convex free region around each route leg (DecompUtil style).

For a leg ``[a, b]`` the corridor (a :class:`~waypoint_mpc.world.corridor.Corridor`, the one
type the controller flies too) is the :class:`~waypoint_mpc.world.halfspaces.HalfSpaces`
``{x : A x <= b}`` (unit rows), the intersection of

- the leg's bounding box grown by ``radius`` on every side, cut to the environment box
  shrunk by ``e = min(c, s_env - mu)`` (``s_env``: how far the leg stays inside the box);
- for each obstacle ``P`` near the box, taken nearest first, one half-space separating it
  from the leg: with ``(x*, y*)`` the closest pair between leg and ``P`` (exact,
  :func:`geometry.segment_polytope_distance`), ``d = |x* - y*|`` and ``n = (x* - y*) / d``,
  the half-space ``n . x >= n . y* + s`` with ``s = min(c, d - mu)``. The plane through
  ``y*`` with normal ``n`` supports ``P`` (``P`` lies in ``n . y <= n . y*``), so every
  point of the half-space is at least ``s`` from ``P``; it is pushed towards the leg by
  ``s``, as far as the clearance asks and never closer than ``mu`` to the leg (the leg lies
  in ``n . x >= n . x* = n . y* + d``). An obstacle already kept ``s`` away by an earlier
  half-space (all its vertices ``s`` beyond it) adds none, which keeps the region large.

Guarantees (up to rounding): the leg lies inside, every point of it at least ``min(mu,
d/2)`` from the boundary (``mu`` = ``margin``, 1 mm by default, is shrunk to ``d/2`` for
a leg nearer than ``2 mu``); every point of the corridor is at least ``min(c, d_P - mu)``
from each obstacle ``P`` (``d_P``: the leg's distance to it), hence at least ``c - mu`` from
every obstacle for a leg that keeps the clearance ``c``, and inside the environment box
shrunk by ``min(c, s_env - mu)``. The corridor is generally not the largest such region.
:func:`check_corridor` verifies a corridor independently (linear and quadratic programmes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.planning.geometry import (
    obstacle_edges,
    point_environment_slack,
    segment_polytope_distance,
)
from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.obstacle_set import as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

DEFAULT_MARGIN = 1e-3
"""[m] ``mu``: how far inside its corridor a leg stays at least."""


def near_obstacles(
    obstacles: Sequence[Polytope], lower: FloatArray, upper: FloatArray, reach: float
) -> NDArray[np.int64]:
    """Indices (ascending) of the obstacles whose bounding box comes within ``reach`` [m]
    of the box ``[lower, upper]`` on every axis: a superset of those within ``reach`` of
    it, found by the obstacles' grid (stacked once when ``obstacles`` is a plain list)."""
    grow = max(float(reach), 0.0)
    return as_obstacle_set(obstacles).near_box(
        np.asarray(lower, dtype=float) - grow, np.asarray(upper, dtype=float) + grow
    )


def build_corridor(
    start: ArrayLike,
    end: ArrayLike,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox,
    clearance: float,
    *,
    radius: float,
    margin: float = DEFAULT_MARGIN,
    candidates: Sequence[int] | None = None,
    edges_of: Callable[[int], tuple[FloatArray, FloatArray]] | None = None,
) -> Corridor:
    """The corridor of the leg ``start -> end`` ((3,) each, [m]); see the module docstring.

    Args:
        obstacles: every obstacle; ``candidates`` may restrict the search to the indices of
            those whose bounding box comes within ``clearance`` of the leg's box grown by
            ``radius`` (the others are that far from the corridor anyway).
        clearance: ``c`` [m], the distance the corridor keeps from obstacles where the leg
            allows it.
        radius: [m] how far the corridor may extend beyond the leg's bounding box.
        margin: ``mu`` [m], how far inside the corridor the leg stays at least.
        edges_of: obstacle ``k``'s edges (:func:`geometry.obstacle_edges`), cached by the
            caller (the planner's scene); computed here when None.
    """
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    lower = np.asarray(environment.lower, dtype=float)
    upper = np.asarray(environment.upper, dtype=float)
    env_slack = min(
        point_environment_slack(a, lower, upper), point_environment_slack(b, lower, upper)
    )
    if env_slack <= 0.0:
        raise GeometryError("corridor", env_slack, "the leg leaves the environment box")
    shrink = min(clearance, env_slack - min(margin, 0.5 * env_slack))
    box_lo = np.maximum(np.minimum(a, b) - radius, lower + shrink)
    box_hi = np.minimum(np.maximum(a, b) + radius, upper - shrink)
    eye = np.eye(3)
    rows: list[FloatArray] = [eye[i] for i in range(3)] + [-eye[i] for i in range(3)]
    offsets: list[float] = [float(box_hi[i]) for i in range(3)] + [
        float(-box_lo[i]) for i in range(3)
    ]
    indices = (
        near_obstacles(obstacles, box_lo, box_hi, clearance) if candidates is None else candidates
    )
    near: list[tuple[float, int, FloatArray, FloatArray]] = []
    for k in indices:
        obstacle = obstacles[k]
        gap = np.maximum(
            obstacle.vertices.min(axis=0) - box_hi, box_lo - obstacle.vertices.max(axis=0)
        )
        if float(np.linalg.norm(np.maximum(gap, 0.0))) >= clearance:
            continue  # at least c from the box, so from the corridor: nothing to add
        edges = edges_of(int(k)) if edges_of is not None else obstacle_edges(obstacle)
        closest = segment_polytope_distance(a, b, obstacle, edges)
        if closest.distance <= 0.0:
            raise GeometryError(
                f"corridor, {obstacle.name}", 0.0, "the leg touches the obstacle: no corridor"
            )
        near.append((closest.distance, int(k), closest.on_segment, closest.on_polytope))
    near.sort(key=lambda item: (item[0], item[1]))
    kept = clearance
    for distance, k, x_star, y_star in near:
        s = min(clearance, distance - min(margin, 0.5 * distance))
        vertices = obstacles[k].vertices
        A_now = np.array(rows)
        b_now = np.array(offsets)
        beyond = (vertices @ A_now.T - b_now[None, :]).min(axis=0)
        if np.any(beyond >= s):
            kept = min(kept, s)
            continue  # an earlier half-space already keeps this obstacle s away
        n = (x_star - y_star) / distance
        rows.append(-n)
        offsets.append(-(float(n @ y_star) + s))
        kept = min(kept, s)
    # Each row divided by its length once more: the rows the controller flies (bit for
    # bit what it flew when it scaled the planner's raw rows itself).
    return Corridor(
        halfspaces=HalfSpaces.normalised(np.array(rows), np.array(offsets), name="corridor"),
        start=a,
        end=b,
        clearance=float(kept),
    )


@dataclass(frozen=True, slots=True)
class CorridorCheck:
    """What :func:`check_corridor` found.

    Attributes:
        leg_slack_m: how far inside the corridor the leg stays at least [m] (> 0: inside).
        distances_m: exact distance [m] from the corridor to each obstacle checked, by
            obstacle index (obstacles whose bounding box is farther than ``min_distance``
            from the corridor's are left out: they cannot be nearer).
        min_distance: the distance [m] the corridor had to keep from every obstacle.
        problems: what is wrong, one sentence each; empty if the corridor is good.
    """

    leg_slack_m: float
    distances_m: dict[int, float]
    min_distance: float
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


def polytope_distance(vertices_p: FloatArray, vertices_q: FloatArray) -> float:
    """Exact distance [m] between two convex polytopes given by their vertices, 0 if they
    meet: the distance from the origin to their Minkowski difference ``P - Q``, a convex
    hull whose projection is an exact small QP (:meth:`Polytope.distance`)."""
    diff = (vertices_p[:, None, :] - vertices_q[None, :, :]).reshape(-1, 3)
    hull = Polytope.from_vertices(diff, name="difference")
    return hull.distance(np.zeros(3))


def check_corridor(
    corridor: Corridor,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox | None = None,
    min_distance: float = 0.0,
) -> CorridorCheck:
    """Check that ``corridor`` contains its leg, stays in ``environment`` (when given) and
    keeps at least ``min_distance`` [m] from every obstacle (0: misses their interiors).

    Independent of how the corridor was built: the leg by its endpoints (the corridor is
    convex), the obstacles by the exact polytope-to-polytope distance of
    :func:`polytope_distance` over the corridor's vertices.
    """
    problems: list[str] = []
    slack = float(corridor.slack(np.vstack([corridor.start, corridor.end])).min())
    if slack <= 0.0:
        problems.append(f"the leg leaves the corridor (slack {slack:.3g} m)")
        return CorridorCheck(slack, {}, min_distance, tuple(problems))
    vertices = corridor.vertices()
    if environment is not None:
        outside = np.maximum(environment.lower - vertices, vertices - environment.upper).max()
        if outside > 1e-9:
            problems.append(f"the corridor leaves the environment box by {outside:.3g} m")
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    distances: dict[int, float] = {}
    for k in near_obstacles(obstacles, lo, hi, min_distance).tolist():
        obstacle = obstacles[k]
        gap = np.maximum(obstacle.vertices.min(axis=0) - hi, lo - obstacle.vertices.max(axis=0))
        if float(np.linalg.norm(np.maximum(gap, 0.0))) > min_distance:
            continue
        d = polytope_distance(vertices, np.asarray(obstacle.vertices))
        distances[k] = d
        if d < min_distance - 1e-9 or (d <= 0.0 and min_distance <= 0.0):
            problems.append(
                f"obstacles.{k} ({obstacle.name}) is {d:.6g} m from the corridor "
                f"(at least {min_distance:.6g} m required)"
            )
    return CorridorCheck(slack, distances, min_distance, tuple(problems))
