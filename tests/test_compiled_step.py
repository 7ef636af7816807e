"""The compiled step (DAQP's C solver called from numba, ``guidance.compiled_step``) against
the readable one (DAQP's Python binding, ``guidance.solver``): the same answers bit for bit,
on warm-started QP sequences and on real runs' steps, softened ones included."""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np
import pytest

from waypoint_mpc import load_scenario, simulate
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance import daqp_calls
from waypoint_mpc.guidance.compiled_step import COMMAND_SIZE, solve_slot
from waypoint_mpc.guidance.solver import PRIMAL_TOLERANCE, SolveStatus

pytestmark = pytest.mark.skipif(not daqp_calls.AVAILABLE, reason="daqp layouts not readable")


def test_the_binding_layouts_are_the_ones_read() -> None:
    assert daqp_calls.check_layout()


class _SignalLike(BaseException):
    """What a signal handler raises (KeyboardInterrupt, the command's Terminated)."""


def _wrapped_signal() -> None:
    try:
        raise _SignalLike
    except _SignalLike as signal_exc:
        raise SystemError("returned a result with an exception set") from signal_exc


@pytest.mark.parametrize(
    ("failure", "falls_back"),
    [(_wrapped_signal, False), (_SignalLike, False), (ValueError("bad layout"), True)],
    ids=["signal-wrapped-by-numba", "signal", "layout-error"],
)
def test_a_signal_during_the_layout_check_is_not_taken_for_a_bad_layout(
    monkeypatch: pytest.MonkeyPatch, failure: Any, falls_back: bool
) -> None:
    # The check loads a kernel at import; a SIGTERM landing there surfaces inside numba,
    # wrapped. Swallowed as "layout differs", the command would fly on and never exit.
    def fail(*_: object) -> None:
        if callable(failure) and not isinstance(failure, BaseException):
            failure()
        raise failure

    monkeypatch.setattr(daqp_calls, "_solve_checked", fail)
    if falls_back:
        assert daqp_calls.check_layout() is False
    else:
        with pytest.raises((_SignalLike, SystemError)) as raised:
            daqp_calls.check_layout()
        assert daqp_calls.raised_by_a_signal(raised.value)


def test_compiled_solves_are_the_bindings_on_warm_started_sequences() -> None:
    """20 random QPs, 15 warm-started updates each (bounds moved, some made infeasible,
    rows changed), solved by ``daqp.Model`` and by a compiled workspace: same x, flag and
    iteration count, exactly. (Equality, not a tolerance: any difference fails.)"""
    rng = np.random.default_rng(7)
    n, rows = 6, 12
    for trial in range(20):
        H = np.eye(n) if trial % 2 else (lambda a: a @ a.T + np.eye(n))(rng.standard_normal((n, n)))
        f = rng.standard_normal(n)
        A = rng.standard_normal((rows, n))
        upper, lower = rng.random(rows), -rng.random(rows)
        lower[::3] = -np.inf
        model = daqp.Model()
        model.setup(H, f, A.copy(), upper, lower)
        model.settings = {"primal_tol": PRIMAL_TOLERANCE}
        stage = daqp_calls.DaqpStage(H, rows, rows, 1, rows - 3, (0, n))
        slot = stage.set_up(np.zeros(1, dtype=np.int64), f, A.copy(), upper, lower, 0)
        x, _, flag, info = model.solve()  # the set-up's own QP first (solved as set up)
        got = solve_slot(stage.arrays, slot, f, upper, lower, np.zeros((0, n)), 0)
        assert got == (flag, info["iterations"]) and np.array_equal(stage.x[slot], x)
        A_moved = A.copy()
        rows_id = 0  # names the rows' content: a new id makes the workspace take them
        for k in range(15):
            f = f + 0.3 * rng.standard_normal(n)
            bu = upper + 0.5 * rng.standard_normal(rows)
            bl = np.minimum(lower, bu - 0.1)
            if k % 5 == 3:
                bl[1] = bu[1] + 1.0  # infeasible: the working set is forgotten after it
            new_rows = trial % 2 == 1 and k % 3 == 0
            if new_rows:
                rows_id += 1
                A_moved[-3:] = rng.standard_normal((3, n))
                model.update(A=A_moved, f=f, bupper=bu, blower=bl)
            else:
                model.update(f=f, bupper=bu, blower=bl)
            x, _, flag, info = model.solve()
            if flag != 1:
                model.update(sense=np.zeros(rows, dtype=np.intc))
            got_flag, got_iterations = solve_slot(
                stage.arrays, slot, f, bu, bl, np.ascontiguousarray(A_moved[-3:]), rows_id
            )
            assert (got_flag, got_iterations) == (flag, info["iterations"])
            assert np.array_equal(stage.x[slot], x)


