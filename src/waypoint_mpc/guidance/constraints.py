"""Thrust limits of the QP: the thrust box, the tilt pyramid, and the acceleration limits
they give (docs/method.md §3, §8).

Two thrust limits: :class:`ThrustBox`, a box in ground components (the study's, eq. 3.5, and
its prism inscribed in the tilt cone), and :class:`ThrustPyramid`, the square pyramid
inscribed in the tilt cone and the magnitude ball, whose lateral authority grows with the
vertical thrust (docs/method.md §8.2). Both give an :class:`AccelerationBox`: the box
``u_min <= u <= u_max`` and, for the pyramid, its coupled rows
``|u_a - c_a| <= k (u_z - c_z)`` (a = x, y) about the apex ``c`` (zero thrust).

The environment box is part of the world: :mod:`waypoint_mpc.world.environment`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.world.environment import box_corners

FloatArray = NDArray[np.float64]

PYRAMID_FACES = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))
"""The pyramid's four lateral rows per stage, in row order: (axis, sign) of ``sign u_axis``
in ``sign (u_a - c_a) - k (u_z - c_z) <= 0`` (docs/method.md §8.2)."""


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
class ThrustPyramid:
    """The tilt pyramid: thrust ``F`` [N] (ground frame) with ``F_lo <= F_z <= F_hi cos(phi)``
    and ``|F_x|, |F_y| <= F_z tan(phi) / sqrt(2)`` (docs/method.md §8.2).

    It lies inside the set ``tilt <= phi, F_lo <= |F| <= F_hi`` (its four top corners on the
    tilt cone and the magnitude ball), and its lateral authority grows with ``F_z``:
    ``F_z tan(phi) / sqrt(2)`` on each axis, where the prism of :meth:`ThrustBox.from_envelope`
    keeps ``F_lo tan(phi) / sqrt(2)`` at every thrust.

    Attributes:
        max_tilt: ``phi`` [rad], in (0, pi/2).
        min_thrust: ``F_lo`` [N] > 0.
        max_thrust: ``F_hi`` [N], with ``F_hi cos(phi) > F_lo``.
    """

    max_tilt: float
    min_thrust: float
    max_thrust: float

    def __post_init__(self) -> None:
        phi, lo, hi = self.max_tilt, self.min_thrust, self.max_thrust
        if not (np.isfinite(phi) and 0.0 < phi < math.pi / 2):
            raise ConfigError(
                "controller.thrust.max_tilt", phi, "tilt limit must be in (0, 90) degrees"
            )
        if not (np.isfinite(lo) and lo > 0.0):
            raise ConfigError(
                "controller.thrust.min_thrust",
                lo,
                "must be > 0 [N]: the pyramid's apex is zero thrust, its base F_z = F_lo",
            )
        if not (np.isfinite(hi) and hi * math.cos(phi) > lo):
            raise ConfigError(
                "controller.thrust.max_thrust",
                hi,
                f"F_hi cos(phi_max) = {hi * math.cos(phi) if np.isfinite(hi) else hi:.4g} N must "
                f"exceed F_lo = {lo:.4g} N so that the pyramid has a height "
                f"(F_hi > {lo / math.cos(phi):.4g} N)",
            )

    @property
    def lateral_slope(self) -> float:
        """``k = tan(phi) / sqrt(2)``: the lateral bound per newton of vertical thrust."""
        return math.tan(self.max_tilt) / math.sqrt(2.0)

    @property
    def top(self) -> float:
        """``F_hi cos(phi)`` [N], the largest vertical thrust."""
        return self.max_thrust * math.cos(self.max_tilt)

    @property
    def lower(self) -> FloatArray:
        """The bounding box's lower corner [N] (3,): ``[-k F_top, -k F_top, F_lo]``."""
        h = self.lateral_slope * self.top
        return np.array([-h, -h, self.min_thrust])

    @property
    def upper(self) -> FloatArray:
        """The bounding box's upper corner [N] (3,): ``[k F_top, k F_top, F_top]``."""
        h = self.lateral_slope * self.top
        return np.array([h, h, self.top])

    def lateral_authority(self, vertical_thrust: float) -> float:
        """The thrust [N] allowed on x or on y at the vertical thrust ``F_z`` [N]."""
        return self.lateral_slope * vertical_thrust

    def acceleration_box(self, mass: float, gravity: float = GRAVITY) -> AccelerationBox:
        """The pyramid in commanded acceleration ``u = F/m - g e3`` [m/s^2]: ``u_z`` in
        ``[F_lo/m - g, F_top/m - g]`` and ``|u_a| <= k (u_z + g)`` (apex ``-g e3``).

        Refuses a pyramid that cannot hold hover (``m g`` outside ``[F_lo, F_top]``).
        """
        if not (np.isfinite(mass) and mass > 0.0):
            raise ConfigError("vehicle.mass", mass, "must be a finite number > 0 [kg]")
        weight = mass * gravity
        if not (self.min_thrust <= weight <= self.top):
            raise ConfigError(
                "controller.thrust",
                {
                    "max_tilt_deg": math.degrees(self.max_tilt),
                    "min_thrust": self.min_thrust,
                    "max_thrust": self.max_thrust,
                },
                f"cannot hold hover: the pyramid's vertical thrust [{self.min_thrust:.4g}, "
                f"{self.top:.4g}] N (F_lo to F_hi cos(phi_max)) must contain m g = "
                f"{weight:.4g} N",
            )
        g = np.array([0.0, 0.0, -gravity])
        return AccelerationBox(
            lower=self.lower / mass + g,
            upper=self.upper / mass + g,
            lateral_slope=self.lateral_slope,
            apex=g,
        )


