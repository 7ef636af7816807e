"""Flying with a map built as the vehicle flies (docs/unknown.md §4).

:class:`OnlineMapper` is what the simulation calls once a controller period: at the range
sensor's rate it scans the true world from the vehicle's position, adds the scan to the
:class:`~waypoint_mpc.mapping.occupancy.VoxelMap`, and when voxels became occupied hands the
controller its new obstacle set: the user's known obstacles (``map.mode: partial``) and the
map's boxes (``GuidanceController.replace_obstacles``, which keeps the controller's progress,
last plan and solver warm start). The time it spends sensing and mapping is measured apart
from the controller's.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.mapping.frontier import Frontier, measure_frontier, stopping_distance
from waypoint_mpc.mapping.occupancy import VoxelMap
from waypoint_mpc.mapping.pointing import Gimbal, SensorMount, SensorPointing
from waypoint_mpc.mapping.range_sensors import RangeSensor, RangeSensorModel, Scan
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.raycast import RayCaster

FloatArray = NDArray[np.float64]

MAX_LOGGED_POINTS = 20_000
"""The returns kept for the report's picture: every scan's, thinned evenly to this many."""

LOGGED_POINTS_PER_SCAN = 500
"""The returns kept for the report's picture from each scan (evenly thinned)."""


class ReturnsLog:
    """The range returns kept for the report (docs/unknown.md §5): each scan's thinned
    evenly to :data:`LOGGED_POINTS_PER_SCAN`, each with its scan's time, and the flight's
    thinned evenly to :data:`MAX_LOGGED_POINTS`; a return's time is a column of its row, so
    both thinnings keep the times with their points."""

    def __init__(self) -> None:
        self._scans: list[FloatArray] = []

    def add(self, t: float, points: FloatArray) -> None:
        """A scan at time ``t`` [s] and its returns [m] (n, 3)."""
        if points.shape[0]:
            kept = points[:: max(1, math.ceil(points.shape[0] / LOGGED_POINTS_PER_SCAN))]
            self._scans.append(np.hstack([kept, np.full((kept.shape[0], 1), t)]))

    def rows(self) -> FloatArray:
        """The kept returns as ``[x, y, z, t]`` (m, 4), in the order sensed."""
        if not self._scans:
            return np.zeros((0, 4))
        every = np.vstack(self._scans)
        return np.asarray(every[:: max(1, math.ceil(every.shape[0] / MAX_LOGGED_POINTS))])


class MapMode(enum.Enum):
    """What the vehicle knows before take-off (docs/unknown.md §4)."""

    KNOWN = "known"
    UNKNOWN = "unknown"
    PARTIAL = "partial"


class UnknownSpace(enum.Enum):
    """How the controller treats space no beam has crossed: ``free`` (optimistic: only what
    was seen, and the user's known obstacles, are avoided) or ``occupied_beyond_range``
    (the braking rule, :mod:`waypoint_mpc.mapping.frontier`: never farther into unknown
    space than the vehicle can stop inside known-free space)."""

    FREE = "free"
    OCCUPIED_BEYOND_RANGE = "occupied_beyond_range"


DEFAULT_MAP_RATE_HZ = 2.0
"""[Hz] the map's scans per second by default (at most the sensor's; docs/unknown.md §5)."""

DEFAULT_ANGULAR_STEP_DEG = 2.0
"""[deg] the map's scan has at most one beam per this angle on each axis by default: at
the default 0.5 m voxel, beams 2 deg apart are one voxel apart at 14 m, and a VLP-16's
channels are 2 deg apart anyway (docs/unknown.md §5)."""

MAX_LOGGED_VOXELS = 20_000
"""The occupied voxels kept for the report's map over time (thinned evenly)."""

MIN_FREE_TRACE_M = 4.0
"""[m] the shortest free-space trace (:meth:`OnlineMapper.free_trace_range`)."""


