"""The pre-flight check of the air (docs/wind.md §6): does the thrust box leave the
vehicle the lateral authority to hold station against the mean wind's drag plus three
standard deviations of turbulence? ``preflight`` reports it as ``wind-authority``."""

from __future__ import annotations

import numpy as np

from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.scenarios.schema import Scenario


def wind_authority_problem(scenario: Scenario, thrust: ThrustBox) -> str | None:
    """Why the thrust box cannot hold the vehicle against the mean wind plus 3 sigma of
    turbulence at the mission's highest waypoint (hovering, level, thrust m g), or None
    when it can (or the scenario has no wind)."""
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
    short = []
    for i, axis in enumerate("xy"):
        needed = -force[i]
        if not (thrust.lower[i] <= needed <= thrust.upper[i]):
            short.append(
                f"{axis}: {needed:.3g} N needed, thrust range [{thrust.lower[i]:.3g}, "
                f"{thrust.upper[i]:.3g}] N"
            )
    if not short:
        return None
    return (
        f"the mean wind {float(np.linalg.norm(mean)):.3g} m/s at {height:g} m plus 3 sigma_u = "
        f"{3.0 * sigma:.3g} m/s of turbulence gives {float(np.linalg.norm(force[:2])):.3g} N "
        f"of lateral drag on the hovering vehicle, beyond the thrust box's lateral authority "
        f"({'; '.join(short)}): it will be blown off its waypoints in the gusts; widen "
        "controller.thrust's lateral bounds or fly in less wind"
    )
