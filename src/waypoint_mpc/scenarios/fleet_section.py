"""The ``vehicles`` and ``fleet`` sections: many vehicles in one world on one clock
(docs/fleet.md, docs/scenarios.md §2 "vehicles and fleet").

A scenario with ``vehicles`` flies each entry as a vehicle of its own: the entry's name,
plant, vehicle, mission and controller overrides on top of the scenario's other sections
(world, environment, disturbance, wind, simulation limits, planning), all in one world
and on one clock (``waypoint_mpc.fleet``). Without ``vehicles`` a scenario flies exactly
as it always has. :func:`vehicle_scenario` makes one entry's single-vehicle scenario;
:func:`fleet_problems` lists what makes a fleet unflyable (the loader refuses the first,
``check`` reports them all).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import Field, ValidationError

from waypoint_mpc.scenarios.field_types import RunName, StrictModel, number_range
from waypoint_mpc.scenarios.problems import ScenarioError, validation_problems
from waypoint_mpc.scenarios.sections import ControllerSpec, MissionSpec, PlantKind, VehicleSpec

if TYPE_CHECKING:
    from waypoint_mpc.scenarios.schema import Scenario

MAX_VEHICLES = 256
"""Most vehicles a fleet scenario may hold."""


class FleetVehicleSpec(StrictModel):
    """One vehicle of a fleet: its own name, plant, vehicle, mission and controller
    overrides; everything else is the scenario's."""

    name: RunName
    """The vehicle's name, unique in the fleet (its results go to vehicles/<name>/)."""
    plant: PlantKind | None = None
    """What flies: point-mass or quadrotor; null: the scenario's plant."""
    vehicle: VehicleSpec | None = None
    """The vehicle's preset and overrides; null: the scenario's vehicle."""
    mission: MissionSpec
    """The vehicle's waypoints, speed, detection radius and heading; it starts at rest at
    its first waypoint."""
    controller: dict[str, Any] = {}  # noqa: RUF012 (pydantic copies defaults)
    """Fields of the controller section that differ for this vehicle (the rest are the
    scenario's controller's); checked as that section's fields are."""


class FleetSpec(StrictModel):
    """How the vehicles of ``vehicles`` share the air (docs/fleet.md)."""

    separation_m: Annotated[float, number_range(le=1000.0, domain_gt=0.0)] = 1.0
    """The least distance [m] between two vehicles' centres: each is a ball of this diameter
    to the others; closer is a collision."""
    communication_period_s: Annotated[float, number_range(gt=0.0, le=60.0)] | None = None
    """Each vehicle broadcasts its predicted plan this often [s]: a whole number of
    controller periods; null: every controller period."""
    communication_delay_s: Annotated[float, number_range(ge=0.0, le=60.0)] = 0.0
    """A broadcast reaches the others this long [s] after it was sent: a whole number of
    controller periods."""
    delay_margin_m: Annotated[float, number_range(ge=0.0, le=1000.0)] | None = None
    """Added to each vehicle's half of the separation [m] against the age of the received
    plans; null: |u_max - u_min| tau^2 / 2 with tau = period - T + delay (0 when the plans
    are exchanged every controller period without delay; docs/fleet.md §3)."""
    right_hand_rule: bool = True
    """Before the flight, each vehicle adds a via-point to its right where its route first
    meets others' (docs/fleet.md §4): encounters turn into roundabouts; false: the routes
    as planned (symmetric encounters may deadlock)."""
    right_hand_ring: Annotated[float, number_range(ge=1.0, le=20.0)] = 2.5
    """The right-hand rule's ring: the via-points of m + 1 vehicles meeting at one place
    lie this many separations apart per vehicle around it (docs/fleet.md §4)."""
    max_neighbours: Annotated[int, Field(ge=1, le=64)] = 8
    """The nearest other vehicles each controller gives separating rows (2 N rows each)."""


