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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.mapping.occupancy import VoxelMap
from waypoint_mpc.mapping.range_sensors import RangeSensor, RangeSensorModel, Scan
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.raycast import RayCaster

FloatArray = NDArray[np.float64]

MAX_LOGGED_POINTS = 20_000
"""The returns kept for the report's picture: every scan's, thinned evenly to this many."""


class MapMode(enum.Enum):
    """What the vehicle knows before take-off (docs/unknown.md §4)."""

    KNOWN = "known"
    UNKNOWN = "unknown"
    PARTIAL = "partial"


class UnknownSpace(enum.Enum):
    """How the controller treats space no beam has crossed: ``free`` (optimistic: only what
    was seen, and the user's known obstacles, are avoided)."""

    FREE = "free"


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

    def to_dict(self) -> dict[str, Any]:
        per = 1.0 / self.flight_s if self.flight_s > 0 else math.nan
        return {
            "mode": self.mode,
            "unknown_space": self.unknown_space,
            "sensor": self.sensor,
            "resolution_m": self.resolution_m,
            "scans": self.scans,
            "rays_cast": self.rays_cast,
            "hits": self.hits,
            "occupied_voxels": self.occupied_voxels,
            "free_voxels": self.free_voxels,
            "boxes": self.boxes,
            "map_updates": self.map_updates,
            "sensing_cpu_s_per_flight_s": self.sensing_s * per,
            "mapping_cpu_s_per_flight_s": (self.mapping_s + self.rebuild_s) * per,
        }


class OnlineMapper:
    """Sense and map during a flight (module docstring).

    Args:
        world: the true obstacles (what the beams meet).
        known: what the vehicle is told before take-off (empty for ``unknown``).
        model: the range sensor.
        voxel_map: the map to fill.
        seed: the range noise's seed.
        mode, unknown_space, sensor_name: for the report.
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
    ) -> None:
        self.known = known
        self.sensor = RangeSensor(model, RayCaster(world), seed)
        self.map = voxel_map
        self.mode = mode
        self.unknown_space = unknown_space
        self.sensor_name = sensor_name
        self.period = 1.0 / model.rate_hz
        self._next_scan = 0.0
        self._yaw = 0.0
        self.scans = 0
        self.rays = 0
        self.hits = 0
        self.updates = 0
        self.n_boxes = 0
        self.sensing_s = 0.0
        self.mapping_s = 0.0
        self.rebuild_s = 0.0
        self.flight_s = 0.0
        self._points: list[FloatArray] = []
        self.last_obstacles: ObstacleSet = known

    def observe(
        self, t: float, position: FloatArray, velocity: FloatArray, controller: GuidanceController
    ) -> None:
        """At time ``t`` [s] with the vehicle at ``position`` moving at ``velocity``: scan if a
        scan is due, map it, and give the controller the new obstacles if the map grew."""
        self.flight_s = t
        if t + 1e-9 < self._next_scan:
            return
        self._next_scan += self.period * max(1, math.floor((t - self._next_scan) / self.period) + 1)
        if float(np.hypot(velocity[0], velocity[1])) > 0.1:  # look where it goes
            self._yaw = math.atan2(float(velocity[1]), float(velocity[0]))
        started = time.perf_counter()
        scan = self.sensor.scan(np.asarray(position, dtype=float), self._yaw)
        sensed = time.perf_counter()
        grew = self.map.integrate(scan.origin, scan.directions, scan.ranges, scan.free_to)
        mapped = time.perf_counter()
        self.sensing_s += sensed - started
        self.mapping_s += mapped - sensed
        self._log(scan)
        if grew:
            boxes = self.map.obstacle_set()
            self.n_boxes = len(boxes)
            obstacles = ObstacleSet.concatenate([self.known, boxes]) if len(self.known) else boxes
            controller.replace_obstacles(obstacles)
            self.last_obstacles = obstacles
            self.updates += 1
            self.rebuild_s += time.perf_counter() - mapped

    def _log(self, scan: Scan) -> None:
        self.scans += 1
        self.rays += scan.ranges.shape[0]
        points = scan.points
        self.hits += points.shape[0]
        if points.shape[0]:
            self._points.append(points)

    def points(self) -> FloatArray:
        """Every return of the flight [m], thinned evenly to :data:`MAX_LOGGED_POINTS`."""
        if not self._points:
            return np.zeros((0, 3))
        every = np.vstack(self._points)
        stride = max(1, math.ceil(every.shape[0] / MAX_LOGGED_POINTS))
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
        )
