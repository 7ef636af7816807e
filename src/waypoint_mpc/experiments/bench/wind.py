"""What real air costs the quadrotor's real-time factor (figures, never assertions;
docs/wind.md §9; the goal: at most 20 %).

The time is the process's CPU time (``time.process_time``), not the wall clock: on a
shared machine other work stretches the wall clock of a run by up to a factor of two,
but it adds no CPU seconds to this process (only some cache and clock contention).
Each figure is the median over many repeats, with its quartiles.

- **Closed loop** (the headline, ``wind_cost_closed_loop``: the quadrotor's real-time
  factor in a flight): roof-inspection on the quadrotor (perception 1.5 m) in
  :data:`WIND_SETTINGS`, controller and plant. Beside every period the wind plant flies,
  the still-air plant flies the same segment from the same state under the same command
  (in alternating order, its result dropped), both timed: the difference is what the air
  adds to that flight, and the cost is that difference over the flight's own CPU time,
  ``1 - rtf_wind / rtf_without_the_air``. The same flight with and without the air's
  arithmetic: the controller's work is the same in both.
- **Two flights** (``wind_cost_two_flights``): the same mission flown in still air and in
  that air, alternating, ``1 - rtf_wind / rtf_still`` per pair. The air makes another,
  longer flight (844 steps instead of 560) with other QPs (the guidance works harder
  against the air), so this figure also holds the controller's extra work: it is what a
  user sees, not what the air model costs.
- **Plant alone** (``wind_cost_plant``): the plant holding a hover command for 20 s in
  0.1 s periods, in the same two airs, alternating: the cost with no controller to
  share it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.experiments.bench.quadrotor_rtf import rtf_quadrotor_plant
from waypoint_mpc.guidance.commands import ThrustCommand
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import simulate
from waypoint_mpc.vehicles.base import FlightSegment
from waypoint_mpc.vehicles.quadrotor.plant import QuadrotorPlant, QuadrotorState

FloatArray = NDArray[np.float64]

WIND_SETTINGS = ("wind.mean=[1.0, 0.5, 0.0]", "wind.turbulence.intensity=light")
"""The air of the wind keys: a 1.1 m/s mean wind, light turbulence, published drag."""
ROOF = ("plant=quadrotor", "controller.perception_radius=1.5")
CLOSED_LOOP_REPEATS = 9
"""Closed-loop flights of each kind (about 0.3 s of CPU time each)."""
PLANT_PAIRS = 31
"""Pairs of 20 s plant-alone hovers (about 25 ms of CPU time a pair)."""


@dataclass(frozen=True, slots=True)
class AirCost:
    """Real-time factors [simulated s per CPU s] (medians over the pairs) and the cost."""

    rtf_still: float
    rtf_wind: float
    cost: float
    """Median over the pairs of ``1 - rtf_wind / rtf_still``."""
    cost_quartiles: tuple[float, float]
    pairs: int


def paired_cost(still: Callable[[], float], wind: Callable[[], float], pairs: int) -> AirCost:
    """The cost from ``pairs`` alternating calls of ``still`` and ``wind``, each returning
    the real-time factor of one run (module docstring)."""
    rtfs = np.empty((pairs, 2))
    for i in range(pairs):
        if i % 2 == 0:
            rtfs[i, 0] = still()
            rtfs[i, 1] = wind()
        else:
            rtfs[i, 1] = wind()
            rtfs[i, 0] = still()
    costs = 1.0 - rtfs[:, 1] / rtfs[:, 0]
    q25, q50, q75 = np.percentile(costs, [25.0, 50.0, 75.0])
    return AirCost(
        rtf_still=float(np.median(rtfs[:, 0])),
        rtf_wind=float(np.median(rtfs[:, 1])),
        cost=float(q50),
        cost_quartiles=(float(q25), float(q75)),
        pairs=pairs,
    )


def _closed_loop_rtf(scenario: Any, plant: Any) -> Callable[[], float]:
    """One closed-loop flight of ``scenario`` on the (warm) ``plant``, timed in CPU time."""

    def fly() -> float:
        controller = scenario.build_controller()
        config = scenario.build_simulation_config()
        start = time.process_time()
        result = simulate(controller, plant, config)
        return float(result.duration / (time.process_time() - start))

    return fly


class _ShadowedPlant:
    """``plant`` with ``shadow`` flying every segment beside it (the same state, command
    and time; the result dropped), each call timed in CPU time [s]."""

    def __init__(self, plant: QuadrotorPlant, shadow: QuadrotorPlant) -> None:
        self.plant = plant
        self.shadow = shadow
        self.plant_seconds = 0.0
        self.shadow_seconds = 0.0
        self.calls = 0

    @property
    def name(self) -> str:
        return self.plant.name

    @property
    def mass(self) -> float:
        return self.plant.mass

    def initial_state(self, position: FloatArray, velocity: FloatArray) -> QuadrotorState:
        return self.plant.initial_state(position, velocity)

    def fly(
        self, state: QuadrotorState, command: ThrustCommand, time_s: float, duration: float
    ) -> FlightSegment[QuadrotorState]:
        self.calls += 1
        if self.calls % 2:  # alternate which of the two meets the cache the controller left
            self._fly_shadow(state, command, time_s, duration)
        start = time.process_time()
        segment = self.plant.fly(state, command, time_s, duration)
        self.plant_seconds += time.process_time() - start
        if not self.calls % 2:
            self._fly_shadow(state, command, time_s, duration)
        return segment

    def _fly_shadow(
        self, state: QuadrotorState, command: ThrustCommand, time_s: float, duration: float
    ) -> None:
        start = time.process_time()
        self.shadow.fly(state, command, time_s, duration)
        self.shadow_seconds += time.process_time() - start


def same_flight_cost(scenario: Any, shadow: QuadrotorPlant) -> float:
    """``1 - rtf_wind / rtf_without_the_air`` of one closed-loop flight of ``scenario``,
    ``shadow`` its plant without the air (module docstring)."""
    plant = _ShadowedPlant(scenario.build_plant(), shadow)
    controller = scenario.build_controller()
    config = scenario.build_simulation_config()
    start = time.process_time()
    simulate(controller, plant, config)
    flight = time.process_time() - start - plant.shadow_seconds
    return (plant.plant_seconds - plant.shadow_seconds) / flight


def _summary(costs: FloatArray) -> tuple[float, float, float]:
    """Median and quartiles."""
    q25, q50, q75 = np.percentile(costs, [25.0, 50.0, 75.0])
    return float(q50), float(q25), float(q75)


def quadrotor_wind_benchmark(
    closed_loop_repeats: int = CLOSED_LOOP_REPEATS, plant_pairs: int = PLANT_PAIRS
) -> dict[str, Any]:
    """The figures of the module docstring: ``wind_cost_closed_loop`` (and its quartiles
    ``_q25``, ``_q75``, and ``_repeats``), ``wind_cost_two_flights`` with
    ``rtf_quadrotor_still`` and ``rtf_quadrotor_wind`` (medians [simulated s per CPU s]),
    and ``wind_cost_plant`` with ``rtf_quadrotor_plant``, ``rtf_quadrotor_plant_wind``."""
    still = load_scenario("roof-inspection", list(ROOF))
    windy = load_scenario("roof-inspection", [*ROOF, *WIND_SETTINGS])
    shadow = still.build_plant()
    same_flight_cost(windy, shadow)  # warm: numba's cache loads
    closed = np.array([same_flight_cost(windy, shadow) for _ in range(closed_loop_repeats)])
    flights = []
    for scenario in (still, windy):
        plant = scenario.build_plant()
        simulate(scenario.build_controller(), plant, scenario.build_simulation_config())  # warm
        flights.append(_closed_loop_rtf(scenario, plant))
    two = paired_cost(flights[0], flights[1], closed_loop_repeats)
    plants = [still.build_plant(), windy.build_plant()]
    hovers = [
        lambda plant=plant: rtf_quadrotor_plant(20.0, plant, clock=time.process_time)
        for plant in plants
    ]
    alone = paired_cost(hovers[0], hovers[1], plant_pairs)
    cost, q25, q75 = _summary(closed)
    return {
        "wind_cost_closed_loop": cost,
        "wind_cost_closed_loop_q25": q25,
        "wind_cost_closed_loop_q75": q75,
        "wind_cost_closed_loop_repeats": closed_loop_repeats,
        "rtf_quadrotor_still": two.rtf_still,
        "rtf_quadrotor_wind": two.rtf_wind,
        "wind_cost_two_flights": two.cost,
        "wind_cost_two_flights_q25": two.cost_quartiles[0],
        "wind_cost_two_flights_q75": two.cost_quartiles[1],
        "rtf_quadrotor_plant": alone.rtf_still,
        "rtf_quadrotor_plant_wind": alone.rtf_wind,
        "wind_cost_plant": alone.cost,
        "wind_cost_plant_q25": alone.cost_quartiles[0],
        "wind_cost_plant_q75": alone.cost_quartiles[1],
        "wind_cost_plant_pairs": alone.pairs,
    }