def _states(scenario_name: str, overrides: list[str]) -> tuple[object, np.ndarray, np.ndarray]:
    scenario = load_scenario(scenario_name, overrides)
    result = simulate(
        scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
    )
    return scenario, result.positions[:-1], result.velocities[:-1]


@pytest.mark.parametrize(
    "overrides",
    [
        ["plant=point-mass", "controller.perception_radius=1.5"],
        ["plant=point-mass", "controller.avoidance=separating"],
    ],
    ids=["face", "separating"],
)
def test_the_compiled_step_is_the_readable_one_on_a_real_run(overrides: list[str]) -> None:
    """roof-inspection's measured states, fed to a compiled and a readable controller, with
    every 25th state moved into an obstacle at speed (softened steps, crossed bounds): the
    same commands, increments, slacks and statuses, exactly."""
    scenario, positions, velocities = _states("roof-inspection", overrides)
    compiled = scenario.build_controller()
    assert compiled._compiled is not None
    readable = scenario.build_controller()
    readable._compiled = None
    centre = readable.obstacles.obstacles[0].centre
    statuses = set()
    for k, (p, v) in enumerate(zip(positions, velocities, strict=True)):
        if k % 25 == 24:
            p, v = centre + 0.1, v + 3.0
        a, b = compiled.step(p, v), readable.step(p, v)
        sa, sb = a.diagnostics.solution, b.diagnostics.solution
        statuses.add(sb.status)
        assert sa.status is sb.status and sa.message == sb.message
        assert (sa.exitflag, sa.iterations) == (sb.exitflag, sb.iterations)
        assert np.array_equal(sa.dU, sb.dU) and np.array_equal(sa.slack, sb.slack)
        assert (sa.slack_obstacles_m, sa.slack_ground_m, sa.slack_walls_m) == (
            sb.slack_obstacles_m, sb.slack_ground_m, sb.slack_walls_m,
        )  # fmt: skip
        assert np.array_equal(a.command.attitude, b.command.attitude)
        assert np.array_equal(a.command.acceleration, b.command.acceleration)
        assert a.command.thrust == b.command.thrust
        assert np.array_equal(a.diagnostics.predicted, b.diagnostics.predicted)
    assert SolveStatus.SOFTENED in statuses and SolveStatus.OPTIMAL in statuses


def test_new_obstacles_with_more_general_faces_get_new_compiled_workspaces() -> None:
    """A face-mode flight among boxes is handed a turned obstacle mid-flight (faces off the
    axes: rows the compiled buffers were not sized for): the compiled step sets up new
    workspaces and flies as the readable one (warm starts restart, so to rounding)."""
    from waypoint_mpc.guidance.controller import GuidanceController
    from waypoint_mpc.world.polytope import Polytope

    scenario = load_scenario("roof-inspection", ["plant=point-mass"])
    boxes = list(scenario.build_obstacles())
    turned = Polytope.from_vertices(
        np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
        + np.array([0.0, 2.0, 6.0])
    )
    config, mission = scenario.build_controller_config(), scenario.build_mission()

    def fly(compiled: bool) -> np.ndarray:
        controller = GuidanceController(config, mission, boxes, compiled_solve=compiled)
        p, v = np.array(mission.waypoints[0], dtype=float), np.zeros(3)
        controller.reset(p, v)
        before = controller._compiled
        out = []
        for k in range(40):
            if k == 5:
                controller.replace_obstacles([*boxes, turned])
                assert not compiled or controller._compiled is not before
            u = controller.step(p, v).command.acceleration
            p, v = p + 0.1 * v + 0.005 * u, v + 0.1 * u
            out.append(u)
        return np.array(out)

    np.testing.assert_allclose(fly(True), fly(False), rtol=0, atol=1e-9)


