"""``simulate`` flying the plain configuration (quadrotor or point mass) in the compiled
closed loop (``vehicles.quadrotor.closed_loop``) against its general loop (``SimulationConfig(
compiled_loop=False)``, the second implementation): the same SimulationResult, every array,
event and exit, on real scenarios that finish, hit the time limit, leave the environment and
diverge, with and without a constant force, with workspace set-ups, softened steps and
overspeed episodes, across buffer boundaries and with every exit check decided in Python.
The solve and step times are clock readings: only their shapes and signs are compared."""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np
import pytest

from waypoint_mpc import load_scenario, simulate
from waypoint_mpc.guidance import daqp_calls
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.simulation import EventKind, ExitStatus, SimulationConfig, SimulationResult
from waypoint_mpc.vehicles.quadrotor import closed_loop
from waypoint_mpc.vehicles.quadrotor.closed_loop import fly_compiled, plain_closed_loop
from waypoint_mpc.world.polytope import Polytope

pytestmark = pytest.mark.skipif(not daqp_calls.AVAILABLE, reason="daqp layouts not readable")

CLOCKS = ("solve_times", "step_times")


def _assert_same(compiled: SimulationResult, general: SimulationResult) -> None:
    for f in dataclasses.fields(SimulationResult):
        a, b = getattr(compiled, f.name), getattr(general, f.name)
        if f.name in CLOCKS:
            assert a.shape == b.shape and np.all(a > 0.0), f.name
        elif isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, f.name
            assert np.array_equal(a, b), f.name
        elif isinstance(a, dict):
            assert list(a) == list(b), f.name
            for key in a:
                assert np.array_equal(a[key], b[key]), (f.name, key)
                assert np.asarray(a[key]).dtype == np.asarray(b[key]).dtype, (f.name, key)
        else:
            assert a == b, f.name


def _both(
    controller: Any, plant: Any, config: SimulationConfig, **start: Any
) -> tuple[SimulationResult, SimulationResult]:
    """simulate on the compiled loop (asserted taken), then on the general loop."""
    taken: list[int] = []
    fly = closed_loop.fly_compiled

    def counted(*args: Any, **kwargs: Any) -> Any:
        taken.append(1)
        return fly(*args, **kwargs)

    closed_loop.fly_compiled = counted  # type: ignore[assignment]
    try:
        assert plain_closed_loop(controller(), plant)
        compiled = simulate(controller(), plant, config, **start)
        general = simulate(
            controller(), plant, dataclasses.replace(config, compiled_loop=False), **start
        )
    finally:
        closed_loop.fly_compiled = fly  # type: ignore[assignment]
    assert taken == [1]
    return compiled, general


# Each case: overrides of a built-in quadrotor scenario, the exit, the events it must show.
CASES = [
    ("roof-inspection", [], ExitStatus.COMPLETED, {"waypoint-reached"}),
    ("thesis-a2", ["mission.speed=4"], ExitStatus.COMPLETED, {"waypoint-reached"}),
    ("roof-inspection", ["simulation.max_time=7"], ExitStatus.TIME_LIMIT, {"waypoint-reached"}),
    (  # a constant force the MPC does not know: softened steps, an overspeed, out of the box
        "roof-inspection",
        ["disturbance.force=[12.0, 0.0, 0.0]"],
        ExitStatus.LEFT_ENVIRONMENT,
        {"softened", "overspeed"},
    ),
    (  # beyond the plant's speed guard within the first period
        "roof-inspection",
        ["disturbance.force=[0.0, 0.0, -900.0]"],
        ExitStatus.PLANT_DIVERGED,
        {"overspeed", "plant"},
    ),
]


