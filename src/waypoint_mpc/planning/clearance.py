"""The default clearance: how far from obstacles a route should keep, from the vehicle.

``c = margin + v T + (v sin(eps))^2 / (2 a_lat)``, with

- ``v T``: the distance flown during one control period ``T`` [s] at the cruise speed
  ``v`` [m/s], before the controller can react to anything;
- ``(v sin(eps))^2 / (2 a_lat)``: the lateral distance needed to cancel a heading error
  ``eps`` at speed ``v`` with the lateral acceleration ``a_lat`` [m/s^2] the vehicle can
  spare. A route turns at its via-points; the MPC tracks straight legs and its velocity
  direction settles on a new leg within a few periods, so for a moment it points up to
  ``eps`` (20 degrees by default) off the leg, towards the obstacle the route bends around;
- ``margin`` [m]: the vehicle's radius and its steady tracking error (0.3 m by default).

For ``v = 3 m/s``, ``a_lat = 1 m/s^2``, ``T = 0.1 s``: ``0.3 + 0.3 + 0.53 = 1.13 m``. The full
braking distance ``v^2 / (2 a_lat)`` (4.5 m there) would be far too conservative: the route
never points at an obstacle, and the controller's own obstacle constraints (docs/method.md §4) still
act on every step; the planner only has to keep their job easy.
"""

from __future__ import annotations

import math

from waypoint_mpc.errors import ConfigError


def default_clearance(
    speed: float,
    lateral_acceleration: float = 1.0,
    period: float = 0.1,
    *,
    heading_error_deg: float = 20.0,
    margin: float = 0.3,
) -> float:
    """Clearance [m] for a vehicle cruising at ``speed`` [m/s] (see the module docstring).

    Args:
        speed: cruise speed ``v`` [m/s], > 0.
        lateral_acceleration: ``a_lat`` [m/s^2] the vehicle can use sideways, > 0.
        period: the controller's sampling period ``T`` [s], >= 0.
        heading_error_deg: ``eps`` [deg] in [0, 90].
        margin: [m] >= 0, added for the vehicle's size and tracking error.
    """
    checks = (
        ("speed", speed, speed > 0.0 and math.isfinite(speed), "must be a finite speed > 0"),
        (
            "lateral_acceleration",
            lateral_acceleration,
            lateral_acceleration > 0.0 and math.isfinite(lateral_acceleration),
            "must be a finite acceleration > 0",
        ),
        ("period", period, period >= 0.0 and math.isfinite(period), "must be >= 0"),
        (
            "heading_error_deg",
            heading_error_deg,
            0.0 <= heading_error_deg <= 90.0,
            "must be an angle in [0, 90] degrees",
        ),
        ("margin", margin, margin >= 0.0 and math.isfinite(margin), "must be >= 0"),
    )
    for field, value, ok, reason in checks:
        if not ok:
            raise ConfigError(f"default_clearance.{field}", value, reason)
    lateral_speed = speed * math.sin(math.radians(heading_error_deg))
    return margin + speed * period + lateral_speed**2 / (2.0 * lateral_acceleration)
