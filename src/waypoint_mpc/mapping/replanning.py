"""Replanning the route on the map as it grows (``map.replan``, docs/unknown.md §4).

A mapped flight's route is planned before take-off on what the vehicle knew. When the map
changes **near the route** — a voxel that became occupied has its centre within the
planner's clearance plus one voxel of the route still to fly (the polyline from the
vehicle's position through the waypoints from the one it flies to) — the route is no
longer known to keep its clearance, and it is replanned with the existing planner
(:func:`waypoint_mpc.planning.plan_route`) from the vehicle's position through the user's
waypoints not yet reached, on the obstacles the controller flies (the known ones and the
map's boxes; not the frontier walls of the braking rule, which move with every scan).
Replans are **rate-limited**: at most one per ``map.replan_interval_s`` (changes that
arrive in between wait, and are judged together at the next chance), and after a replan
that found no route (the vehicle boxed in by what the map shows so far) the interval
doubles, up to 16 times, until one succeeds; the route is kept meanwhile. While a user
waypoint still to reach lies within the clearance of the map (an inspection point above a
roof, which the map's voxels over-cover) no replan is tried: no route keeps the clearance
there, and the planner's search round it is slow. The controller flies on along the new
route (``GuidanceController.replace_mission``): the rows already flown stay, the route from
its target on is the new one.

**The stall trigger** (``map.stall_replan``, :mod:`~waypoint_mpc.mapping.stall_trigger`):
when the vehicle has got no nearer the waypoint it flies to for a while, the route left is
replanned on the current map although no change came near it. If the planner returns the
route already flown (its straight legs keep the clearance: the controller, not the route,
is stuck), it is replanned once more with the clearance grown by the vehicle's stop from the
mission's speed (braking at its authority towards the target after one controller period)
and one voxel: the route then stands off the obstacle that holds the vehicle by more than
the controller needs to turn round it (docs/method.md §14.1). A route that is still the same,
or no route, keeps the route flown, and the watch starts afresh.

Each replan is recorded (time, trigger ``map-change`` or ``stall``, planner's wall time,
via-points, outcome, and for a stall the clearance planned with) for ``summary.json``'s
``map.replans``.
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
from waypoint_mpc.mapping.frontier import stopping_distance
from waypoint_mpc.mapping.stall_trigger import ProgressWatch, StallTrigger
from waypoint_mpc.planning import plan_route
from waypoint_mpc.planning.errors import NoRouteError
from waypoint_mpc.planning.planner import Route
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
        stall: the stall trigger's settings; None: replan on map changes only.
    """

    def __init__(
        self,
        user_waypoints: FloatArray,
        user_index: IntArray,
        environment: EnvironmentBox,
        clearance: float,
        resolution: float,
        interval_s: float = DEFAULT_REPLAN_INTERVAL_S,
        stall: StallTrigger | None = None,
    ) -> None:
        self.user_waypoints = np.asarray(user_waypoints, dtype=float)
        self.user_index = np.asarray(user_index, dtype=np.int64).copy()
        self.environment = environment
        self.clearance = float(clearance)
        self.near_m = self.clearance + float(resolution)
        self.interval_s = float(interval_s)
        self.resolution = float(resolution)
        self._watch = ProgressWatch(stall) if stall is not None else None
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
        """At ``t`` [s] at ``position``: replan the route left if the voxels that became
        occupied since the last look (their centres ``changed`` (m, 3) now, and those
        waiting) come near it and the rate limit allows; ``obstacles()`` gives what to plan
        on. True when the route changed."""
        if changed.shape[0]:
            self._pending.append(changed)
        progress, mission = controller.progress, controller.mission
        p = np.asarray(position, dtype=float)
        if self._watch is not None and not progress.finished:
            row = progress.target
            stalled_s = self._watch.stalled_for(t, row, mission.waypoints[row], p)
            if stalled_s > 0.0:
                self._watch.restart(t)
                self._last = t
                return self._replan_stalled(t, p, obstacles, controller, stalled_s)
        if not self._pending or t - self._last < self.interval_s * 2.0**self._failures:
            return False
        if progress.finished:
            self._pending.clear()
            return False
        route_left = np.vstack([p[None, :], mission.waypoints[progress.target :]])
        nearest = float(polyline_distances(np.vstack(self._pending), route_left).min())
        self._pending.clear()
        if nearest > self.near_m:
            return False
        self._last = t
        return self._replan(t, p, obstacles, controller, nearest)

    def _replan(
        self,
        t: float,
        p: FloatArray,
        obstacles: Callable[[], ObstacleSet],
        controller: GuidanceController,
        nearest: float,
    ) -> bool:
        started = time.perf_counter()
        target = controller.progress.target
        remaining, goals = self._goals_left(target)
        known = obstacles()
        record: dict[str, Any] = {"t_s": t, "trigger": "map-change", "nearest_change_m": nearest}
        if self._waypoint_within_clearance(known, goals, target, record, started):
            return False
        try:
            route = self._plan(p, goals, known, self.clearance)
        except NoRouteError as exc:
            record.update(outcome="no-route", reason=f"{exc.item}: {exc.reason}")
            self._failures = min(self._failures + 1, MAX_BACKOFF_DOUBLINGS)
        else:
            self._fly(route, controller, remaining, record)
        return self._close(record, started)

    def _goals_left(self, target: int) -> tuple[IntArray, FloatArray]:
        """The user waypoints still to reach with the mission flying to ``target``: their
        indices in the original mission and their positions (m, 3) [m]."""
        remaining = np.flatnonzero(self.user_index >= target)
        return remaining, self.user_waypoints[remaining]

    def _plan(
        self, p: FloatArray, goals: FloatArray, known: ObstacleSet, clearance: float
    ) -> Route:
        """The route from ``p`` through ``goals`` on ``known`` keeping ``clearance`` [m]."""
        start_and_goals = np.vstack([p[None, :], goals])
        return plan_route(start_and_goals, known, self.environment, clearance, corridors=False)

    def _waypoint_within_clearance(
        self,
        known: ObstacleSet,
        goals: FloatArray,
        target: int,
        record: dict[str, Any],
        started: float,
    ) -> bool:
        """Whether a user waypoint still to reach lies within the clearance of the map (the
        first time for a target, recorded as ``kept``)."""
        if _within(known, goals, self.clearance):
            # A user waypoint within the clearance of the map (an inspection point above a
            # roof the map over-covers): no route keeps the clearance there, and the
            # planner's search round it is slow; the controller flies on as it is.
            if target not in self._skipped:
                self._skipped.add(target)
                record.update(outcome="kept", reason="a user waypoint within the clearance")
                record["planning_time_s"] = time.perf_counter() - started
                self._records.append(record)
            return True
        return False

    def _replan_stalled(
        self,
        t: float,
        p: FloatArray,
        obstacles: Callable[[], ObstacleSet],
        controller: GuidanceController,
        stalled_s: float,
    ) -> bool:
        """The stall trigger's replan (module docstring): the route left at the planner's
        clearance, and where that is the route flown, at the clearance grown by the stop."""
        started = time.perf_counter()
        mission, target = controller.mission, controller.progress.target
        remaining, goals = self._goals_left(target)
        known = obstacles()
        record: dict[str, Any] = {"t_s": t, "trigger": "stall", "stalled_s": stalled_s}
        if self._waypoint_within_clearance(known, goals, target, record, started):
            return False
        route_left = mission.waypoints[target:]
        record.update(outcome="kept", reason="the planner returned the route flown")
        for clearance in (self.clearance, self.clearance + self._stall_margin(p, controller)):
            try:
                route = self._plan(p, goals, known, clearance)
            except NoRouteError as exc:
                record.update(outcome="no-route", reason=f"{exc.item}: {exc.reason}")
                break
            planned = np.asarray(route.waypoints)[1:]
            if planned.shape != route_left.shape or not np.allclose(planned, route_left):
                record.pop("reason")
                record["clearance_m"] = clearance
                self._fly(route, controller, remaining, record)
                break
        return self._close(record, started)

    def _stall_margin(self, p: FloatArray, controller: GuidanceController) -> float:
        """[m] what a stall adds to the clearance: the stop from the mission's speed at the
        braking authority against the direction to the target, after one controller period,
        and one voxel (docs/method.md §14.1)."""
        mission = controller.mission
        gap = mission.waypoints[controller.progress.target] - p
        norm = float(np.linalg.norm(gap))
        direction = gap / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        deceleration = controller.braking_box.authority(-direction)
        stop = stopping_distance(mission.speed, deceleration, controller.config.period)
        return stop + self.resolution

    def _fly(
        self,
        route: Route,
        controller: GuidanceController,
        remaining: IntArray,
        record: dict[str, Any],
    ) -> None:
        """Hand the controller ``route`` (from the vehicle's position) as the route left."""
        mission, target = controller.mission, controller.progress.target
        waypoints = np.vstack([mission.waypoints[:target], np.asarray(route.waypoints)[1:]])
        rows = target - 1 + np.asarray(route.user_index[1:], dtype=np.int64)
        self.user_index = np.concatenate([self.user_index[: remaining[0]], rows])
        controller.replace_mission(Mission(waypoints, mission.speed, mission.detection_radius))
        record.update(outcome="replanned", via_points=int(route.via_points.shape[0]))
        self._failures = 0

    def _close(self, record: dict[str, Any], started: float) -> bool:
        """Record a replan tried; True when the route changed."""
        elapsed = time.perf_counter() - started
        self.replanning_s += elapsed
        record["planning_time_s"] = elapsed
        self._records.append(record)
        return record["outcome"] == "replanned"

    def records(self) -> tuple[dict[str, Any], ...]:
        return tuple(self._records)


def _within(obstacles: ObstacleSet, points: FloatArray, distance: float) -> bool:
    """Whether some obstacle lies within ``distance`` [m] of some point (boxes first
    screened by their bounds grown by ``distance``)."""
    if not len(obstacles) or not points.shape[0]:
        return False
    lo, hi = obstacles.lower - distance, obstacles.upper + distance
    for q in points:
        near = np.flatnonzero(np.all((q >= lo) & (q <= hi), axis=1))
        if any(obstacles[int(k)].distance(q) < distance for k in near):
            return True
    return False
