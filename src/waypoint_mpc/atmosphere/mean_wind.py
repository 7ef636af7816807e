"""The steady mean wind and its shear with height (docs/wind.md §1).

``U(z) = U_ref f(z)``: the wind given at the reference height ``h_ref`` scaled by the shear
law of the height ``z`` [m] above the ground (z = 0):

- ``none``: ``f = 1``;
- ``power``: ``f = (z / h_ref)^alpha`` (the wind-engineering power law; alpha = 1/7 over
  open terrain), 0 at and below the ground;
- ``log``: ``f = ln(z / z0) / ln(h_ref / z0)`` (the neutral logarithmic profile, roughness
  length ``z0``), 0 at and below ``z0``.

The whole vector is scaled, the vertical part too (a mean updraft shears like the rest).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


class ShearLaw(enum.Enum):
    """How the mean wind grows with height."""

    NONE = "none"
    POWER = "power"
    LOG = "log"


@dataclass(frozen=True, slots=True, eq=False)
class MeanWind:
    """A steady wind [m/s], ground frame, given at ``reference_height`` [m].

    Attributes:
        velocity: the wind at the reference height [m/s] (3,).
        reference_height: [m] > 0 (10 m: the meteorological standard height).
        shear: the shear law.
        exponent: the power law's alpha (>= 0).
        roughness_length: the log law's z0 [m] (> 0, below ``reference_height``).
    """

    velocity: FloatArray = field(default_factory=lambda: np.zeros(3))
    reference_height: float = 10.0
    shear: ShearLaw = ShearLaw.NONE
    exponent: float = 1.0 / 7.0
    roughness_length: float = 0.03

    def __post_init__(self) -> None:
        v = np.array(self.velocity, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ConfigError("wind.mean", self.velocity, "must be 3 finite numbers [m/s]")
        v.setflags(write=False)
        object.__setattr__(self, "velocity", v)
        if not (math.isfinite(self.reference_height) and self.reference_height > 0.0):
            raise ConfigError(
                "wind.reference_height", self.reference_height, "must be a finite number > 0 [m]"
            )
        if not (math.isfinite(self.exponent) and self.exponent >= 0.0):
            raise ConfigError("wind.shear_exponent", self.exponent, "must be a finite number >= 0")
        z0 = self.roughness_length
        if not (math.isfinite(z0) and 0.0 < z0 < self.reference_height):
            raise ConfigError(
                "wind.roughness_length",
                z0,
                f"must be > 0 and below the reference height ({self.reference_height:g} m) [m]",
            )

    def factor(self, height: float) -> float:
        """The shear factor ``f(z)`` at ``height`` [m] (1 at the reference height)."""
        if self.shear is ShearLaw.NONE:
            return 1.0
        if self.shear is ShearLaw.POWER:
            return (height / self.reference_height) ** self.exponent if height > 0.0 else 0.0
        z0 = self.roughness_length
        if height <= z0:
            return 0.0
        return math.log(height / z0) / math.log(self.reference_height / z0)

    def at(self, height: float) -> FloatArray:
        """The mean wind [m/s] (3,) at ``height`` [m]."""
        return self.velocity * self.factor(height)

    @property
    def speed(self) -> float:
        """|U_ref| [m/s]."""
        return float(np.linalg.norm(self.velocity))

    @property
    def heading(self) -> float:
        """Direction the horizontal mean wind blows towards [rad] from +x (0 in calm air):
        the Dryden longitudinal axis u (docs/wind.md §2)."""
        vx, vy = float(self.velocity[0]), float(self.velocity[1])
        return math.atan2(vy, vx) if vx * vx + vy * vy > 0.0 else 0.0