def _packed(command: object) -> np.ndarray:
    """A ThrustCommand in ``step_into``'s layout, written out field by field."""
    c: Any = command
    return np.array(
        [*c.acceleration, *c.thrust_vector, c.thrust, c.tilt, *c.tilt_axis, c.heading,
         *c.attitude.reshape(-1)]
    )  # fmt: skip


def test_the_lean_step_is_the_rich_one() -> None:
    """roof-inspection's measured states (every 25th moved into an obstacle at speed, as
    above) through ``step`` and ``step_into``: the same commands, and on demand the same
    diagnostics, exactly; a face the lean controller chose is the rich one's kept face
    (the readable QP of the next step is the same). The face mode's step is one compiled
    call; a separating controller's (its first 40 states) goes through ``step``."""
    scenario, positions, velocities = _states(
        "roof-inspection", ["plant=point-mass", "controller.perception_radius=1.5"]
    )
    _lean_is_rich(scenario, positions, velocities, check_statuses=True)
    separating = load_scenario(
        "roof-inspection", ["plant=point-mass", "controller.avoidance=separating"]
    )
    _lean_is_rich(separating, positions[:40], velocities[:40], check_statuses=False)


def _lean_is_rich(
    scenario: Any, positions: np.ndarray, velocities: np.ndarray, check_statuses: bool
) -> None:
    rich, lean = scenario.build_controller(), scenario.build_controller()
    centre = rich.obstacles.obstacles[0].centre
    command = np.full(COMMAND_SIZE, np.nan)
    statuses = set()
    for k, (p, v) in enumerate(zip(positions, velocities, strict=True)):
        if k % 25 == 24:
            p, v = centre + 0.1, v + 3.0
        out = rich.step(p, v)
        lean.step_into(p, v, command)
        assert np.array_equal(command, _packed(out.command))
        if k % 5:
            continue
        a, b = out.diagnostics, lean.last_diagnostics()
        statuses.add(b.solution.status)
        assert (a.target, a.finished, a.faces, a.fallback) == (
            b.target,
            b.finished,
            b.faces,
            b.fallback,
        )
        assert np.array_equal(a.reference, b.reference) and np.array_equal(a.predicted, b.predicted)
        sa, sb = a.solution, b.solution
        assert (sa.status, sa.message, sa.iterations) == (sb.status, sb.message, sb.iterations)
        assert np.array_equal(sa.dU, sb.dU) and np.array_equal(sa.slack, sb.slack)
        assert sa.slack_obstacles_m == sb.slack_obstacles_m
        qa, qb = rich.build_qp(p, v), lean.build_qp(p, v)
        assert qa.face_ids == qb.face_ids and np.array_equal(qa.free_response, qb.free_response)
    if check_statuses:
        assert SolveStatus.SOFTENED in statuses and SolveStatus.OPTIMAL in statuses


def test_the_lean_step_refuses_what_step_refuses() -> None:
    scenario = load_scenario("roof-inspection", ["plant=point-mass"])
    controller = scenario.build_controller()
    with pytest.raises(ConfigError, match=r"last_diagnostics.*no step_into"):
        controller.last_diagnostics()
    for wrong in (np.zeros(3), [0.0] * 21, np.zeros(21, dtype=np.float32)):
        with pytest.raises(ConfigError, match=r"command.*writable float64 array of 21 values"):
            controller.step_into(np.zeros(3), np.zeros(3), wrong)  # type: ignore[arg-type]
    command = np.zeros(COMMAND_SIZE)
    p = np.array(scenario.mission.waypoints[0], dtype=float)
    before = controller._memory.copy()
    for position, velocity in [(p, [0.0, np.nan, 0.0]), ([0.0, 0.0, 2e6], np.zeros(3))]:
        with pytest.raises(ConfigError, match=r"measured state.*the controller was left unchanged"):
            controller.step_into(np.asarray(position), np.asarray(velocity), command)
    with pytest.raises(ConfigError, match=r"measured state.*3-vectors"):
        controller.step_into(np.zeros(2), np.zeros(3), command)
    assert np.array_equal(controller._memory, before)
    assert not command.any()
