"""The pre-flight check of the air (docs/wind.md §6): does the thrust box leave the
vehicle the lateral authority to hold station against the mean wind's drag plus three
standard deviations of turbulence? ``preflight`` reports it as ``wind-authority``."""

from __future__ import annotations

import numpy as np

from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.guidance.constraints import (
    ThrustLimits,
    ThrustPyramid,
    lateral_authority_at_hover,
)
from waypoint_mpc.scenarios.schema import Scenario


def wind_authority_problem(scenario: Scenario, thrust: ThrustLimits) -> str | None:
    """Why the thrust limits cannot hold the vehicle against the mean wind plus 3 sigma of
    turbulence at the mission's highest waypoint (hovering, level, thrust m g), or None
    when they can (or the scenario has no wind). The lateral authority is the box's x, y
    range, or the tilt pyramid's at hover thrust, ``+-k m g`` (docs/method.md §8.2)."""
    if scenario.wind is None:
        return None
    field = scenario.wind.build()
    drag = scenario.vehicle.resolved_drag(True)
    height = max(float(w[2]) for w in scenario.mission.waypoints)
    mean = field.mean.at(height)
    horizontal = float(np.hypot(mean[0], mean[1]))
    direction = (
        np.array([mean[0], mean[1], 0.0]) / horizontal
        if horizontal > 0.0
        else np.array([1.0, 0.0, 0.0])
    )
    sigma = 0.0 if field.turbulence is None else float(field.turbulence.parameters.sigma[0])
    wind = mean + 3.0 * sigma * direction
    weight = scenario.vehicle.resolved_mass * GRAVITY
    # Drag on a vehicle at rest in ``wind`` (docs/wind.md §5): c |w| w + k_r T w_xy.
    force = drag.body * float(np.linalg.norm(wind)) * wind
    force[:2] += drag.rotor * weight * wind[:2]
    lower, upper = lateral_authority_at_hover(thrust, scenario.vehicle.resolved_mass, GRAVITY)
    short = []
    for i, axis in enumerate("xy"):
        needed = -force[i]
        if not (lower[i] <= needed <= upper[i]):
            short.append(
                f"{axis}: {needed:.3g} N needed, thrust range [{lower[i]:.3g}, {upper[i]:.3g}] N"
            )
    if not short:
        return None
    if isinstance(thrust, ThrustPyramid):
        limits = (
            f"the tilt pyramid's lateral authority at hover thrust ({weight:.3g} N x "
            f"tan({np.degrees(thrust.max_tilt):.3g} deg) / sqrt 2)"
        )
        fix = "raise controller.thrust's max_tilt_deg"
    else:
        limits = "the thrust box's lateral authority"
        fix = "widen controller.thrust's lateral bounds"
    return (
        f"the mean wind {float(np.linalg.norm(mean)):.3g} m/s at {height:g} m plus 3 sigma_u = "
        f"{3.0 * sigma:.3g} m/s of turbulence gives {float(np.linalg.norm(force[:2])):.3g} N "
        f"of lateral drag on the hovering vehicle, beyond {limits} "
        f"({'; '.join(short)}): it will be blown off its waypoints in the gusts; {fix} "
        "or fly in less wind"
    )
