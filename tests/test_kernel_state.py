"""The slots and records the controller hands the compiled step (``kernel_state``): one
layout, read the same way by the controller and by the kernels."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.guidance import kernel_state, step_kernel
from waypoint_mpc.guidance.avoidance import BRAKING_BUFFER
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.kernel_state import CommandSettings, StepProgress, StepSettings
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

THRUST = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81]))
ENV = EnvironmentBox(np.array([-5.0, -5.0, -5.0]), np.array([50.0, 50.0, 50.0]))
MISSION = Mission(np.array([[0, 0, 1], [4, 0, 1], [4, 4, 1]], float), 2.5, 0.35)
CORRIDORS = [
    (np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]), np.array([1.0, 1.0])),
    (np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([5.0, -3.8])),
]
BOX = Polytope.from_box([2.0, 1.5, 0.0], [3.0, 2.5, 3.0], name="box")


def _controller(mode: str) -> GuidanceController:
    """Every setting distinct, so that two swapped slots could not read back right."""
    config = ControllerConfig(
        environment=ENV,
        thrust=THRUST,
        avoidance=mode,  # type: ignore[arg-type]
        period=0.125,
        perception_radius=1.75,
        obstacle_margin=0.0625,
        braking_fraction=0.55,
        max_obstacles=7,
        max_moving_obstacles=3,
        mass=1.3,
        heading=0.2,
        gravity=9.75,
    )
    corridors = CORRIDORS if mode == "corridor" else None
    return GuidanceController(config, MISSION, [BOX], corridors=corridors)


@pytest.mark.parametrize(
    ("layout", "renamed"),
    [(StepSettings, {}), (StepProgress, {}), (CommandSettings, {"period": "COMMAND_PERIOD"})],
)
def test_each_slot_constant_is_its_fields_position(layout: type, renamed: dict[str, str]) -> None:
    fields: tuple[str, ...] = layout._fields  # type: ignore[attr-defined]
    for position, name in enumerate(fields):
        assert getattr(kernel_state, renamed.get(name, name.upper())) == position, name


@pytest.mark.parametrize(
    ("mode", "code"),
    [
        ("face", step_kernel.MODE_FACE),
        ("separating", step_kernel.MODE_SEPARATING),
        ("corridor", step_kernel.MODE_CORRIDOR),
    ],
)
def test_what_the_controller_fills_reads_back_by_name_as_its_setting(mode: str, code: int) -> None:
    ctl = _controller(mode)
    cfg = ctl.config
    settings = StepSettings(*ctl._settings.tolist())
    assert settings == StepSettings(
        speed=2.5,
        detection_radius=0.35,
        period=0.125,
        perception_radius=1.75,
        face_margin=0.0625,
        braking_fraction=0.55,
        braking_buffer=BRAKING_BUFFER,
        mode=float(code),
        max_obstacles=7.0,
        max_moving_obstacles=3.0,
    )
    assert ctl._settings[kernel_state.SPEED] == MISSION.speed
    assert ctl._settings[kernel_state.FACE_MARGIN] == cfg.face_margin
    command = CommandSettings(*ctl._command_settings.tolist())
    assert command == CommandSettings(period=0.125, mass=1.3, heading=0.2, gravity=9.75)


@pytest.mark.parametrize("mode", ["face", "separating", "corridor"])
def test_the_progress_codes_read_back_as_the_controllers_progress(mode: str) -> None:
    ctl = _controller(mode)
    start = np.array([3.9, 0.3, 1.0])  # in the second waypoint's ball, inside corridor 1
    ctl.reset(start, np.zeros(3))
    assert StepProgress(*ctl._codes.tolist()) == StepProgress(
        target=ctl.progress.target,
        finished=0,
        perceived_before=0,
        leg=0,
        has_plan=0,
        rows_before=-1,
    )
    out = ctl.step(start, np.zeros(3))
    codes = StepProgress(*ctl._codes.tolist())
    assert codes.target == out.diagnostics.target == 2
    assert codes.finished == int(out.diagnostics.finished) == 0
    if mode == "face":
        assert codes.perceived_before == len(out.diagnostics.faces) == 1  # the box, 1.2 m
    else:
        assert codes.has_plan == 1
    if mode == "corridor":
        assert codes.leg == out.diagnostics.corridor == 1
    if mode == "separating":
        # One obstacle with rows: 2 half-spaces per stage (its own and the one before).
        assert codes.rows_before == 2 * ctl.model.horizon
        assert out.diagnostics.obstacles == (0,)


def test_the_kernels_read_the_slots_by_name_only() -> None:
    source = Path(step_kernel.__file__).read_text()
    literal = re.compile(r"\b(settings|progress|scalars)\[\s*\d")
    assert literal.findall(source) == []


def test_a_record_shares_the_controllers_arrays() -> None:
    ctl = _controller("separating")
    before = ctl._free_response.copy()
    ctl.step(np.array([0.0, 0.0, 1.0]), np.array([0.5, 0.0, 0.0]))
    # The kernel wrote through its record into the controller's own buffers.
    assert not np.array_equal(ctl._free_response, before)
    assert ctl._speeds[0] > 0.0