def vehicle_scenario(scenario: Scenario, index: int) -> Scenario:
    """Vehicle ``index`` of ``scenario.vehicles`` as a single-vehicle scenario: its name,
    plant, vehicle, mission and controller overrides on the scenario's other sections.

    Raises:
        ConfigError: the merged controller section is invalid (field
            ``vehicles.<index>.controller.<field>``).
    """
    assert scenario.vehicles is not None
    entry = scenario.vehicles[index]
    controller = scenario.controller
    if entry.controller:
        merged = {**scenario.controller.model_dump(), **entry.controller}
        try:
            controller = ControllerSpec.model_validate(merged)
        except ValidationError as exc:
            problems = [
                (f"vehicles.{index}.controller.{path}", value, reason)
                for path, value, reason in validation_problems(exc)
            ]
            raise ScenarioError(problems) from None
    return scenario.model_copy(
        update={
            "name": entry.name,
            "plant": entry.plant or scenario.plant,
            "vehicle": entry.vehicle or scenario.vehicle,
            "mission": entry.mission,
            "controller": controller,
            "vehicles": None,
            "fleet": None,
        }
    )


VEHICLE_NAME_REPEATED = "vehicle-name-repeated"
VEHICLES_TOO_CLOSE = "vehicles-too-close"
FLEET_INVALID = "fleet-invalid"
"""The kinds of :func:`fleet_problems` (``check``'s finding codes)."""


def fleet_problems(scenario: Scenario) -> list[tuple[str, str, object, str]]:
    """What makes ``scenario``'s fleet unflyable, each as ``(kind, field, value, reason)``:
    two vehicles with one name, vehicles starting closer than the separation, a vehicle
    whose controller cannot separate (not ``separating``, or ``perception_radius`` 0),
    or controllers that do not share one clock (period) and horizon."""
    vehicles = scenario.vehicles or []
    fleet = scenario.fleet or FleetSpec()
    out: list[tuple[str, str, object, str]] = []
    seen: dict[str, int] = {}
    for i, v in enumerate(vehicles):
        if v.name in seen:
            out.append(
                (
                    VEHICLE_NAME_REPEATED,
                    f"vehicles.{i}.name",
                    v.name,
                    f"vehicles {seen[v.name]} and {i} have one name: give every vehicle its own",
                )
            )
        else:
            seen[v.name] = i
    starts = np.array(
        [v.mission.waypoints[0] if v.mission.waypoints else (np.nan,) * 3 for v in vehicles],
        dtype=float,
    )
    s = fleet.separation_m
    for i in range(len(vehicles)):
        for j in range(i + 1, len(vehicles)):
            gap = float(np.linalg.norm(starts[i] - starts[j]))
            if gap < s:
                out.append(
                    (
                        VEHICLES_TOO_CLOSE,
                        f"vehicles.{j}.mission.waypoints.0",
                        [float(x) for x in starts[j]],
                        f"starts {gap:.3g} m from vehicle {i} ({vehicles[i].name}), closer "
                        f"than fleet.separation_m = {s:g} m",
                    )
                )
    periods, horizons = set(), set()
    for i in range(len(vehicles)):
        try:
            flown = vehicle_scenario(scenario, i)
        except ScenarioError as exc:  # the merged controller section
            out += [(FLEET_INVALID, *problem) for problem in exc.problems]
            continue
        c = flown.controller
        periods.add(c.period)
        horizons.add(c.horizon)
        if len(vehicles) > 1 and c.avoidance.value != "separating":
            out.append(
                (
                    FLEET_INVALID,
                    f"vehicles.{i}.controller.avoidance",
                    c.avoidance.value,
                    "a fleet's vehicles separate with per-stage half-spaces: use separating",
                )
            )
        sensed = (
            flown.sensors.preset.value != "ideal"
            or c.estimator.value != "exact"
            or c.disturbance_model.value != "none"
            or flown.simulation.command_delay_s > 0.0
        )
        if sensed:
            out.append(
                (
                    FLEET_INVALID,
                    f"vehicles.{i}",
                    flown.name,
                    "a fleet flies the exact state: sensors, estimators, disturbance models "
                    "and command delays are not flown in fleets (docs/fleet.md §7)",
                )
            )
        if len(vehicles) > 1 and c.perception_radius <= 0.0:
            out.append(
                (
                    FLEET_INVALID,
                    f"vehicles.{i}.controller.perception_radius",
                    c.perception_radius,
                    "0 switches avoidance off, the other vehicles included: give it > 0",
                )
            )
    if len(periods) > 1:
        out.append(
            (
                FLEET_INVALID,
                "vehicles",
                sorted(periods),
                "every vehicle steps on one clock: give them one controller.period",
            )
        )
    if len(horizons) > 1:
        out.append(
            (
                FLEET_INVALID,
                "vehicles",
                sorted(horizons),
                "the plans are exchanged stage by stage: give every vehicle one controller.horizon",
            )
        )
    return out
