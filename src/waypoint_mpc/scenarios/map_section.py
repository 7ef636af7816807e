"""The ``sensors.range`` and ``map`` sections of a scenario (docs/unknown.md, docs/scenarios.md).

``sensors.range`` is a range sensor: a preset named after a device (its published figures)
with overrides, or a sensor described in full. ``map`` says what the vehicle knows before
take-off: ``known`` (every obstacle: the flight as without a map), ``unknown`` (nothing: it
maps the world with its range sensor as it flies) or ``partial`` (``known_obstacles``, the
user's map, while the true world is ``obstacles``). The figures are checked when the
scenario is built (:func:`build_range_model`), each refusal naming its field and reason.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated

from pydantic import Field

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mapping.occupancy import DEFAULT_RESOLUTION_M
from waypoint_mpc.mapping.online import (
    DEFAULT_ANGULAR_STEP_DEG,
    DEFAULT_MAP_RATE_HZ,
    MapMode,
    UnknownSpace,
)
from waypoint_mpc.mapping.pointing import (
    DEFAULT_PITCH_LIMIT_DEG,
    DEFAULT_SLEW_RATE_DEG_S,
    SensorMount,
    SensorPointing,
)
from waypoint_mpc.mapping.range_sensors import (
    RangePreset,
    RangeSensorKind,
    RangeSensorModel,
    preset_model,
)
from waypoint_mpc.mapping.replanning import DEFAULT_REPLAN_INTERVAL_S
from waypoint_mpc.mapping.stall_trigger import (
    DEFAULT_STALL_AFTER_S,
    DEFAULT_STALL_PROGRESS_M,
    StallTrigger,
)
from waypoint_mpc.scenarios.field_types import StrictModel, number_range
from waypoint_mpc.scenarios.obstacle_specs import ObstacleSpec

_Count = Annotated[int, Field(ge=-(2**31), le=2**31)]
_Angle = Annotated[float, number_range(ge=-1e4, le=1e4)]
_Range = Annotated[float, number_range(ge=-1e7, le=1e7)]


class RangeSensorSpec(StrictModel):
    """A range sensor: ``preset`` with overrides, or ``kind`` with every figure given
    (docs/unknown.md §1). Null fields keep the preset's value."""

    preset: RangePreset | None = None
    """velodyne-vlp16 (lidar) or realsense-d435 (depth camera); null: described in full."""
    kind: RangeSensorKind | None = None
    """lidar or depth-camera (a preset's own when null)."""
    columns: _Count | None = None
    """Azimuth steps (lidar) or pixel columns (camera), >= 1."""
    rows: _Count | None = None
    """Channels (lidar) or pixel rows (camera), >= 1."""
    horizontal_fov_deg: _Angle | None = None
    """Horizontal field of view [deg]: (0, 360] for a lidar, (0, 179] for a camera."""
    vertical_fov_deg: _Angle | None = None
    """Vertical field of view [deg], (0, 180)."""
    vertical_offset_deg: _Angle | None = None
    """Elevation of the pattern's centre [deg] (0: level)."""
    min_range_m: _Range | None = None
    """Nearest return [m]."""
    max_range_m: _Range | None = None
    """Farthest return [m], > 0."""
    rate_hz: _Range | None = None
    """Scans per second [Hz], > 0."""
    range_noise_m: _Range | None = None
    """Range noise, standard deviation [m]."""
    range_noise_fraction: _Range | None = None
    """Range noise proportional to the range (a stereo camera's), standard deviation."""
    pointing: SensorPointing = SensorPointing.ALONG_PATH
    """How the sensor is mounted: along_path (a yaw-and-pitch gimbal turns the pattern's
    centre toward the direction of flight) or level (level, yawed to the horizontal
    velocity; legs steeper than the vertical field of view fly into unseen space)."""
    gimbal_pitch_limit_deg: _Angle = DEFAULT_PITCH_LIMIT_DEG
    """along_path: the gimbal's pitch range, +- this [deg], in (0, 90]."""
    gimbal_slew_rate_deg_s: _Range = DEFAULT_SLEW_RATE_DEG_S
    """along_path: each gimbal axis's fastest turn [deg/s], > 0."""


_MOUNT = ("pointing", "gimbal_pitch_limit_deg", "gimbal_slew_rate_deg_s")
"""The mount's fields: :func:`build_sensor_mount`, not the beam pattern."""

