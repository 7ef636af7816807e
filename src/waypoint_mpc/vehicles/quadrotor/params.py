"""Physical parameters of the quadrotor (Table V, docs/quadrotor.md), validated once.

Body frame S_B: origin at the centre of mass, x forward, y left, z up along the rotor
axes. Rotor numbering and spin (both layouts), seen from above (looking down -z_B):

- ``RotorLayout.X`` (default): rotors on the diagonals, rotor ``i`` at azimuth
  ``45 deg + 90 deg (i - 1)`` from x_B counter-clockwise: 1 front-left, 2 rear-left,
  3 rear-right, 4 front-right.
- ``RotorLayout.PLUS``: rotors on the axes, rotor ``i`` at azimuth ``90 deg (i - 1)``:
  1 front (+x_B), 2 left (+y_B), 3 rear, 4 right.

Default spin directions ``(+1, -1, +1, -1)``: ``+1`` means the propeller turns
counter-clockwise about +z_B (seen from above), so its drag torque on the airframe is
clockwise, ``-k_t w^2`` about z_B. Opposite rotors share a spin, adjacent ones differ, so
the four reaction torques cancel at equal speeds.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY

FloatArray = NDArray[np.float64]

RPM_TO_RAD_PER_S = 2.0 * math.pi / 60.0
"""Conversion factor from revolutions per minute to rad/s."""


class RotorLayout(enum.Enum):
    """Where the four rotors sit relative to the body axes (see the module docstring)."""

    X = "x"
    PLUS = "plus"


def _readonly(array: FloatArray) -> FloatArray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def _positive_finite(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ConfigError(name, value, f"must be a finite number > 0 [{unit}]")
    return v


@dataclass(frozen=True, slots=True, eq=False)
class QuadrotorParams:
    """Rigid body, rotor and motor constants of a quadrotor; SI units, body frame S_B.

    Attributes:
        mass: vehicle mass m [kg].
        inertia: inertia matrix J about the centre of mass, body axes [kg m^2], (3, 3),
            symmetric positive definite.
        arm_length: distance l from the centre of mass to each rotor hub [m].
        motor_time_constant: first-order motor-drive lag tau [s]: ``w' = (w_cmd - w)/tau``.
        max_rotor_speed: rotor speed limit w_max [rad/s]; commands are clipped to [0, w_max].
        k_f: rotor force constant, thrust ``k_f w^2`` [N/(rad/s)^2].
        k_t: rotor moment constant, drag torque ``k_t w^2`` [N m/(rad/s)^2].
        layout: rotor placement, ``RotorLayout.X`` (default) or ``RotorLayout.PLUS``.
        spin_directions: per rotor, +1 counter-clockwise / -1 clockwise about +z_B, (4,).
        gravity: magnitude of gravity g [m/s^2].
    """

    mass: float
    inertia: FloatArray
    arm_length: float
    motor_time_constant: float
    max_rotor_speed: float
    k_f: float
    k_t: float
    layout: RotorLayout = RotorLayout.X
    spin_directions: FloatArray = field(default_factory=lambda: np.array([1.0, -1.0, 1.0, -1.0]))
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", _positive_finite("quadrotor.mass", self.mass, "kg"))
        set_(self, "arm_length", _positive_finite("quadrotor.arm_length", self.arm_length, "m"))
        set_(
            self,
            "motor_time_constant",
            _positive_finite("quadrotor.motor_time_constant", self.motor_time_constant, "s"),
        )
        set_(
            self,
            "max_rotor_speed",
            _positive_finite("quadrotor.max_rotor_speed", self.max_rotor_speed, "rad/s"),
        )
        set_(self, "k_f", _positive_finite("quadrotor.k_f", self.k_f, "N/(rad/s)^2"))
        set_(self, "k_t", _positive_finite("quadrotor.k_t", self.k_t, "N m/(rad/s)^2"))
        set_(self, "gravity", _positive_finite("quadrotor.gravity", self.gravity, "m/s^2"))
        set_(self, "inertia", _readonly(_checked_inertia(self.inertia)))
        if not isinstance(self.layout, RotorLayout):
            raise ConfigError(
                "quadrotor.layout", self.layout, "must be RotorLayout.X or RotorLayout.PLUS"
            )
        set_(self, "spin_directions", _readonly(_checked_spins(self.spin_directions)))
        if self.max_thrust < self.mass * self.gravity:
            raise ConfigError(
                "quadrotor.max_rotor_speed",
                self.max_rotor_speed,
                f"the four rotors give at most 4 k_f w_max^2 = {self.max_thrust:.4g} N, below "
                f"the weight m g = {self.mass * self.gravity:.4g} N; raise max_rotor_speed or "
                "k_f, or lower the mass",
            )

    def _key(self) -> tuple[object, ...]:
        return (
            self.mass,
            self.inertia.tobytes(),
            self.arm_length,
            self.motor_time_constant,
            self.max_rotor_speed,
            self.k_f,
            self.k_t,
            self.layout,
            self.spin_directions.tobytes(),
            self.gravity,
        )

    def __eq__(self, other: object) -> bool:
        """Value equality (the generated one would compare arrays element-wise)."""
        if not isinstance(other, QuadrotorParams):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @classmethod
    def table_v(cls) -> QuadrotorParams:
        """The study's vehicle (Table V, docs/quadrotor.md), X layout, 10000 rpm speed limit."""
        return cls(
            mass=1.0,
            inertia=np.diag([0.02, 0.02, 0.03]),
            arm_length=0.2,
            motor_time_constant=0.01,
            max_rotor_speed=10000.0 * RPM_TO_RAD_PER_S,
            k_f=3.13e-5,
            k_t=7.5e-7,
        )

    @property
    def max_rotor_thrust(self) -> float:
        """Thrust of one rotor at w_max, ``k_f w_max^2`` [N]."""
        return self.k_f * self.max_rotor_speed**2

    @property
    def max_thrust(self) -> float:
        """Collective thrust with every rotor at w_max, ``4 k_f w_max^2`` [N]."""
        return 4.0 * self.max_rotor_thrust

    @property
    def weight(self) -> float:
        """Weight ``m g`` [N]."""
        return self.mass * self.gravity

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the weight, ``sqrt(m g / (4 k_f))`` [rad/s]."""
        return math.sqrt(self.weight / (4.0 * self.k_f))

    @property
    def rotor_positions(self) -> FloatArray:
        """Rotor hub positions in body axes [m], (4, 3), row i = rotor i+1 (all z = 0)."""
        offset = math.pi / 4.0 if self.layout is RotorLayout.X else 0.0
        azimuth = offset + 0.5 * math.pi * np.arange(4)
        pos = np.zeros((4, 3))
        pos[:, 0] = self.arm_length * np.cos(azimuth)
        pos[:, 1] = self.arm_length * np.sin(azimuth)
        # Remove the 1e-17 residue of cos(pi/2) so hand-derived allocations compare exactly.
        pos[np.abs(pos) < 1e-15] = 0.0
        return _readonly(pos)


def _checked_inertia(value: object) -> FloatArray:
    try:
        J = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("quadrotor.inertia", value, "must be a 3x3 matrix [kg m^2]") from None
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        raise ConfigError("quadrotor.inertia", value, "must be a finite 3x3 matrix [kg m^2]")
    if not np.allclose(J, J.T, rtol=1e-12, atol=1e-15):
        raise ConfigError(
            "quadrotor.inertia",
            J.tolist(),
            "must be symmetric (an inertia matrix equals its transpose)",
        )
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 0.0:
        raise ConfigError(
            "quadrotor.inertia",
            J.tolist(),
            f"must be positive definite (principal moments {eig.tolist()} must all be > 0)",
        )
    # Triangle inequality of principal moments: a real mass distribution needs
    # J_a + J_b >= J_c for every permutation.
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-12):
        raise ConfigError(
            "quadrotor.inertia",
            J.tolist(),
            f"principal moments {eig.tolist()} violate J1 + J2 >= J3, which every rigid body obeys",
        )
    return J


def _checked_spins(value: object) -> FloatArray:
    try:
        s = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            "quadrotor.spin_directions", value, "must be 4 signs (+1 or -1)"
        ) from None
    if s.shape != (4,) or not np.all(np.abs(s) == 1.0):
        raise ConfigError("quadrotor.spin_directions", s.tolist(), "must be 4 signs (+1 or -1)")
    if s.sum() != 0.0:
        raise ConfigError(
            "quadrotor.spin_directions",
            s.tolist(),
            "two rotors must spin each way, or yaw cannot be controlled at hover",
        )
    if s[0] != s[2] or s[1] != s[3]:
        raise ConfigError(
            "quadrotor.spin_directions",
            s.tolist(),
            "opposite rotors (1 and 3, 2 and 4) must share a spin direction, or roll/pitch "
            "and yaw cannot be allocated independently",
        )
    return s
