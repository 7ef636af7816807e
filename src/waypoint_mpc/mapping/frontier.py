"""The braking rule for unknown space (``map.unknown_space: occupied_beyond_range``,
docs/method.md §14, docs/unknown.md §4).

FASTER's guarantee, in the form this controller can honour: the vehicle never flies into
unknown space farther than it can stop inside known-free space. After each scan the free
run ahead is measured along the direction to the waypoint flown to (only that line: the
direction of travel is not measured), the distance ``D`` from the vehicle to the first
voxel that is not known free. When ``D`` is shorter than the reach that matters
(the stopping distance from the mission's speed, twice, plus the scan's latency), a
*frontier wall* is handed to the controller with the map's obstacles: a slab one voxel
thick across that line at ``D``, wide and tall enough that going round it
is no shorter than stopping. The controller treats it as any obstacle, so its own braking
reference (docs/method.md §8) keeps it able to stop before it; the next scan moves the wall
on as the known-free space grows. A voxel that holds a return is an obstacle already (a map
box), so the run stops at the first unknown voxel only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.mapping.occupancy import FREE, OCCUPIED, VoxelMap, _enter_box, trace_ray
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


@compiled
def free_run(
    origin: np.ndarray,
    direction: np.ndarray,
    reach: float,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
    state: np.ndarray,
    scratch: np.ndarray,
) -> float:
    """The distance [m] along the unit ``direction`` from ``origin`` to the first voxel that
    is unknown (``reach`` if none within it; an occupied voxel first, or leaving the grid,
    also ends the run at ``reach``: the map's boxes and the environment box bound it)."""
    count = trace_ray(origin, direction, reach, lower, resolution, dims, scratch)
    ny, nz = dims[1], dims[2]
    box_lo = np.empty(3)
    box_hi = np.empty(3)
    for e in range(count):
        c = scratch[e]
        s = state[c]
        if s == FREE:
            continue
        if s == OCCUPIED:
            return reach
        i = c // (ny * nz)
        j = (c // nz) % ny
        k = c % nz
        box_lo[0] = lower[0] + i * resolution
        box_lo[1] = lower[1] + j * resolution
        box_lo[2] = lower[2] + k * resolution
        for a in range(3):
            box_hi[a] = box_lo[a] + resolution
        t0, _ = _enter_box(origin, direction, box_lo, box_hi, reach)
        return max(t0, 0.0)
    return reach


@dataclass(frozen=True, slots=True)
class Frontier:
    """The free run ahead ``distance`` [m] along ``direction`` from ``origin``."""

    origin: FloatArray
    direction: FloatArray
    distance: float

    def wall(self, thickness: float, half_width: float) -> Polytope:
        """The frontier wall: a slab ``[distance, distance + thickness]`` along the
        direction of travel, ``half_width`` [m] to each side and up and down."""
        d = self.direction
        side = np.array([-d[1], d[0], 0.0])
        if float(np.linalg.norm(side)) < 1e-6:  # flying straight up or down
            side = np.array([1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        up = np.cross(d, side)
        front = float(d @ self.origin) + self.distance
        normals = np.array([d, -d, side, -side, up, -up])
        offsets = np.array(
            [
                front + thickness,
                -front,
                float(side @ self.origin) + half_width,
                -float(side @ self.origin) + half_width,
                float(up @ self.origin) + half_width,
                -float(up @ self.origin) + half_width,
            ]
        )
        return Polytope.from_halfspaces(normals, offsets, name="frontier")


def measure_frontier(
    voxel_map: VoxelMap,
    position: FloatArray,
    direction: FloatArray,
    reach: float,
) -> Frontier:
    """The free run ahead of ``position`` along the unit ``direction`` (module docstring)."""
    d = np.ascontiguousarray(direction, dtype=float)
    p = np.ascontiguousarray(position, dtype=float)
    run = free_run(
        p,
        d,
        reach,
        voxel_map.lower,
        voxel_map.resolution,
        voxel_map.dims,
        voxel_map.state,
        voxel_map.scratch,
    )
    return Frontier(p.copy(), d.copy(), float(run))


def stopping_distance(speed: float, deceleration: float, latency: float) -> float:
    """[m] flown at ``speed`` [m/s] for ``latency`` [s], then braking at ``deceleration``
    [m/s^2] to a halt."""
    return speed * latency + speed * speed / (2.0 * max(deceleration, 1e-6))
