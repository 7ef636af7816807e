"""What the estimator is fed: IMU samples and GNSS fixes, checked once, at construction.

Frames: ground x, y horizontal, z up; the IMU's specific force is in the body frame, with
the attitude that brings it to the ground (``R``, body to ground, ``v_G = R v_B``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


def finite_vector(name: str, value: ArrayLike, unit: str, size: int = 3) -> FloatArray:
    """``value`` as a read-only float vector of ``size`` finite numbers, or ConfigError
    naming ``name`` (a sensor fault must never reach the filter as NaN)."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, f"must be {size} finite numbers [{unit}]") from None
    if a.shape != (size,) or not np.all(np.isfinite(a)):
        raise ConfigError(name, value, f"must be {size} finite numbers [{unit}]")
    a.setflags(write=False)
    return a


def _rotation(name: str, value: ArrayLike) -> FloatArray:
    try:
        R = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "must be a 3x3 rotation matrix") from None
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ConfigError(name, value, "must be a 3x3 rotation matrix of finite numbers")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
        raise ConfigError(name, value, "must be a rotation matrix (R^T R = I, det R = +1)")
    R.setflags(write=False)
    return R


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One accelerometer sample: the specific force ``f = R^T (a - g)`` [m/s^2] (3,), body
    frame, averaged over the sample interval, and the attitude ``R`` (3, 3), body to
    ground, that the vehicle's attitude estimate gives at the sample (identity for a
    vehicle without attitude, e.g. a point mass)."""

    specific_force: FloatArray
    attitude: FloatArray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        force = finite_vector("imu.specific_force", self.specific_force, "m/s^2")
        object.__setattr__(self, "specific_force", force)
        object.__setattr__(self, "attitude", _rotation("imu.attitude", self.attitude))

    def acceleration(self, gravity: float) -> FloatArray:
        """The ground-frame acceleration ``R f + g`` [m/s^2] (3,), ``g = (0, 0, -gravity)``."""
        a = self.attitude @ self.specific_force
        a[2] -= gravity
        return a


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One GNSS fix: position [m] and velocity [m/s] (3,), ground frame."""

    position: FloatArray
    velocity: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", finite_vector("gnss.position", self.position, "m"))
        object.__setattr__(self, "velocity", finite_vector("gnss.velocity", self.velocity, "m/s"))
