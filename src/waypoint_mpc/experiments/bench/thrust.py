"""What the tilt pyramid's rows cost the controller step (docs/method.md §8.2).

One run measures both limits on the same measured states: roof-inspection (point mass,
perception 1.5 m) is flown once with the study's Table A box; its measured states are then
replayed into two fresh controllers, the box's and the default tilt pyramid's (35 deg),
stepping them in alternation, state by state, so that the machine's load falls on both
alike. Each controller keeps its own memory (its previous input), so the QPs are those
each would solve on that path. The figures are the medians of ``step_time_s`` (the whole
step, compiled preparation, DAQP and the command) per mode, and their ratio.
"""

from __future__ import annotations

import statistics
from typing import Any

from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import simulate

TABLE_A = "controller.thrust={min: [-1.0, -1.0, 2.0], max: [1.0, 1.0, 19.81]}"
PYRAMID = (
    "controller.thrust={shape: pyramid, max_tilt_deg: 35.0, min_thrust: 2.0, max_thrust: 19.81}"
)


def _replayed_step_times(mode: str, repeats: int) -> tuple[float, float]:
    """Median step times [s] of the box's and the pyramid's controller on the box flight's
    measured states, ``repeats`` passes, alternating which steps first."""
    base = ["plant=point-mass", "controller.perception_radius=1.5", f"controller.avoidance={mode}"]
    box_scenario = load_scenario("roof-inspection", [*base, TABLE_A])
    pyramid_scenario = load_scenario("roof-inspection", [*base, PYRAMID])
    flight = simulate(
        box_scenario.build_controller(),
        box_scenario.build_plant(),
        box_scenario.build_simulation_config(),
    )
    states = list(zip(flight.positions, flight.velocities, strict=True))
    times: dict[str, list[float]] = {"box": [], "pyramid": []}
    for repeat in range(repeats):
        controllers = {
            "box": box_scenario.build_controller(),
            "pyramid": pyramid_scenario.build_controller(),
        }
        order = ["box", "pyramid"] if repeat % 2 == 0 else ["pyramid", "box"]
        for name in order:
            controllers[name].reset(states[0][0], states[0][1])
        for p, v in states:
            for name in order:
                out = controllers[name].step(p, v)
                if repeat:  # the first pass warms the caches and DAQP's workspaces
                    times[name].append(out.diagnostics.step_time_s)
    return statistics.median(times["box"]), statistics.median(times["pyramid"])


def pyramid_step_benchmark(repeats: int = 4) -> dict[str, Any]:
    """``pyramid_step_us_*``, ``box_step_us_*`` [us] and ``pyramid_step_cost_*`` (their
    ratio) for the face and separating modes, and the rows the pyramid adds per stage."""
    out: dict[str, Any] = {"pyramid_rows_per_stage": 4}
    for mode in ("face", "separating"):
        box, pyramid = _replayed_step_times(mode, repeats)
        out[f"box_step_us_{mode}"] = box * 1e6
        out[f"pyramid_step_us_{mode}"] = pyramid * 1e6
        out[f"pyramid_step_cost_{mode}"] = pyramid / box
    return out
