"""The ``vehicles`` and ``fleet`` sections: many vehicles in one world on one clock
(docs/fleet.md, docs/scenarios.md §2 "vehicles and fleet").

A scenario with ``vehicles`` flies each entry as a vehicle of its own: the entry's name,
plant, vehicle, mission and controller overrides on top of the scenario's other sections
(world, environment, disturbance, wind, simulation limits, planning), all in one world
and on one clock (``waypoint_mpc.fleet``). Without ``vehicles`` a scenario flies exactly
as it always has. ``Scenario.vehicle_scenario`` makes one entry's single-vehicle scenario;
``Scenario.fleet_problems`` lists what makes a fleet unflyable (the loader refuses the
first, ``check`` reports them all), with the codes defined here.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field

from waypoint_mpc.scenarios.field_types import RunName, StrictModel, number_range
from waypoint_mpc.scenarios.sections import MissionSpec, PlantKind, VehicleSpec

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
    stall_rule: bool = True
    """In flight, a vehicle standing still for ``stall_after_s`` next to another takes a
    detour to its right (docs/fleet.md §4, ``fleet.stall``); false: never."""
    stall_after_s: Annotated[float, number_range(ge=1.0, le=3600.0)] = 20.0
    """[s] how long a vehicle stands still (below 0.1 m/s) next to another before the stall
    rule acts: longer than the waits of a fleet that resolves by itself (the 64-agent swap
    stands up to 12.6 s; docs/fleet.md §4)."""
    max_neighbours: Annotated[int, Field(ge=1, le=64)] = 8
    """The nearest other vehicles each controller gives separating rows (2 N rows each)."""


VEHICLE_NAME_REPEATED = "vehicle-name-repeated"
VEHICLES_TOO_CLOSE = "vehicles-too-close"
FLEET_INVALID = "fleet-invalid"
"""The kinds of ``Scenario.fleet_problems`` (``check``'s finding codes)."""
