"""The limits that bound a run's size over several fields (docs/scenarios.md §3, "Run
size"): what no single field's range shows."""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.errors import short_repr
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.scenarios.field_types import (
    ACCELERATION_LIMIT,
    MAX_CONTROL_STEPS,
    MAX_FACE_ROWS,
    MAX_LOG_SAMPLES,
    MAX_RK4_STEPS,
    MAX_TIME,
    MIN_SPEED,
)
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import PlantKind
from waypoint_mpc.scenarios.timing import flying_time_limit
from waypoint_mpc.scenarios.wind_section import wind_problems


def _time_limit(scenario: Scenario) -> float:
    """The run's time limit [s]: ``simulation.max_time``, else as ``default_time_limit``
    computes it from the mission (3 x the flying time + holds + 20 s)."""
    if scenario.simulation.max_time is not None:
        return scenario.simulation.max_time
    mission = scenario.mission
    points = np.array(mission.waypoints, dtype=float).reshape(-1, 3)
    speed = mission.speed if mission.speed > 0.0 else math.inf  # refused elsewhere
    return flying_time_limit(points, speed, mission.leg_speeds, mission.holds_s)


def budget_problems(scenario: Scenario) -> list[tuple[str, object, str]]:
    """The limits that bound a run's size, over several fields (docs/scenarios.md §3,
    "Run size"): the time limit, the controller steps, log samples and integration steps
    it implies, and the acceleration each thrust bound and the disturbance give per kg.
    Every field is in range already (the schema); this finds what no single field shows."""
    out: list[tuple[str, object, str]] = []
    speed = scenario.mission.speed
    if 0.0 < speed < MIN_SPEED:
        out.append(("mission.speed", speed, f"must be >= {MIN_SPEED} m/s (1 cm/s)"))
        return out
    controller = scenario.controller
    if controller.avoidance is AvoidanceMode.FACE:
        # An axis-aligned box's face folds into the environment rows; any other obstacle
        # may add a row per stage (docs/method.md §10.1).
        inline = sum(spec.box is None for spec in scenario.obstacles)
        n_general = inline + int(np.count_nonzero(~scenario.file_obstacles().is_box))
        rows = controller.horizon * (6 + n_general)
        if rows > MAX_FACE_ROWS:
            out.append(
                (
                    "controller.horizon",
                    controller.horizon,
                    f"with avoidance: face and {n_general} obstacles other than axis-aligned "
                    f"boxes the QP could have N x (6 + those obstacles) = {rows} rows, more "
                    f"than {MAX_FACE_ROWS}; shorten the horizon, use fewer such obstacles "
                    "or separating avoidance",
                )
            )
    sim = scenario.simulation
    field = "simulation.max_time"
    limit = _time_limit(scenario)
    given = sim.max_time is not None
    what = "" if given else " (null: computed from the mission's length and speeds)"
    if not math.isfinite(limit) or limit > MAX_TIME:
        out.append(
            (
                field,
                sim.max_time if given else short_repr(limit),
                f"the time limit{what} exceeds {MAX_TIME:g} s; give a shorter simulation.max_time",
            )
        )
        return out
    out += wind_problems(scenario.wind, limit)
    counts = [
        (
            "controller.period",
            scenario.controller.period,
            limit / scenario.controller.period,
            MAX_CONTROL_STEPS,
            "controller steps (time limit / period)",
        ),
        (
            "simulation.log_rate",
            sim.log_rate,
            limit * sim.log_rate,
            MAX_LOG_SAMPLES,
            "log samples (time limit x log_rate)",
        ),
    ]
    if scenario.plant is PlantKind.QUADROTOR:
        counts.append(
            (
                "simulation.integration_step",
                sim.integration_step,
                limit / sim.integration_step,
                MAX_RK4_STEPS,
                "RK4 steps (time limit / integration_step)",
            )
        )
    for path, value, count, most, label in counts:
        if count > most:
            out.append(
                (
                    path,
                    value,
                    f"with a time limit of {limit:g} s{what} the run would take "
                    f"{count:.3g} {label}, more than {most:.3g}; shorten simulation.max_time "
                    f"or change {path}",
                )
            )
    mass = scenario.vehicle.resolved_mass
    thrust = scenario.controller.thrust
    bounds: list[tuple[str, float]] = []
    for name in ("min", "max"):
        vector = getattr(thrust, name)
        if vector is not None:
            bounds += [(f"controller.thrust.{name}.{i}", v) for i, v in enumerate(vector)]
    for name in ("min_thrust", "max_thrust"):
        if getattr(thrust, name) is not None:
            bounds.append((f"controller.thrust.{name}", getattr(thrust, name)))
    bounds += [(f"disturbance.force.{i}", v) for i, v in enumerate(scenario.disturbance.force)]
    for path, force in bounds:
        if abs(force) / mass > ACCELERATION_LIMIT:
            out.append(
                (
                    path,
                    force,
                    f"{abs(force) / mass:.4g} m/s^2 on the {mass:g} kg vehicle "
                    f"(vehicle.mass), more than {ACCELERATION_LIMIT:g} m/s^2 (about 100 g)",
                )
            )
    return out
