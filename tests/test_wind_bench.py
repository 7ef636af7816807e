"""The measurement of real air's cost (``experiments.bench.wind``, docs/wind.md §9): its
arithmetic on made-up real-time factors worked by hand, and the shadow plant, which must
leave the flight it times unchanged. No timing assertions (machines differ)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.experiments.bench.wind import _ShadowedPlant, paired_cost
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.simulation import simulate


def test_the_cost_is_the_median_of_each_pairs_cost_and_the_order_alternates() -> None:
    """Pairs (still, wind): (100, 80), (100, 90), (50, 20): costs 0.2, 0.1, 0.6, median 0.2,
    quartiles 0.15 and 0.4 (linear interpolation); the medians of the factors 100 and 80.
    The even pairs fly still air first, the odd ones the wind first."""
    calls: list[str] = []

    def source(label: str, values: list[float]) -> Any:
        it: Iterator[float] = iter(values)

        def fly() -> float:
            calls.append(label)
            return next(it)

        return fly

    cost = paired_cost(source("still", [100.0, 100.0, 50.0]), source("wind", [80.0, 90.0, 20.0]), 3)
    assert cost.cost == pytest.approx(0.2)
    assert cost.cost_quartiles == pytest.approx((0.15, 0.4))
    assert (cost.rtf_still, cost.rtf_wind, cost.pairs) == (100.0, 80.0, 3)
    assert calls == ["still", "wind", "wind", "still", "still", "wind"]


def test_the_shadow_plant_leaves_the_timed_flight_unchanged() -> None:
    """A 2 s windy hop flown on its plant alone and with the still-air plant beside it."""
    data = {
        "name": "hop",
        "plant": "quadrotor",
        "mission": {"speed": 1.0, "waypoints": [[0, 0, 5], [2, 0, 5]]},
        "environment": {"min": [-10, -10, 0], "max": [10, 10, 10]},
        "simulation": {"max_time": 2.0},
        "planning": {"enabled": False},
        "wind": {"mean": [1.0, 0.0, 0.0], "turbulence": {"intensity": "light"}},
    }
    windy = scenario_from_dict(data)
    still = scenario_from_dict({k: v for k, v in data.items() if k != "wind"})
    alone = simulate(windy.build_controller(), windy.build_plant(), windy.build_simulation_config())
    shadowed = _ShadowedPlant(windy.build_plant(), still.build_plant())
    beside = simulate(windy.build_controller(), shadowed, windy.build_simulation_config())
    assert np.array_equal(alone.positions, beside.positions)
    assert np.array_equal(alone.path_positions, beside.path_positions)
    assert shadowed.calls == alone.n_steps and shadowed.shadow_seconds > 0.0
