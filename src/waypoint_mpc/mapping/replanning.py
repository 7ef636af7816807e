"""Replanning the route on the map as it grows (``map.replan``, docs/unknown.md §4).

A mapped flight's route is planned before take-off on what the vehicle knew. When the map
changes **near the route** — a voxel that became occupied reaches within the planner's
clearance of the route of the current leg (from the vehicle's position through the via-points
to the next user waypoint: its centre nearer than the clearance less half a voxel) — that
leg no longer keeps its clearance, and it is replanned with the existing planner
(:func:`waypoint_mpc.planning.plan_route`) from the vehicle's position to that user
waypoint, on the obstacles the controller flies (the known ones and the map's boxes; not
the frontier walls of the braking rule, which move with every scan; nor a box that holds
the vehicle, which over-covers its obstacle by up to a voxel). A leg whose user waypoint
lies within the clearance of the map (an inspection point above a roof) is not replanned:
no route keeps the clearance there, and the controller flies it as before. Changes near
a later leg wait until it is the current one. Replans are **rate-limited**: at most one per
``map.replan_interval_s`` (changes that arrive in between wait, and are judged together at
the next chance), and after a replan that found no route (the vehicle boxed in by what the
map shows so far) the interval doubles, up to 16 times, until one succeeds; the route is
kept meanwhile. The controller flies on along the new route
(``GuidanceController.replace_mission``): the rows already flown stay, the leg's via-points
are the new ones, the rows from its user waypoint on are as before. Only the current leg
is replanned because a replan's cost grows with the obstacles between its waypoints.

Each replan is recorded (time, planner's wall time, via-points, outcome) for
``summary.json``'s ``map.replans``.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.planning import plan_route
from waypoint_mpc.planning.errors import NoRouteError
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_REPLAN_INTERVAL_S = 1.0
"""[s] at most one replan this often by default."""

MAX_BACKOFF_DOUBLINGS = 4
"""After a replan that found no route the interval doubles, up to 16 times the interval."""


def polyline_distances(points: FloatArray, polyline: FloatArray) -> FloatArray:
    """The distance [m] of each point (m, 3) to the polyline (k, 3), k >= 1."""
    if polyline.shape[0] == 1:
        return np.asarray(np.linalg.norm(points - polyline[0], axis=1))
    best = np.full(points.shape[0], np.inf)
    for a, b in itertools.pairwise(polyline):
        ab = b - a
        length2 = float(ab @ ab)
        t = np.zeros(points.shape[0]) if length2 == 0 else (points - a) @ ab / length2
        foot = a + np.clip(t, 0.0, 1.0)[:, None] * ab
        best = np.minimum(best, np.linalg.norm(points - foot, axis=1))
    return best


class RouteReplanner:
    """Replan the route when the map changes near it (module docstring).

    Args:
        user_waypoints: the user's waypoints [m] (q, 3).
        user_index: the row of each in the mission flown (q,).
        environment: the flight volume.
        clearance: the planner's clearance [m].
        resolution: the map's voxel edge [m] ("near" is within clearance plus one voxel).
        interval_s: at most one replan this often [s].
    """

    def __init__(
        self,
        user_waypoints: FloatArray,
        user_index: IntArray,
        environment: EnvironmentBox,
        clearance: float,
        resolution: float,
        interval_s: float = DEFAULT_REPLAN_INTERVAL_S,
    ) -> None:
        self.user_waypoints = np.asarray(user_waypoints, dtype=float)
        self.user_index = np.asarray(user_index, dtype=np.int64).copy()
        self.environment = environment
        self.clearance = float(clearance)
        # A voxel centre nearer than this to the route: its voxel reaches into the clearance.
        self.near_m = max(self.clearance - 0.5 * float(resolution), 0.0)
        self.interval_s = float(interval_s)
        self.replanning_s = 0.0
        self._pending: list[FloatArray] = []
        self._last = -np.inf
        self._failures = 0
        self._skipped: set[int] = set()
        self._records: list[dict[str, Any]] = []

    def consider(
        self,
        t: float,
        position: FloatArray,
        obstacles: Callable[[], ObstacleSet],
        changed: FloatArray,
        controller: GuidanceController,
    ) -> bool:
        """At ``t`` [s] at ``position``: replan the leg to the next user waypoint if the
        voxels that became occupied since the last look (their centres ``changed`` (m, 3)
        now, and those waiting) come within the clearance of its route and the rate limit
        allows; ``obstacles()`` gives what to plan on. True when the route changed."""
        if changed.shape[0]:
            self._pending.append(changed)
        if not self._pending or t - self._last < self.interval_s * 2.0**self._failures:
            return False
        progress, mission = controller.progress, controller.mission
        if progress.finished:
            self._pending.clear()
            return False
        target = progress.target
        following = self.user_index[self.user_index >= target]
        if following.shape[0] == 0:
            self._pending.clear()
            return False
        p = np.asarray(position, dtype=float)
        leg_end = int(following[0])
        leg = np.vstack([p[None, :], mission.waypoints[target : leg_end + 1]])
        rest = mission.waypoints[leg_end:]
        pending = np.vstack(self._pending)
        nearest = polyline_distances(pending, leg)
        # Changes near the legs after this one wait for their leg; the others are dropped.
        later = polyline_distances(pending, rest) <= self.near_m if rest.shape[0] else None
        keep = ~(nearest <= self.near_m) & (later if later is not None else False)
        self._pending = [pending[keep]] if bool(np.any(keep)) else []
        if not bool(np.any(nearest <= self.near_m)):
            return False
        self._last = t
        return self._replan(t, p, obstacles, controller, float(nearest.min()), leg_end)

    def _replan(
        self,
        t: float,
        p: FloatArray,
        obstacles: Callable[[], ObstacleSet],
        controller: GuidanceController,
        nearest: float,
        leg_end: int,
    ) -> bool:
        started = time.perf_counter()
        mission, target = controller.mission, controller.progress.target
        goal = mission.waypoints[leg_end]
        # A map box over-covers its obstacle by up to a voxel: one that holds the vehicle or
        # the user's waypoint (an inspection point just above a roof) is left out of the
        # plan (the controller still flies it), or the planner would refuse the leg.
        known = obstacles()
        keep = [
            k for k in range(len(known)) if not (known[k].contains(p) or known[k].contains(goal))
        ]
        record: dict[str, Any] = {"t_s": t, "nearest_change_m": nearest}
        try:
            route = plan_route(
                np.vstack([p[None, :], goal[None, :]]),
                ObstacleSet.from_polytopes([known[k] for k in keep]),
                self.environment,
                self.clearance,
                corridors=False,
            )
        except NoRouteError as exc:
            record.update(outcome="no-route", reason=f"{exc.item}: {exc.reason}")
            self._failures = min(self._failures + 1, MAX_BACKOFF_DOUBLINGS)
        else:
            via = np.asarray(route.waypoints)[1:-1]
            waypoints = np.vstack([mission.waypoints[:target], via, mission.waypoints[leg_end:]])
            shift = target + via.shape[0] - leg_end
            later = self.user_index >= leg_end
            self.user_index = np.where(later, self.user_index + shift, self.user_index)
            controller.replace_mission(Mission(waypoints, mission.speed, mission.detection_radius))
            record.update(outcome="replanned", via_points=int(via.shape[0]))
            self._failures = 0
        elapsed = time.perf_counter() - started
        self.replanning_s += elapsed
        record["planning_time_s"] = elapsed
        self._records.append(record)
        return record["outcome"] == "replanned"

    def records(self) -> tuple[dict[str, Any], ...]:
        return tuple(self._records)
