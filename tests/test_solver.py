"""The softened DAQP solvers against a second solver (Clarabel) on QPs recorded in real runs:
the face mode's shared slack, and the per-kind slacks of the separating and corridor modes,
with cases built so that a shared slack trades one kind of row for another."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import RecordedStep, _polish, clarabel_solve, record_run
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.prediction import PredictionModel
from waypoint_mpc.guidance.qp import GuidanceQP, cost_hessian
from waypoint_mpc.guidance.solver import (
    PrioritySoftenedSolver,
    SoftenedQPSolver,
    SofteningSettings,
    SolveStatus,
)

SOFT = SofteningSettings()


def _check_against_clarabel(steps: list[RecordedStep]) -> dict[str, int]:
    counts = {"feasible": 0, "infeasible": 0}
    for step in steps:
        qp, solution = step.qp, step.diagnostics.solution
        assert solution.status is not SolveStatus.FAILED
        status, x = clarabel_solve(qp)
        if status == "Solved":
            counts["feasible"] += 1
            # The hard problem is feasible: the exact penalty must not soften it.
            assert solution.status is SolveStatus.OPTIMAL, (
                f"softened a feasible QP (slack {solution.max_slack})"
            )
            assert np.max(np.abs(solution.dU - x)) <= 1e-6
            assert np.max(qp.Xi @ solution.dU - qp.xi) <= 1e-6
        elif status == "PrimalInfeasible":
            counts["infeasible"] += 1
            assert solution.status is SolveStatus.SOFTENED
        # Either way the softened problem (rebuilt here from Xi, xi) has the same optimum.
        soft_status, xs = clarabel_solve(qp, (SOFT.penalty, SOFT.quadratic_weight))
        assert soft_status == "Solved"
        n = solution.dU.shape[0]
        assert np.max(np.abs(solution.dU - xs[:n])) <= 1e-5
        assert np.max(np.abs(solution.slack - np.maximum(xs[n:], 0.0))) <= 1e-6
        # Hard thrust rows always hold.
        blocks = qp.row_blocks()
        for name in ("accel_upper", "accel_lower"):
            assert np.max((qp.Xi @ solution.dU - qp.xi)[blocks[name]]) <= 1e-8
    return counts


@pytest.mark.slow
def test_daqp_matches_clarabel_on_every_qp_of_roof_inspection(roof_run: list[RecordedStep]) -> None:
    counts = _check_against_clarabel(roof_run)
    assert counts["feasible"] >= len(roof_run) - 2  # Clarabel may stall on a rare QP
    assert any(len(s.qp.face_offsets) > 0 for s in roof_run), (
        "obstacle rows must have been exercised"
    )


@pytest.mark.slow
def test_softening_happens_exactly_when_the_hard_qp_is_infeasible(
    softened_run: list[RecordedStep],
) -> None:
    counts = _check_against_clarabel(softened_run)
    assert counts["infeasible"] >= 1, "this run is chosen because the vehicle cannot stop in time"
    softened = [s for s in softened_run if s.diagnostics.softened]
    assert len(softened) == counts["infeasible"]


def _simple_qp(
    model: PredictionModel, reference: np.ndarray, normals: np.ndarray, offsets: np.ndarray
) -> GuidanceQP:
    return GuidanceQP(
        model=model,
        H=cost_hessian(model, 1.0),
        free_response=np.zeros(3 * model.horizon),
        reference=reference,
        env_lower=np.full(3, -100.0),
        env_upper=np.full(3, 100.0),
        accel_lower=np.array([-1.0, -1.0, -7.81]),
        accel_upper=np.array([1.0, 1.0, 10.0]),
        previous_input=np.zeros(3),
        face_normals=normals,
        face_offsets=offsets,
    )


def test_without_active_constraints_the_solution_is_H_inverse_b() -> None:
    model = PredictionModel.build(0.1, 10, 10)
    reference = np.tile([0.01, -0.02, 0.015], 10)
    qp = _simple_qp(model, reference, np.zeros((0, 3)), np.zeros(0))
    solution = SoftenedQPSolver(qp).solve(qp)
    assert solution.status is SolveStatus.OPTIMAL
    assert np.allclose(solution.dU, qp.unconstrained_solution(), atol=1e-9)


def test_a_face_behind_the_vehicle_is_met_by_slack_and_recorded() -> None:
    """Vehicle at the origin, face demands x >= 0.5 at every predicted step: impossible at
    step 1 with |u_x| <= 1, so the QP is softened and leaves as fast as the box allows."""
    model = PredictionModel.build(0.1, 10, 10)
    qp = _simple_qp(model, np.zeros(30), np.array([[1.0, 0.0, 0.0]]), np.array([0.5]))
    solution = SoftenedQPSolver(qp).solve(qp)
    assert solution.status is SolveStatus.SOFTENED
    assert solution.slack[0] == pytest.approx(0.5 - 0.5 * 1.0 * 0.1**2, abs=1e-6)
    U = qp.inputs(solution.dU)
    assert U[0, 0] == pytest.approx(1.0, abs=1e-6)  # hardest push along the face normal
    assert np.all(np.diff(solution.slack) <= 1e-9)  # the violation only decreases


def test_warm_start_reuses_the_active_set() -> None:
    model = PredictionModel.build(0.1, 10, 10)
    qp = _simple_qp(model, np.tile([5.0, 0.0, 0.0], 10), np.zeros((0, 3)), np.zeros(0))
    solver = SoftenedQPSolver(qp)
    first = solver.solve(qp)
    second = solver.solve(qp)
    assert first.iterations > 1
    assert second.iterations <= 1
    assert np.allclose(first.dU, second.dU)


def test_a_failed_solve_returns_zero_increments_and_says_why(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Both stages fail (DAQP's iteration limit, then NaN): nothing non-finite comes out."""
    model = PredictionModel.build(0.1, 5, 5)
    qp = _simple_qp(model, np.tile([1.0, 0.0, 0.0], 5), np.zeros((0, 3)), np.zeros(0))
    solver = SoftenedQPSolver(qp)
    solver.solve(qp)

    def hard(*_: object) -> tuple[np.ndarray, int, int]:
        return np.full(15, np.nan), -4, 10000

    def soft(*_: object) -> tuple[np.ndarray, int, int]:
        return np.full(20, np.nan), 1, 3

    monkeypatch.setattr(solver._hard, "solve", hard)
    monkeypatch.setattr(solver._soft, "solve", soft)
    solution = solver.solve(qp)
    assert solution.status is SolveStatus.FAILED
    assert "iteration limit" in solution.message and "non-finite" in solution.message
    assert np.all(solution.dU == 0.0)