@dataclass(frozen=True, slots=True)
class MapReport:
    """What mapping did in a flight (``summary.json``'s ``map``)."""

    mode: str
    unknown_space: str
    sensor: str
    resolution_m: float
    scans: int
    rays_cast: int
    hits: int
    occupied_voxels: int
    free_voxels: int
    boxes: int
    map_updates: int
    sensing_s: float
    mapping_s: float
    rebuild_s: float
    flight_s: float
    scan_rate_hz: float = 0.0
    beams_per_scan: int = 0
    braking_for_unknown_s: float = 0.0
    frontier_updates: int = 0
    replans: tuple[dict[str, Any], ...] = ()
    replanning_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        per = 1.0 / self.flight_s if self.flight_s > 0 else math.nan
        return {
            "mode": self.mode,
            "unknown_space": self.unknown_space,
            "sensor": self.sensor,
            "resolution_m": self.resolution_m,
            "scan_rate_hz": self.scan_rate_hz,
            "beams_per_scan": self.beams_per_scan,
            "scans": self.scans,
            "rays_cast": self.rays_cast,
            "hits": self.hits,
            "occupied_voxels": self.occupied_voxels,
            "free_voxels": self.free_voxels,
            "boxes": self.boxes,
            "map_updates": self.map_updates,
            "braking_for_unknown_s": self.braking_for_unknown_s,
            "frontier_updates": self.frontier_updates,
            "replans": [dict(r) for r in self.replans],
            "sensing_cpu_s_per_flight_s": self.sensing_s * per,
            "mapping_cpu_s_per_flight_s": (self.mapping_s + self.rebuild_s) * per,
            "replanning_cpu_s_per_flight_s": self.replanning_s * per,
        }


class Replanner(Protocol):
    """Replans the route when the map changed near it (``mapping.replanning``)."""

    replanning_s: float

    def consider(
        self,
        t: float,
        position: FloatArray,
        obstacles: Callable[[], ObstacleSet],
        changed: FloatArray,
        controller: GuidanceController,
    ) -> bool:
        """At ``t`` (``obstacles()``: what to plan on): replan if the voxels that became
        occupied (their centres ``changed``, (m, 3)) lie near the route; True when the
        route changed."""
        ...

    def records(self) -> tuple[dict[str, Any], ...]: ...


