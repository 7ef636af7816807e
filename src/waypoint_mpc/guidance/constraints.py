"""Box constraints of the QP: thrust and the acceleration box (docs/method.md §3, §8).

The environment box is part of the world: :mod:`waypoint_mpc.world.environment`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.world.environment import box_corners

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class ThrustBox:
    """Thrust bounds ``F_min <= F_c,G <= F_max`` [N] in the ground frame, each (3,) (eq. 3.5)."""

    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        lo, hi = box_corners("controller.thrust", self.lower, self.upper)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @classmethod
    def from_envelope(cls, max_tilt: float, min_thrust: float, max_thrust: float) -> ThrustBox:
        """docs/method.md §8 [5.1-5.2]: the right square prism inscribed in the tilt cone.

        Args:
            max_tilt: tilt limit ``phi_max`` [rad], in (0, pi/2).
            min_thrust: ``F_lo`` [N] >= 0, lowest thrust magnitude.
            max_thrust: ``F_hi`` [N], highest thrust magnitude.
        """
        if not (np.isfinite(max_tilt) and 0.0 < max_tilt < math.pi / 2):
            raise ConfigError(
                "controller.thrust.max_tilt", max_tilt, "tilt limit must be in (0, 90) degrees"
            )
        if not (np.isfinite(min_thrust) and min_thrust > 0.0):
            raise ConfigError(
                "controller.thrust.min_thrust",
                min_thrust,
                "must be > 0 [N]: the prism's horizontal half-width is F_lo tan(phi_max)",
            )
        horizontal = min_thrust * math.tan(max_tilt)
        if not (np.isfinite(max_thrust) and max_thrust > math.hypot(horizontal, min_thrust)):
            raise ConfigError(
                "controller.thrust.max_thrust",
                max_thrust,
                f"must exceed F_lo / cos(phi_max) = {math.hypot(horizontal, min_thrust):.4g} N "
                "so that the prism has a height",
            )
        half_width = horizontal / math.sqrt(2.0)
        return cls(
            lower=np.array([-half_width, -half_width, min_thrust]),
            upper=np.array([half_width, half_width, math.sqrt(max_thrust**2 - horizontal**2)]),
        )

    def acceleration_box(self, mass: float, gravity: float = GRAVITY) -> AccelerationBox:
        """``u_min = F_min/m + g``, ``u_max = F_max/m + g`` [m/s^2] (docs/method.md §3, eq. 4.19).

        Refuses bounds that cannot hold hover (``u = 0`` outside the box): the incremental
        controller starts from hover and could never command it.
        """
        if not (np.isfinite(mass) and mass > 0.0):
            raise ConfigError("vehicle.mass", mass, "must be a finite number > 0 [kg]")
        g = np.array([0.0, 0.0, -gravity])
        lower = self.lower / mass + g
        upper = self.upper / mass + g
        if np.any(lower > 0.0) or np.any(upper < 0.0):
            raise ConfigError(
                "controller.thrust",
                {"min": self.lower.tolist(), "max": self.upper.tolist()},
                "cannot hold hover: the thrust box must contain "
                f"m g = [0, 0, {mass * gravity:.4g}] N",
            )
        return AccelerationBox(lower=lower, upper=upper)


@dataclass(frozen=True, slots=True, eq=False)
class AccelerationBox:
    """Commanded-acceleration bounds ``u_min <= u <= u_max`` [m/s^2], gravity included, (3,)."""

    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        lo = np.array(self.lower, dtype=float)
        hi = np.array(self.upper, dtype=float)
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def clip(self, u: FloatArray) -> FloatArray:
        """``u`` [m/s^2] (3,) clipped into the box (np.clip is slower for 3-vectors)."""
        return np.minimum(np.maximum(u, self.lower), self.upper)

    def authority(self, direction: FloatArray) -> float:
        """The largest acceleration [m/s^2] the box allows along the unit ``direction``:
        the largest ``t >= 0`` with ``t direction`` inside the box (which holds hover, 0)."""
        t = math.inf
        for a in range(3):
            d = float(direction[a])
            if d > 1e-12:
                t = min(t, float(self.upper[a]) / d)
            elif d < -1e-12:
                t = min(t, float(self.lower[a]) / d)
        return max(t, 0.0)
