"""Fleet benchmarks (figures, never assertions; docs/fleet.md §8): for N = 2, 8 and 32
point-mass agents, the antipodal swap, two flows crossing at right angles and a random
static world (seed 0), each flown once after a warm-up.

Keys, each a mapping from N to its figure: ``fleet_success_rate`` (the share of the three
scenarios flown collision-free with every vehicle completed), ``fleet_min_separation_m``
(the least separation over the three, on the dense paths), ``fleet_agent_step_us_median``
(the per-agent step median of the swap: building the stage obstacles from the received
plans and the controller step), ``fleet_agent_step_cpu_us_median`` and ``_p99`` (the same
in the thread's CPU time, which a shared machine's preemption does not lengthen),
``fleet_swap_mission_time_s``, ``fleet_swap_completed``, ``fleet_swap_collision_free``.
"""

from __future__ import annotations

from typing import Any

from waypoint_mpc.evaluation.fleet_runs import FleetOutcome, run_fleet_scenario
from waypoint_mpc.scenarios.fleet_generators import (
    crossing_scenario,
    random_fleet_scenario,
    swap_scenario,
)
from waypoint_mpc.scenarios.loading import scenario_from_dict

SIZES = (2, 8, 32)


def _fly(data: dict[str, Any]) -> FleetOutcome:
    return run_fleet_scenario(scenario_from_dict(data, str(data["name"])))


def fleet_benchmarks(sizes: tuple[int, ...] = SIZES) -> dict[str, Any]:
    """The fleet figures (module docstring)."""
    _fly(swap_scenario(2))  # warm-up: the compiled kernels loaded before anything is timed
    success: dict[str, float] = {}
    separation: dict[str, float | None] = {}
    step: dict[str, float] = {}
    cpu: dict[str, float] = {}
    cpu_p99: dict[str, float] = {}
    swap_time: dict[str, float | None] = {}
    swap_completed: dict[str, bool] = {}
    swap_clean: dict[str, bool] = {}
    for n in sizes:
        outcomes = [
            _fly(swap_scenario(n)),
            _fly(crossing_scenario(n)),
            _fly(random_fleet_scenario(n, seed=0)),
        ]
        key = str(n)
        success[key] = sum(o.result.completed and o.result.collision_free for o in outcomes) / 3
        separation[key] = min(o.result.separation.min_separation_m for o in outcomes)
        swap = outcomes[0].summary()["fleet"]
        step[key] = swap["agent_step_us_median"]
        cpu[key] = swap["agent_step_cpu_us_median"]
        cpu_p99[key] = swap["agent_step_cpu_us_p99"]
        swap_time[key] = swap["mission_time_s"]
        swap_completed[key] = swap["completed"]
        swap_clean[key] = swap["collision_free"]
    return {
        "fleet_success_rate": success,
        "fleet_min_separation_m": separation,
        "fleet_agent_step_us_median": step,
        "fleet_agent_step_cpu_us_median": cpu,
        "fleet_agent_step_cpu_us_p99": cpu_p99,
        "fleet_swap_mission_time_s": swap_time,
        "fleet_swap_completed": swap_completed,
        "fleet_swap_collision_free": swap_clean,
    }