def test_a_failed_hard_stage_is_rescued_by_the_softened_stage(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    model = PredictionModel.build(0.1, 5, 5)
    qp = _simple_qp(model, np.tile([1.0, 0.0, 0.0], 5), np.zeros((0, 3)), np.zeros(0))
    solver = SoftenedQPSolver(qp)
    expected = solver.solve(qp).dU

    def hard(*_: object) -> tuple[np.ndarray, int, int]:
        return np.zeros(15), -2, 50  # cycling

    monkeypatch.setattr(solver._hard, "solve", hard)
    solution = solver.solve(qp)
    assert solution.status is SolveStatus.OPTIMAL  # feasible: the exact penalty leaves s = 0
    assert "cycling" in solution.message
    assert np.allclose(solution.dU, expected, atol=1e-7)


@pytest.mark.parametrize(
    "field, kwargs",
    [("slack_penalty", {"penalty": 0.0}), ("slack_quadratic_weight", {"quadratic_weight": -1.0})],
)
def test_bad_softening_settings_are_refused(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match=field):
        SofteningSettings(**kwargs)


def test_faces_leaving_no_room_on_an_axis_go_straight_to_the_softened_stage() -> None:
    """x >= 0.5 and x <= 0.2 (two box faces folded onto the x rows): the merged bounds
    cross, which DAQP would not notice on one two-sided row. The softened answer is the one
    Clarabel gives for the rows of docs/method.md §3 as written."""
    model = PredictionModel.build(0.1, 10, 10)
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    qp = _simple_qp(model, np.zeros(30), normals, np.array([0.5, -0.2]))
    solution = SoftenedQPSolver(qp).solve(qp)
    assert solution.status is SolveStatus.SOFTENED
    assert "hard QP: infeasible" in solution.message
    assert clarabel_solve(qp)[0] == "PrimalInfeasible"
    status, xs = clarabel_solve(qp, (SOFT.penalty, SOFT.quadratic_weight))
    assert status == "Solved"
    np.testing.assert_allclose(solution.dU, xs[:30], atol=1e-5)
    np.testing.assert_allclose(solution.slack, np.maximum(xs[30:], 0.0), atol=1e-6)


def test_after_a_failure_the_next_solve_starts_cold_without_a_new_set_up() -> None:
    model = PredictionModel.build(0.1, 10, 10)
    infeasible = _simple_qp(model, np.zeros(30), np.array([[1.0, 0.0, 0.0]]), np.array([0.5]))
    feasible = _simple_qp(model, np.tile([5.0, 0.0, 0.0], 10), np.zeros((0, 3)), np.zeros(0))
    solver = SoftenedQPSolver(feasible)
    workspaces = dict(solver._hard._workspaces)
    assert solver.solve(infeasible).status is SolveStatus.SOFTENED  # hard stage: exit -1
    after = solver.solve(feasible)
    reference = SoftenedQPSolver(feasible).solve(feasible)
    assert dict(solver._hard._workspaces) == workspaces  # same DAQP workspace
    assert after.iterations == reference.iterations > 1  # a cold start, as a fresh solver's
    np.testing.assert_allclose(after.dU, reference.dU, atol=1e-12)


def _slanted_run() -> list[RecordedStep]:
    """A mission past a box turned 30 deg and a wedge (axis and slanted faces at once)."""
    from waypoint_mpc.guidance.constraints import ThrustBox
    from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
    from waypoint_mpc.guidance.mission import Mission
    from waypoint_mpc.world.environment import EnvironmentBox
    from waypoint_mpc.world.polytope import Polytope

    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (0, 3)], float)
    turned = Polytope.from_vertices(
        corners @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [3, 0, 0]
    )
    wedge = Polytope.from_vertices(
        [[6, -1, 0], [8, -1, 0], [6, 1, 0], [8, 1, 0], [6, -1, 2], [6, 1, 2]], name="wedge"
    )
    config = ControllerConfig(
        environment=EnvironmentBox(np.full(3, -5.0), np.array([12.0, 6.0, 8.0])),
        thrust=ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])),
        control_weight=5.0,
        perception_radius=1.0,
        avoidance="face",  # type: ignore[arg-type]
    )
    mission = Mission(
        np.array([[0, 0, 1], [3, 2.2, 1.5], [5, 0, 3.8], [7.5, 0, 2.5], [10, 0, 1]], float),
        3.0,
        0.5,
    )
    ctl = GuidanceController(config, mission, [turned, wedge])
    x = np.concatenate([mission.waypoints[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    steps = []
    for _ in range(150):
        qp = ctl.build_qp(x[:3], x[3:])
        out = ctl.step(x[:3], x[3:])
        steps.append(RecordedStep(qp, out.diagnostics))
        if out.diagnostics.finished:  # hover QPs at the end are degenerate for Clarabel
            break
        a = out.command.acceleration
        x = np.concatenate([x[:3] + 0.1 * x[3:] + 0.005 * a, x[3:] + 0.1 * a])
    return steps


@pytest.mark.slow
def test_daqp_matches_clarabel_with_slanted_faces() -> None:
    steps = _slanted_run()
    counts = _check_against_clarabel(steps)
    assert counts["feasible"] >= len(steps) - 2
    general = [s for s in steps if np.any(np.abs(s.qp.face_normals).max(axis=1) < 1.0 - 1e-12)]
    assert len(general) > 10, "rows of slanted faces must have been exercised"


# --- the separating and corridor modes' solver: per-kind slacks ----------------------------

KINDS = ("ground", "obstacles", "walls")


def clarabel_priority_solve(qp: GuidanceQP, settings: SofteningSettings) -> tuple[str, np.ndarray]:
    """The softened QP of ``PrioritySoftenedSolver``'s docstring built here independently
    from ``Xi``, ``xi``: per stage one slack per kind (ground: the rows z >= r_min,z; walls:
    the other environment rows; obstacles: every stage row), penalties mu_g, mu_o, mu_w, the
    thrust rows hard. Solved by Clarabel; returns (status, [dU; s_g; s_o; s_w])."""
    import clarabel
    from scipy import sparse

    N = qp.model.horizon
    H, b, Xi, xi = qp.H, qp.b, qp.Xi, qp.xi
    n = H.shape[0]
    blocks = qp.row_blocks()
    S = np.zeros((Xi.shape[0], 3 * N))  # columns: s_g (N), s_o (N), s_w (N)
    for r in range(blocks["env_upper"].start, blocks["env_upper"].stop):
        S[r, 2 * N + (r - blocks["env_upper"].start) // 3] = -1.0
    for r in range(blocks["env_lower"].start, blocks["env_lower"].stop):
        t, axis = divmod(r - blocks["env_lower"].start, 3)
        S[r, t if axis == 2 else 2 * N + t] = -1.0
    rows = blocks["obstacles"]
    per_stage = max((rows.stop - rows.start) // N, 1)
    for r in range(rows.start, rows.stop):
        S[r, N + (r - rows.start) // per_stage] = -1.0
    A = np.vstack([np.hstack([Xi, S]), np.hstack([np.zeros((3 * N, n)), -np.eye(3 * N)])])
    rhs = np.concatenate([xi, np.zeros(3 * N)])
    P = np.zeros((n + 3 * N, n + 3 * N))
    P[:n, :n] = 2.0 * H
    P[n:, n:] = settings.quadratic_weight * np.eye(3 * N)
    mu = np.repeat([settings.ground, settings.penalty, settings.walls], N)
    q = np.concatenate([-2.0 * b, mu])
    opts = clarabel.DefaultSettings()
    opts.verbose = False
    opts.tol_gap_abs = opts.tol_gap_rel = opts.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sparse.triu(sparse.csc_matrix(P)).tocsc(),
        q,
        sparse.csc_matrix(A),
        rhs,
        [clarabel.NonnegativeConeT(A.shape[0])],
        opts,
    )
    sol = solver.solve()
    x = np.asarray(sol.x)
    if str(sol.status) == "Solved":  # the penalties' scale limits Clarabel's accuracy
        x = _polish(P, q, A, rhs, x)
    return str(sol.status), x


def _falling_qp(
    stage_normal: list[float],
    stage_offset: float,
    reference: list[float],
    start: tuple[float, float] = (1.0, -6.0),
    forward: float = 0.0,
    horizon: int = 12,
) -> tuple[GuidanceQP, GuidanceQP]:
    """At (0, 0, z0) moving at (vx, 0, vz) = (``forward``, 0, ``start[1]``) [m/s], with the
    ground at z = 0 and 10 m/s^2 of upward authority (1 m/s^2 sideways). One half-space
    ``n . y >= c`` on every stage, as a stage row (separating form) and as a face (the
    study's form): (separating QP, face QP)."""
    model = PredictionModel.build(0.1, horizon, horizon)
    steps = np.arange(1, horizon + 1)[:, None] * 0.1
    z0, vz = start
    free = (np.array([0.0, 0.0, z0]) + steps * np.array([forward, 0.0, vz])).ravel()
    base = GuidanceQP(
        model=model,
        H=cost_hessian(model, 5.0),
        free_response=free,
        reference=np.tile(reference, horizon),
        env_lower=np.array([-50.0, -50.0, 0.0]),
        env_upper=np.array([50.0, 50.0, 50.0]),
        accel_lower=np.array([-1.0, -1.0, -7.81]),
        accel_upper=np.array([1.0, 1.0, 10.0]),
        previous_input=np.zeros(3),
        face_normals=np.zeros((0, 3)),
        face_offsets=np.zeros(0),
    )
    separating = dataclasses.replace(
        base,
        stage_normals=np.tile(stage_normal, (horizon, 1, 1)).astype(float),
        stage_offsets=np.full((horizon, 1), stage_offset),
    )
    face = dataclasses.replace(
        base, face_normals=np.array([stage_normal], float), face_offsets=np.array([stage_offset])
    )
    return separating, face


def _violation(qp: GuidanceQP, dU: np.ndarray, normal: list[float], offset: float) -> float:
    Y = qp.predicted_positions(dU)
    return float(np.max(offset - Y @ np.array(normal), initial=0.0))


def test_a_softened_step_does_not_trade_an_obstacle_for_the_ground() -> None:
    """Falling at 12 m/s from 3 m: below the ground whatever it does, to the horizon's end.
    The target pulls into an obstacle whose face x <= 0.05 could be kept. The face mode's
    shared slack lets the plan into the obstacle by as much as it is below the ground, for
    free; the per-kind slacks keep it out."""
    normal, offset = [-1.0, 0.0, 0.0], -0.05  # -x >= -0.05: stay at x <= 0.05
    separating, face = _falling_qp(normal, offset, [3.0, 0.0, 3.0], (3.0, -12.0), horizon=20)
    old = SoftenedQPSolver(face).solve(face)
    assert old.status is SolveStatus.SOFTENED
    assert _violation(face, old.dU, normal, offset) > 0.5  # the old answer goes in
    new = PrioritySoftenedSolver(separating).solve(separating)
    assert new.status is SolveStatus.SOFTENED
    assert _violation(separating, new.dU, normal, offset) < 1e-6
    assert new.slack_obstacles_m < 1e-6 and new.slack_walls_m < 1e-6
    assert new.slack_ground_m == pytest.approx(new.max_slack) and new.slack_ground_m > 1.0
    # The hardest braking upwards the box allows: u_z = 10 on the first step.
    assert separating.inputs(new.dU)[0, 2] == pytest.approx(10.0, abs=1e-6)


def test_a_softened_step_does_not_trade_the_ground_for_an_obstacle() -> None:
    """Flying at 3 m/s at 1 m height into an obstacle face x <= 0.5 it cannot stop for (4.5 m
    needed), the target ahead and below the ground: the face mode's shared slack lets the
    plan dive below the ground by as much as it is inside; the per-kind slacks keep it up."""
    normal, offset = [-1.0, 0.0, 0.0], -0.5
    separating, face = _falling_qp(normal, offset, [5.0, 0.0, -2.0], (1.0, 0.0), forward=3.0)
    old = SoftenedQPSolver(face).solve(face)
    new = PrioritySoftenedSolver(separating).solve(separating)
    assert old.status is new.status is SolveStatus.SOFTENED
    assert face.predicted_positions(old.dU)[:, 2].min() < -0.1  # below the ground
    assert separating.predicted_positions(new.dU)[:, 2].min() > -1e-6  # kept above
    assert new.slack_ground_m < 1e-6 and new.slack_walls_m < 1e-6
    assert new.slack_obstacles_m == pytest.approx(_violation(separating, new.dU, normal, offset))


@pytest.mark.parametrize(
    ("reference", "start", "forward"),
    [
        ([3.0, 0.0, 3.0], (3.0, -12.0), 0.0),
        ([5.0, 0.0, -2.0], (1.0, 0.0), 3.0),
        ([-60.0, 0.0, 1.0], (1.0, -6.0), 0.0),
        ([55.0, 0.0, 1.0], (1.0, -6.0), 3.0),
    ],
)
def test_the_prioritised_softened_stage_matches_clarabel(
    reference: list[float], start: tuple[float, float], forward: float
) -> None:
    """Against the per-kind softened QP built independently from Xi and xi (the last cases
    pull the plan out through a wall, the last also into the obstacle)."""
    separating, _ = _falling_qp([-1.0, 0.0, 0.0], -0.5, reference, start, forward)
    settings = SofteningSettings()
    solution = PrioritySoftenedSolver(separating, settings).solve(separating)
    status, x = clarabel_priority_solve(separating, settings)
    assert status == "Solved"
    n, N = solution.dU.shape[0], separating.model.horizon
    # The penalties (1e4-1e6 per metre) dominate the cost, so the last increments, which
    # move little, are only determined to ~1e-3 by either solver; the plan agrees to 0.1 mm.
    np.testing.assert_allclose(
        separating.predicted_positions(solution.dU),
        separating.predicted_positions(x[:n]),
        atol=1e-4,
    )
    np.testing.assert_allclose(solution.dU, x[:n], atol=5e-3)
    slacks = np.maximum(x[n:], 0.0).reshape(3, N)
    for kind, values in zip(KINDS, slacks, strict=True):
        assert getattr(solution, f"slack_{kind}_m") == pytest.approx(values.max(), abs=1e-6)
    np.testing.assert_allclose(solution.slack, slacks.max(axis=0), atol=1e-6)


@pytest.mark.slow
def test_priority_solver_matches_clarabel_on_every_qp_of_a_separating_run() -> None:
    """Roof-inspection in separating mode (point mass): every hard QP as Clarabel solves it."""
    steps = record_run("roof-inspection", ["controller.avoidance=separating"], max_steps=250)
    with_rows = solved = 0
    for step in steps:
        qp, solution = step.qp, step.diagnostics.solution
        assert solution.status is SolveStatus.OPTIMAL
        assert np.max(qp.Xi @ solution.dU - qp.xi) <= 1e-6
        status, x = clarabel_solve(qp)
        if status == "Solved":  # Clarabel may stall on a rare QP
            solved += 1
            assert np.max(np.abs(solution.dU - x)) <= 1e-6
        with_rows += qp.n_stage_rows > 0
    assert solved >= 0.95 * len(steps) and with_rows > 100  # (duplicate rows: some stalls)


def test_softening_penalties_default_to_the_documented_order() -> None:
    s = SofteningSettings()
    assert (s.ground, s.penalty, s.walls) == (1e6, 1e5, 1e4)
    assert SofteningSettings(penalty=10.0, ground_penalty=7.0, wall_penalty=3.0).ground == 7.0
    with pytest.raises(ConfigError, match=r"controller\.ground_penalty"):
        SofteningSettings(ground_penalty=0.0)
    with pytest.raises(ConfigError, match=r"controller\.wall_penalty"):
        SofteningSettings(wall_penalty=float("nan"))
