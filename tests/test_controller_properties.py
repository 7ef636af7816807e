"""Property-based tests of ``GuidanceController.step`` (hypothesis): whatever measured state
it gets, inside the environment, outside it, absurd or not a number, in each avoidance
mode, a step either returns a finite command or raises ConfigError naming the measured
state (only for a state beyond MAX_MEASURED_*) and leaves the controller usable."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.bench.avoidance import leg_corridors
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.controller import (
    MAX_MEASURED_POSITION_M,
    MAX_MEASURED_SPEED_MPS,
    GuidanceController,
)
from waypoint_mpc.scenarios.loading import load_scenario

pytestmark = pytest.mark.xdist_group("test_controller_properties")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): its recorded runs
(module fixture, ~15 s) are flown once."""

EXAMPLES = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

SCENARIO = load_scenario("roof-inspection", ["plant=point-mass"])
LOWER = np.asarray(SCENARIO.environment.min, float)
UPPER = np.asarray(SCENARIO.environment.max, float)


@pytest.fixture(
    scope="module",
    params=[
        pytest.param(m.value, marks=pytest.mark.slow) if m is AvoidanceMode.SEPARATING else m.value
        for m in AvoidanceMode
    ],
)
def controller(request: pytest.FixtureRequest) -> GuidanceController:
    mission = SCENARIO.build_mission()
    obstacles = SCENARIO.build_obstacles()
    config = dataclasses.replace(
        SCENARIO.build_controller_config(), avoidance=AvoidanceMode(request.param)
    )
    corridors = leg_corridors(mission, obstacles) if request.param == "corridor" else None
    built = GuidanceController(config, mission, obstacles, corridors=corridors)
    built.step(mission.waypoints[0], np.zeros(3))  # compiled code loaded once
    return built


def _inside(axis: int) -> st.SearchStrategy[float]:
    return st.floats(float(LOWER[axis]), float(UPPER[axis]))


inside_positions = st.tuples(_inside(0), _inside(1), _inside(2))
plausible_velocities = st.tuples(*[st.floats(-20.0, 20.0)] * 3)
# Anywhere within the bounds step accepts: far outside the environment, very fast.
bounded_positions = st.tuples(*[st.floats(-MAX_MEASURED_POSITION_M, MAX_MEASURED_POSITION_M)] * 3)
bounded_velocities = st.tuples(*[st.floats(-MAX_MEASURED_SPEED_MPS, MAX_MEASURED_SPEED_MPS)] * 3)
# Anything at all: NaN, infinities, beyond the bounds.
any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1.1e6, -2e9, 1.5e3, 1e300]),
)
any_state = st.tuples(st.tuples(*[any_float] * 3), st.tuples(*[any_float] * 3))


def _acceptable(p: tuple[float, ...], v: tuple[float, ...]) -> bool:
    return all(abs(x) <= MAX_MEASURED_POSITION_M for x in p) and all(
        abs(x) <= MAX_MEASURED_SPEED_MPS for x in v
    )


def _assert_finite_command(controller: GuidanceController, p: object, v: object) -> None:
    out = controller.step(p, v)  # type: ignore[arg-type]
    command = out.command
    assert np.all(np.isfinite(command.acceleration)), (p, v, command)
    assert np.all(np.isfinite(command.thrust_vector)), (p, v, command)
    assert math.isfinite(command.tilt) and math.isfinite(command.thrust), (p, v, command)
    box = controller.acceleration_box
    assert np.all(command.acceleration >= box.lower - 1e-9)
    assert np.all(command.acceleration <= box.upper + 1e-9)


@EXAMPLES
@given(states=st.lists(st.tuples(inside_positions, plausible_velocities), min_size=1, max_size=4))
def test_states_inside_the_environment_get_finite_commands(
    controller: GuidanceController, states: list[tuple[tuple[float, ...], tuple[float, ...]]]
) -> None:
    for p, v in states:
        _assert_finite_command(controller, p, v)


@EXAMPLES
@given(p=bounded_positions, v=bounded_velocities)
def test_any_state_within_the_bounds_gets_a_finite_command(
    controller: GuidanceController, p: tuple[float, ...], v: tuple[float, ...]
) -> None:
    _assert_finite_command(controller, p, v)


@EXAMPLES
@given(state=any_state)
def test_any_state_at_all_is_a_finite_command_or_a_config_error(
    controller: GuidanceController, state: tuple[tuple[float, ...], tuple[float, ...]]
) -> None:
    p, v = state
    if _acceptable(p, v):
        _assert_finite_command(controller, p, v)
        return
    with pytest.raises(ConfigError) as info:
        controller.step(p, v)
    assert info.value.field == "measured state"
    assert "measured state" in str(info.value)
    # Refused, and left as it was: the next good sample steps normally.
    _assert_finite_command(controller, SCENARIO.mission.waypoints[0], (0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ("p", "v"),
    [
        ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((0.0, 0.0, 0.0), (0.0, math.inf, 0.0)),
        ((2e6, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((0.0, 0.0, 0.0), (0.0, 0.0, -1001.0)),
    ],
    ids=["nan-position", "inf-velocity", "far", "fast"],
)
def test_a_bad_measured_state_is_named_in_the_error(
    controller: GuidanceController, p: tuple[float, ...], v: tuple[float, ...]
) -> None:
    with pytest.raises(ConfigError, match="measured state"):
        controller.step(p, v)


def test_a_state_that_is_not_numbers_is_a_config_error(controller: GuidanceController) -> None:
    with pytest.raises(ConfigError, match="measured state"):
        controller.step(["a", "b", "c"], (0.0, 0.0, 0.0))  # type: ignore[list-item]