_FULL = ("columns", "rows", "horizontal_fov_deg", "vertical_fov_deg", "max_range_m", "rate_hz")


def build_range_model(spec: RangeSensorSpec) -> RangeSensorModel:
    """The sensor ``spec`` describes, or ConfigError naming the field (``sensors.range.*``)."""
    given = spec.model_dump(exclude_none=True, exclude={"preset", *_MOUNT})
    if spec.preset is not None:
        return dataclasses.replace(preset_model(spec.preset), **given)
    missing = [name for name in ("kind", *_FULL) if name not in given]
    if missing:
        raise ConfigError(
            f"sensors.range.{missing[0]}",
            None,
            "a range sensor without a preset needs kind, "
            + ", ".join(_FULL)
            + " (or set sensors.range.preset: velodyne-vlp16 or realsense-d435)",
        )
    given.setdefault("min_range_m", 0.0)
    return RangeSensorModel(**given)


def build_sensor_mount(spec: RangeSensorSpec) -> SensorMount:
    """How the sensor ``spec`` describes is mounted, or ConfigError naming the field."""
    return SensorMount(spec.pointing, spec.gimbal_pitch_limit_deg, spec.gimbal_slew_rate_deg_s)


class MapSpec(StrictModel):
    """What the vehicle knows before take-off (docs/unknown.md §4)."""

    mode: MapMode = MapMode.KNOWN
    """known (every obstacle), unknown (none: it maps them as it flies) or partial
    (known_obstacles, while the true world is obstacles)."""
    known_obstacles: list[ObstacleSpec] = []  # noqa: RUF012 (pydantic copies defaults)
    """partial: the obstacles the user's map shows (same forms as obstacles)."""
    unknown_space: UnknownSpace = UnknownSpace.FREE
    """How space no beam has crossed is treated: free (optimistic) or occupied_beyond_range
    (the braking rule: never farther into unknown space than the vehicle can stop inside
    known-free space)."""
    resolution_m: Annotated[float, number_range(ge=0.05, le=20.0)] = DEFAULT_RESOLUTION_M
    """Voxel edge [m] of the online map (coarsened if the environment box needs more than
    32 Mi voxels)."""
    scan_rate_hz: Annotated[float, number_range(gt=0.0, le=1000.0)] = DEFAULT_MAP_RATE_HZ
    """The map's scans per second [Hz] (at most the sensor's rate and one a controller
    period)."""
    missing_fraction: Annotated[float, number_range(ge=0.0, le=1.0)] = 0.0
    """partial without known_obstacles: the map shows the true obstacles less this share
    (a seeded draw, docs/unknown.md §4)."""
    displaced_fraction: Annotated[float, number_range(ge=0.0, le=1.0)] = 0.0
    """partial without known_obstacles: and this share moved by displacement_m."""
    displacement_m: Annotated[float, number_range(ge=0.0, le=1e4)] = 2.0
    """How far a displaced obstacle is moved, horizontally, in a random direction [m]."""
    degrade_seed: Annotated[int, Field(ge=0, le=2**31)] = 0
    """The seed of that draw."""
    replan: bool = True
    """Replan the route with the planner when the map changes near it (docs/unknown.md §4)."""
    replan_interval_s: Annotated[float, number_range(gt=0.0, le=1e4)] = DEFAULT_REPLAN_INTERVAL_S
    """At most one replan this often [s]."""
    stall_replan: bool = True
    """With replan: also replan when the vehicle has got no nearer the waypoint it flies to
    for stall_after_s (docs/unknown.md §4, the stall trigger)."""
    stall_after_s: Annotated[float, number_range(gt=0.0, le=1e4)] = DEFAULT_STALL_AFTER_S
    """The time without progress that makes a stall [s]."""
    stall_progress_m: Annotated[float, number_range(gt=0.0, le=1e4)] = DEFAULT_STALL_PROGRESS_M
    """Less than this nearer the target in stall_after_s is no progress [m]."""
    angular_step_deg: Annotated[float, number_range(ge=0.0, le=90.0)] = DEFAULT_ANGULAR_STEP_DEG
    """The map's scan has at most one beam per this angle on each axis [deg] (the sensor's
    pattern resampled over the same fields of view); 0: every beam of the sensor."""

    def stall_trigger(self) -> StallTrigger | None:
        """The stall trigger's settings, or None with ``stall_replan: false``."""
        if not self.stall_replan:
            return None
        return StallTrigger(self.stall_after_s, self.stall_progress_m)
