"""Where the range sensor looks: its mount (``sensors.range.pointing``, docs/unknown.md §1).

- ``level``: the sensor is held level (a stabilised mount: the vehicle's roll and pitch do
  not tilt it) and yawed to the horizontal velocity (faster than 0.1 m/s; otherwise it
  keeps its last yaw, +x at take-off). A leg steeper than the pattern's vertical field of
  view (a VLP-16's +-15 deg) flies into space no beam crossed.
- ``along_path`` (the default): a two-axis gimbal (yaw and pitch, as lidars are flown on
  survey drones) turns the pattern's centre, its +x axis, toward the direction of flight:
  the velocity when the vehicle moves faster than :data:`MOVING_SPEED_M_S`, else the
  direction to the waypoint flown to (so it looks up its first leg before take-off). The
  pitch is held within ``+-gimbal_pitch_limit_deg`` and each axis turns at most
  ``gimbal_slew_rate_deg_s``; the yaw axis turns without end stops (the vehicle's own yaw,
  or a pan axis with slip rings, turns with it).

The beams are turned exactly: the rotation ``Rz(yaw) Ry(-pitch)`` (pitch up positive) is
applied to the sensor-frame beams in compiled code (:func:`point_beams`); ``level`` keeps
:func:`~waypoint_mpc.mapping.range_sensors.yaw_beams`, bit for bit today's scans.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


class SensorPointing(enum.Enum):
    """How the range sensor is mounted (module docstring)."""

    ALONG_PATH = "along_path"
    LEVEL = "level"


LEVEL_YAW_SPEED_M_S = 0.1
"""[m/s] a level mount yaws to the horizontal velocity above this speed (today's rule)."""

MOVING_SPEED_M_S = 0.5
"""[m/s] the pointed mount aims along the velocity above this speed, at the waypoint flown
to below it. Why 0.5: at a hover the velocity is the controller's small corrections, its
direction meaningless; and below 0.5 m/s the stop (0.5 m/s x 0.6 s of scan and control
latency plus v^2 / (2 x 5 m/s^2), 0.33 m) is shorter than a 0.5 m voxel, so what the
vehicle can still fly into before it halts is within a voxel of it in any direction, and
where it is about to go is better told by the waypoint than by the velocity."""

DEFAULT_PITCH_LIMIT_DEG = 90.0
"""[deg] the gimbal's pitch range, +-: a two-axis gimbal's tilt axis spans straight up to
straight down (Gremsy's gimbals default to tilt limits of -90 and +90 deg)."""

DEFAULT_SLEW_RATE_DEG_S = 180.0
"""[deg/s] each axis's fastest turn: camera and lidar gimbals are commanded at up to a few
hundred deg/s; 180 deg/s is the low end, so a 90 deg change of direction takes 0.5 s, one
map scan period."""


@dataclass(frozen=True, slots=True)
class SensorMount:
    """The range sensor's mount (module docstring).

    Attributes:
        pointing: ``along_path`` (a gimbal aims it along the direction of flight) or
            ``level`` (level, yawed to the horizontal velocity).
        pitch_limit_deg: the gimbal's pitch range, +- this, in (0, 90] [deg].
        slew_rate_deg_s: each gimbal axis's fastest turn, > 0 [deg/s].
    """

    pointing: SensorPointing = SensorPointing.ALONG_PATH
    pitch_limit_deg: float = DEFAULT_PITCH_LIMIT_DEG
    slew_rate_deg_s: float = DEFAULT_SLEW_RATE_DEG_S

    def __post_init__(self) -> None:
        f = "sensors.range"
        if not (math.isfinite(self.pitch_limit_deg) and 0.0 < self.pitch_limit_deg <= 90.0):
            raise ConfigError(
                f"{f}.gimbal_pitch_limit_deg",
                self.pitch_limit_deg,
                "must be in (0, 90] deg (the gimbal tilts at most straight up or down)",
            )
        if not (math.isfinite(self.slew_rate_deg_s) and self.slew_rate_deg_s > 0.0):
            raise ConfigError(
                f"{f}.gimbal_slew_rate_deg_s",
                self.slew_rate_deg_s,
                "must be a rate > 0 [deg/s] (a gimbal that cannot turn never points)",
            )


def aim_angles(direction: FloatArray) -> tuple[float, float]:
    """(yaw, pitch) [rad] that turn the sensor's +x axis onto ``direction`` (3,), not zero:
    ``Rz(yaw) Ry(-pitch) e_x = direction / |direction|``, pitch in [-pi/2, pi/2]."""
    x, y, z = float(direction[0]), float(direction[1]), float(direction[2])
    return math.atan2(y, x), math.atan2(z, math.hypot(x, y))


def pointing_matrix(yaw: float, pitch: float) -> FloatArray:
    """The rotation (3, 3) from the sensor frame to the ground frame: ``Rz(yaw) Ry(-pitch)``,
    its columns the sensor's forward, left and up axes."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return np.array([[cy * cp, -sy, -cy * sp], [sy * cp, cy, -sy * sp], [sp, 0.0, cp]])


@compiled
def point_beams(local: np.ndarray, rotation: np.ndarray, world: np.ndarray) -> None:
    """``world`` = the sensor-frame beams ``local`` (n, 3) turned by ``rotation`` (3, 3)."""
    for b in range(local.shape[0]):
        for i in range(3):
            world[b, i] = (
                rotation[i, 0] * local[b, 0]
                + rotation[i, 1] * local[b, 1]
                + rotation[i, 2] * local[b, 2]
            )


def _toward(current: float, wanted: float, step: float) -> float:
    """``current`` moved toward ``wanted`` by at most ``step`` [rad]."""
    return current + max(-step, min(step, wanted - current))


class Gimbal:
    """The mount's attitude over a flight: :meth:`steer` once a controller period, then
    ``yaw`` and ``pitch`` [rad] (ground frame) are where the sensor looks."""

    def __init__(self, mount: SensorMount) -> None:
        self.mount = mount
        self.yaw = 0.0
        self.pitch = 0.0
        self._t: float | None = None

    @property
    def level(self) -> bool:
        return self.mount.pointing is SensorPointing.LEVEL

    def steer(self, t: float, velocity: FloatArray, to_target: FloatArray) -> None:
        """At time ``t`` [s], the vehicle moving at ``velocity`` (3,) [m/s] with the waypoint
        flown to at ``to_target`` (3,) [m] from it: turn toward the direction of flight."""
        if self.level:
            if float(np.hypot(velocity[0], velocity[1])) > LEVEL_YAW_SPEED_M_S:
                self.yaw = math.atan2(float(velocity[1]), float(velocity[0]))
            return
        if float(np.linalg.norm(velocity)) > MOVING_SPEED_M_S:
            wanted = velocity
        elif float(np.linalg.norm(to_target)) > 1e-6:
            wanted = to_target
        else:  # at rest on the waypoint: keep looking where it looked
            self._t = t
            return
        yaw, pitch = aim_angles(wanted)
        limit = math.radians(self.mount.pitch_limit_deg)
        pitch = max(-limit, min(limit, pitch))
        if self._t is None:  # at take-off the gimbal is set before the first scan
            self.yaw, self.pitch = yaw, pitch
        else:
            step = math.radians(self.mount.slew_rate_deg_s) * max(t - self._t, 0.0)
            # The yaw axis turns the short way round.
            error = math.remainder(yaw - self.yaw, 2.0 * math.pi)
            self.yaw = math.remainder(_toward(0.0, error, step) + self.yaw, 2.0 * math.pi)
            self.pitch = _toward(self.pitch, pitch, step)
        self._t = t

    def rotation(self) -> FloatArray:
        """The sensor-to-ground rotation (3, 3) now (:func:`pointing_matrix`)."""
        return pointing_matrix(self.yaw, self.pitch)