@pytest.mark.parametrize("plant", ["quadrotor", "point-mass"])
@pytest.mark.parametrize(
    ("name", "overrides", "exit_status", "kinds"),
    CASES,
    ids=["roof-completes", "a2-completes", "time-limit", "force-leaves", "diverges"],
)
def test_simulate_flies_the_plain_configuration_compiled_with_the_general_loops_result(
    name: str, overrides: list[str], exit_status: ExitStatus, kinds: set[str], plant: str
) -> None:
    scenario = load_scenario(name, [f"plant={plant}", *overrides])
    compiled, general = _both(
        scenario.build_controller, scenario.build_plant(), scenario.build_simulation_config()
    )
    _assert_same(compiled, general)
    assert compiled.exit_status is exit_status
    assert kinds <= {e.kind.value for e in compiled.events}


def test_new_workspaces_an_initial_state_and_small_buffers_fly_alike(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A turned box on roof-inspection's path (faces off the axes: the compiled step hands
    back for new DAQP workspaces), a flight started off the first waypoint and moving, and
    buffers of 7 steps (many hand-backs at chunk boundaries)."""
    scenario = load_scenario("roof-inspection", ["plant=quadrotor", "simulation.max_time=12"])
    turned = Polytope.from_vertices(
        np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
        + np.array([0.0, 2.0, 6.0])
    )
    config, mission = scenario.build_controller_config(), scenario.build_mission()
    obstacles = [*scenario.build_obstacles(), turned]
    codes: Counter[int] = Counter()
    fly = closed_loop._fly

    def counted(*args: Any) -> Any:
        out = fly(*args)
        codes[out[1]] += 1
        return out

    monkeypatch.setattr(closed_loop, "_fly", counted)
    monkeypatch.setattr(closed_loop, "CHUNK_STEPS", 7)
    compiled, general = _both(
        lambda: GuidanceController(config, mission, obstacles),
        scenario.build_plant(),
        scenario.build_simulation_config(),
        initial_position=np.array(mission.waypoints[0]) + np.array([0.2, -0.1, 0.3]),
        initial_velocity=np.array([0.5, 0.0, -0.2]),
    )
    _assert_same(compiled, general)
    assert codes[closed_loop.compiled_step.NEED_HARD] and codes[closed_loop.CHUNK_FULL] >= 10


def test_exit_checks_decided_in_python_decide_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the band wider than any flight (every period's exit checks handed to
    simulate's own numpy checks), the compiled flight still settles and ends as the general
    loop does."""
    monkeypatch.setattr(closed_loop, "EXIT_BAND", 1e9)
    scenario = load_scenario("thesis-a2", ["plant=quadrotor"])
    compiled, general = _both(
        scenario.build_controller, scenario.build_plant(), scenario.build_simulation_config()
    )
    _assert_same(compiled, general)
    assert compiled.exit_status is ExitStatus.COMPLETED
    assert compiled.events[-1].kind is EventKind.WAYPOINT_REACHED


@pytest.mark.parametrize("plant", ["quadrotor", "point-mass"])
def test_only_the_plain_configuration_flies_compiled(plant: str) -> None:
    roof = load_scenario("roof-inspection", [f"plant={plant}"])
    assert plain_closed_loop(roof.build_controller(), roof.build_plant())
    holds = [0.0] * (len(roof.mission.waypoints) - 1) + [1.0]  # a timed mission
    for overrides in (
        ["controller.avoidance=separating"],
        ["wind.mean=[1.0, 0.0, 0.0]"],
        [f"mission.holds_s={holds}"],
    ):
        other = load_scenario("roof-inspection", [f"plant={plant}", *overrides])
        assert not plain_closed_loop(other.build_controller(), other.build_plant()), overrides


def test_the_compiled_closed_loop_refuses_what_it_does_not_fly() -> None:
    scenario = load_scenario("roof-inspection", ["controller.avoidance=separating"])
    with pytest.raises(ValueError, match="plain configuration"):
        fly_compiled(
            scenario.build_controller(), scenario.build_plant(), 10, 1.0, 0.1, 1.0,
            lambda p, v: (False, False, False),
        )  # fmt: skip