ThrustLimits = ThrustBox | ThrustPyramid
"""Either form of ``controller.thrust``."""


def lateral_authority_at_hover(
    thrust: ThrustLimits, mass: float, gravity: float = GRAVITY
) -> tuple[FloatArray, FloatArray]:
    """The lateral thrust range [N] on x and y, each ``(lower (2,), upper (2,))``, of the
    vehicle hovering: the box's own bounds, or ``+-k m g`` for the pyramid."""
    if isinstance(thrust, ThrustPyramid):
        h = thrust.lateral_authority(mass * gravity)
        return np.array([-h, -h]), np.array([h, h])
    return np.asarray(thrust.lower[:2], dtype=float), np.asarray(thrust.upper[:2], dtype=float)


@dataclass(frozen=True, slots=True, eq=False)
class AccelerationBox:
    """Commanded-acceleration limits [m/s^2], gravity included: the box ``u_min <= u <=
    u_max`` (3,), and with ``lateral_slope`` ``k > 0`` the tilt pyramid inside it,
    ``|u_a - c_a| <= k (u_z - c_z)`` for a = x, y, ``c`` the ``apex`` (the acceleration at
    zero thrust, ``-g e3``, or shifted with the box by :meth:`shifted`). Under the pyramid
    ``lower``, ``upper`` are its bounding box on x, y (reports), and only their z bounds
    and the pyramid rows constrain (the bounding box is implied by them).
    """

    lower: FloatArray
    upper: FloatArray
    lateral_slope: float = 0.0
    apex: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        lo = np.array(self.lower, dtype=float)
        hi = np.array(self.upper, dtype=float)
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        apex = np.array(self.apex, dtype=float)
        apex.setflags(write=False)
        object.__setattr__(self, "apex", apex)

    @property
    def pyramid(self) -> bool:
        """True under the tilt pyramid (docs/method.md §8.2)."""
        return self.lateral_slope > 0.0

    @property
    def rows_lower(self) -> FloatArray:
        """The bounds of the QP's box rows: ``lower``, with x, y at -inf under the pyramid
        (its rows bound them; keeping both would make the top corners degenerate)."""
        if not self.pyramid:
            return self.lower
        return np.array([-math.inf, -math.inf, self.lower[2]])

    @property
    def rows_upper(self) -> FloatArray:
        """``upper``, with x, y at +inf under the pyramid (see :attr:`rows_lower`)."""
        if not self.pyramid:
            return self.upper
        return np.array([math.inf, math.inf, self.upper[2]])

    def pyramid_array(self) -> FloatArray:
        """``[k, c_x, c_y, c_z]`` (4,): what the compiled kernels read (``step_kernel``)."""
        return np.array([self.lateral_slope, *self.apex.tolist()])

    def shifted(self, acceleration: FloatArray) -> AccelerationBox:
        """The limits moved by ``acceleration`` [m/s^2] (3,): the net accelerations ``u + d``
        under a steady disturbance ``d`` (docs/method.md §11.3), apex included."""
        return AccelerationBox(
            lower=self.lower + acceleration,
            upper=self.upper + acceleration,
            lateral_slope=self.lateral_slope,
            apex=self.apex + acceleration,
        )

    def corners(self) -> FloatArray:
        """The limits' vertices (8, 3) [m/s^2]: the box's corners, or under the pyramid the
        corners of its squares at the least and greatest vertical acceleration."""
        if not self.pyramid:
            lo, hi = self.lower, self.upper
            return np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
        cx, cy = float(self.apex[0]), float(self.apex[1])
        out = []
        for z in (float(self.lower[2]), float(self.upper[2])):
            w = float(self.lateral_bound(z))
            out += [[cx + sx * w, cy + sy * w, z] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
        return np.array(out)

    def diameter(self) -> float:
        """The largest difference [m/s^2] of two accelerations within the limits (the
        greatest distance between two of their :meth:`corners`: a convex polytope's
        diameter is attained at vertices): the box's diagonal ``|u_max - u_min|``, or the
        pyramid's top diagonal ``2 F_hi sin(phi) / m`` at the study's magnitudes."""
        c = self.corners()
        return float(np.max(np.linalg.norm(c[:, None, :] - c[None, :, :], axis=2)))

    def lateral_bound(self, vertical: FloatArray | float) -> FloatArray | float:
        """``k (u_z - c_z)`` [m/s^2]: the pyramid's half-width about the apex at the vertical
        acceleration ``u_z`` (scalar or array)."""
        return self.lateral_slope * (vertical - float(self.apex[2]))

    def contains(self, u: FloatArray, tolerance: float = 0.0) -> bool:
        """``u`` [m/s^2] (3,) inside the limits (within ``tolerance``)."""
        if np.any(u < self.lower - tolerance) or np.any(u > self.upper + tolerance):
            return False
        if not self.pyramid:
            return True
        h = float(self.lateral_bound(float(u[2])))
        return bool(np.all(np.abs(u[:2] - self.apex[:2]) <= h + tolerance))

    def clip(self, u: FloatArray) -> FloatArray:
        """``u`` [m/s^2] (3,) clipped into the limits: the box (np.clip is slower for
        3-vectors), then under the pyramid x and y into ``c_a +- k (u_z - c_z)`` at the
        clipped ``u_z`` (a point of the pyramid, not its projection; docs/method.md §8.2)."""
        out = np.minimum(np.maximum(u, self.rows_lower), self.rows_upper)
        if self.pyramid:
            h = self.lateral_slope * (float(out[2]) - float(self.apex[2]))
            for a in range(2):
                c = float(self.apex[a])
                out[a] = min(max(float(out[a]), c - h), c + h)
        return out

    def sample_limits(self, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The bounds [m/s^2] (n, 3) each command of ``u`` (n, 3) had to respect: the box's,
        or under the pyramid x and y at ``c_a -+ k (u_z - c_z)`` for that command's ``u_z``
        (for saturation in the analysis)."""
        n = u.shape[0]
        lower = np.tile(self.lower, (n, 1))
        upper = np.tile(self.upper, (n, 1))
        if self.pyramid and n:
            h = np.asarray(self.lateral_bound(u[:, 2]), dtype=float)
            for a in range(2):
                lower[:, a] = self.apex[a] - h
                upper[:, a] = self.apex[a] + h
        return lower, upper

    def hover_lateral_authority(self) -> float:
        """The least lateral acceleration [m/s^2] available on x or y at hover (``u = 0``):
        the box's nearest lateral bound, or the pyramid's half-width there, ``k g``."""
        if not self.pyramid:
            return float(np.min(np.abs([self.lower[:2], self.upper[:2]])))
        h = float(self.lateral_bound(0.0))
        return max(h - float(np.max(np.abs(self.apex[:2]))), 0.0)

    def largest_norm(self) -> float:
        """The largest ``|u|`` [m/s^2] the limits allow: the box's farthest corner, or the
        pyramid's farthest vertex (its four corners at the lowest and at the highest
        ``u_z``)."""
        if not self.pyramid:
            return float(np.linalg.norm(np.maximum(np.abs(self.lower), np.abs(self.upper))))
        largest = 0.0
        for z in (float(self.lower[2]), float(self.upper[2])):
            h = float(self.lateral_bound(z))
            x = abs(float(self.apex[0])) + h
            y = abs(float(self.apex[1])) + h
            largest = max(largest, math.sqrt(x * x + y * y + z * z))
        return largest

    def authority(self, direction: FloatArray) -> float:
        """The largest acceleration [m/s^2] the limits allow along the unit ``direction``:
        the largest ``t >= 0`` with ``t direction`` inside them (which hold hover, 0). Under
        the pyramid its rows ``t (s d_a - k d_z) <= s c_a - k c_z`` join the z bounds (the
        compiled twin is ``step_kernel.pyramid_authority``)."""
        lower, upper = self.rows_lower, self.rows_upper
        t = math.inf
        for a in range(3):
            d = float(direction[a])
            if d > 1e-12:
                t = min(t, float(upper[a]) / d)
            elif d < -1e-12:
                t = min(t, float(lower[a]) / d)
        if self.pyramid:
            k = self.lateral_slope
            dz, cz = float(direction[2]), float(self.apex[2])
            for a, sign in PYRAMID_FACES:
                rate = sign * float(direction[a]) - k * dz
                if rate > 1e-12:
                    t = min(t, (sign * float(self.apex[a]) - k * cz) / rate)
        return max(t, 0.0)