class OnlineMapper:
    """Sense and map during a flight (module docstring).

    Args:
        world: the true obstacles (what the beams meet).
        known: what the vehicle is told before take-off (empty for ``unknown``).
        model: the range sensor.
        voxel_map: the map to fill.
        seed: the range noise's seed.
        mode, unknown_space, sensor_name: for the report (``unknown_space`` also switches
            the braking rule on).
        scan_rate_hz: the map's scans per second (at most the sensor's rate).
        angular_step_deg: the map's scan has at most one beam per this angle on each axis
            (:meth:`RangeSensorModel.thinned`); 0: every beam of the sensor.
        replanner: replans the route when the map changes near it; None: never.
        mount: how the sensor is pointed (:mod:`~waypoint_mpc.mapping.pointing`); None:
            level, yawed to the horizontal velocity.
    """

    def __init__(
        self,
        world: ObstacleSet,
        known: ObstacleSet,
        model: RangeSensorModel,
        voxel_map: VoxelMap,
        seed: int,
        mode: MapMode,
        unknown_space: UnknownSpace = UnknownSpace.FREE,
        sensor_name: str = "custom",
        scan_rate_hz: float | None = None,
        angular_step_deg: float = 0.0,
        replanner: Replanner | None = None,
        mount: SensorMount | None = None,
    ) -> None:
        self.known = known
        scanned = model.thinned(angular_step_deg) if angular_step_deg > 0 else model
        self.sensor = RangeSensor(scanned, RayCaster(world), seed)
        self.map = voxel_map
        self.mode = mode
        self.unknown_space = unknown_space
        self.sensor_name = sensor_name
        self.rate_hz = min(model.rate_hz, scan_rate_hz or model.rate_hz)
        self.period = 1.0 / self.rate_hz
        self.replanner = replanner
        self._next_scan = 0.0
        self.gimbal = Gimbal(mount if mount is not None else SensorMount(SensorPointing.LEVEL))
        self.scans = 0
        self.rays = 0
        self.hits = 0
        self.updates = 0
        self.n_boxes = 0
        self.sensing_s = 0.0
        self.mapping_s = 0.0
        self.rebuild_s = 0.0
        self.flight_s = 0.0
        self.braking_for_unknown_s = 0.0
        self.frontier_updates = 0
        self._frontiers: list[Frontier] = []
        self._limited_since: float | None = None
        self._returns = ReturnsLog()
        self._boxes = ObstacleSet.empty()
        self._pending: list[FloatArray] = []
        self._grown: list[FloatArray] = []
        self._free_range: float | None = None
        self.last_obstacles: ObstacleSet = known
        self._planning: tuple[ObstacleSet, ObstacleSet] | None = None  # (map's, joined)
        self.history: list[tuple[float, int]] = []
        """(time [s], boxes in the map) at each map update: the map over time."""

    def observe(
        self, t: float, position: FloatArray, velocity: FloatArray, controller: GuidanceController
    ) -> None:
        """At time ``t`` [s] with the vehicle at ``position`` moving at ``velocity``: scan if a
        scan is due, map it, and give the controller the new obstacles if the map grew (and,
        under the braking rule, the frontier wall where it moved)."""
        self.flight_s = t
        if t + 1e-9 < self._next_scan:
            return
        self._next_scan += self.period * max(1, math.floor((t - self._next_scan) / self.period) + 1)
        p = np.asarray(position, dtype=float)
        self.gimbal.steer(t, velocity, self._target(controller) - p)  # look where it goes
        started = time.perf_counter()
        if self.gimbal.level:
            scan = self.sensor.scan(p, self.gimbal.yaw)
        else:
            scan = self.sensor.scan_pointed(p, self.gimbal.rotation())
        sensed = time.perf_counter()
        grew = self.map.integrate(
            scan.origin,
            scan.directions,
            scan.ranges,
            np.minimum(scan.free_to, self.free_trace_range(controller)),
        )
        frontier_moved = False
        if self.unknown_space is UnknownSpace.OCCUPIED_BEYOND_RANGE:
            frontier_moved = self._update_frontier(t, p, velocity, controller)
        mapped = time.perf_counter()
        self.sensing_s += sensed - started
        self.mapping_s += mapped - sensed
        self._log(t, scan)
        changed = self.map.last_changed if grew else np.zeros((0, 3))
        if grew:
            self._pending.append(changed)
            self._grown.append(np.hstack([changed, np.full((changed.shape[0], 1), t)]))
        near = bool(self._pending) and self._pending_near(p, velocity, controller)
        if near:
            self._boxes = self.map.obstacle_set()
            self.n_boxes = len(self._boxes)
            self._pending.clear()
            self.history.append((t, self.n_boxes))
        if near or frontier_moved:
            self._hand_over(controller)
            self.updates += 1
            self.rebuild_s += time.perf_counter() - mapped
        if self.replanner is not None:
            self.replanner.consider(t, p, self.planning_obstacles, changed, controller)

    def planning_obstacles(self) -> ObstacleSet:
        """What a replan plans on: the known obstacles and the map's boxes (every change
        merged; not the frontier walls, which move with every scan)."""
        boxes = self.map.obstacle_set()  # the same object until the map changes
        if self._planning is None or self._planning[0] is not boxes:
            parts = [part for part in (self.known, boxes) if len(part)]
            joined = ObstacleSet.concatenate(parts) if parts else ObstacleSet.empty()
            self._planning = (boxes, joined)
        return self._planning[1]

    def _pending_near(
        self, p: FloatArray, velocity: FloatArray, controller: GuidanceController
    ) -> bool:
        """Whether a voxel that became occupied since the last hand-over lies within the
        controller's reach: its perception radius beyond the distance its horizon spans at
        the faster of the mission's speed and the vehicle's (and two voxels). Farther
        changes wait (the controller's obstacles are rebuilt whole, about a millisecond)."""
        cfg = controller.config
        speed = max(controller.mission.speed, float(np.linalg.norm(velocity)))
        reach = cfg.perception_radius + cfg.horizon * cfg.period * speed
        reach += 2.0 * self.map.resolution
        return any(
            float(np.min(np.sum((c - p) ** 2, axis=1))) <= reach * reach for c in self._pending
        )

    def free_trace_range(self, controller: GuidanceController) -> float:
        """[m] how far free space is traced along a beam (a return farther still marks its
        voxel occupied): as far as the braking rule looks, twice the stop from the fastest
        speed of the mission (method.md §14), at least :data:`MIN_FREE_TRACE_M`. A voxel
        walk costs its length, and the controller uses free space only there."""
        if self._free_range is None:
            mission = controller.mission
            legs = mission.leg_speeds if mission.leg_speeds is not None else ()
            fastest = max([mission.speed, *(float(v) for v in legs)])
            latency = self.period + controller.config.period
            box = controller.braking_box
            weakest = min(
                box.authority(np.array(d, dtype=float))
                for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))
            )
            stop = stopping_distance(fastest, weakest, latency) + 2 * self.map.resolution
            self._free_range = max(2.0 * stop, MIN_FREE_TRACE_M)
        return self._free_range

    def _hand_over(self, controller: GuidanceController) -> None:
        """The controller flies the known obstacles, the map's boxes and the frontier wall."""
        parts = [part for part in (self.known, self._boxes) if len(part)]
        if self._frontiers:
            h = self.map.resolution
            parts.append(
                ObstacleSet.from_polytopes(
                    [f.wall(h, max(4.0, 2.0 * f.distance)) for f in self._frontiers]
                )
            )
        obstacles = ObstacleSet.concatenate(parts) if parts else ObstacleSet.empty()
        controller.replace_obstacles(obstacles)
        self.last_obstacles = obstacles

    def _update_frontier(
        self, t: float, p: FloatArray, velocity: FloatArray, controller: GuidanceController
    ) -> bool:
        """Measure the free run ahead (:mod:`~waypoint_mpc.mapping.frontier`) along the
        direction to the waypoint flown to; True when the frontier wall appeared, went, or
        moved by more than a voxel."""
        mission = controller.mission
        directions = []
        gap = self._target(controller) - p
        if float(np.linalg.norm(gap)) > 1e-6:
            directions.append(gap / float(np.linalg.norm(gap)))
        speed = float(np.linalg.norm(velocity))
        latency = self.period + controller.config.period
        cruise = max(mission.speed, speed)
        walls: list[Frontier] = []
        limited = False
        for direction in directions:
            deceleration = controller.braking_box.authority(-direction)
            needed = stopping_distance(cruise, deceleration, latency) + 2 * self.map.resolution
            frontier = measure_frontier(self.map, p, direction, 2.0 * needed)
            limited = limited or frontier.distance < needed
            if frontier.distance < 2.0 * needed:
                walls.append(frontier)
        if limited and self._limited_since is None:
            self._limited_since = t
        if not limited and self._limited_since is not None:
            self.braking_for_unknown_s += t - self._limited_since
            self._limited_since = None
        if len(walls) == len(self._frontiers) and all(
            _same_wall(new, old, self.map.resolution)
            for new, old in zip(walls, self._frontiers, strict=True)
        ):
            return False
        self._frontiers = walls
        self.frontier_updates += 1
        return True

    @staticmethod
    def _target(controller: GuidanceController) -> FloatArray:
        """[m] (3,) the waypoint flown to (the last once every one is reached)."""
        waypoints = controller.mission.waypoints
        return np.asarray(waypoints[min(controller.progress.target, len(waypoints) - 1)], float)

    def finish(self, t: float) -> None:
        """Close the braking-for-the-unknown interval still open at the end of the flight."""
        if self._limited_since is not None:
            self.braking_for_unknown_s += t - self._limited_since
            self._limited_since = None

    def _log(self, t: float, scan: Scan) -> None:
        self.scans += 1
        self.rays += scan.ranges.shape[0]
        points = scan.points
        self.hits += points.shape[0]
        self._returns.add(t, points)

    def returns_over_time(self) -> FloatArray:
        """The flight's returns as sensed, ``[x, y, z, t]`` (m, 4): the point [m] and its
        scan's time [s], thinned (:class:`ReturnsLog`)."""
        return self._returns.rows()

    def voxels_over_time(self) -> FloatArray:
        """The occupied voxels as they grew, ``[x, y, z, t]`` (m, 4): centre [m] and the time
        [s] it became occupied, in that order, thinned evenly to :data:`MAX_LOGGED_VOXELS`."""
        if not self._grown:
            return np.zeros((0, 4))
        every = np.vstack(self._grown)
        stride = max(1, math.ceil(every.shape[0] / MAX_LOGGED_VOXELS))
        return np.asarray(every[::stride])

    def report(self) -> MapReport:
        counts = self.map.counts
        return MapReport(
            mode=self.mode.value,
            unknown_space=self.unknown_space.value,
            sensor=self.sensor_name,
            resolution_m=self.map.resolution,
            scans=self.scans,
            rays_cast=self.rays,
            hits=self.hits,
            occupied_voxels=counts.occupied,
            free_voxels=counts.free,
            boxes=self.n_boxes,
            map_updates=self.updates,
            sensing_s=self.sensing_s,
            mapping_s=self.mapping_s,
            rebuild_s=self.rebuild_s,
            flight_s=self.flight_s,
            scan_rate_hz=self.rate_hz,
            beams_per_scan=self.sensor.model.n_beams,
            braking_for_unknown_s=self.braking_for_unknown_s,
            frontier_updates=self.frontier_updates,
            replans=self.replanner.records() if self.replanner is not None else (),
            replanning_s=self.replanner.replanning_s if self.replanner is not None else 0.0,
        )


def _same_wall(new: Frontier, old: Frontier, tolerance: float) -> bool:
    """Two frontier walls within ``tolerance`` [m] of each other, facing the same way."""
    gap = (new.origin + new.distance * new.direction) - (old.origin + old.distance * old.direction)
    return float(np.linalg.norm(gap)) <= tolerance and float(new.direction @ old.direction) > 0.98
