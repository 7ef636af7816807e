"""The tilt pyramid (docs/method.md §8.2): its rows by hand, the inner approximation of the
tilt cone and the magnitude ball, the acceleration limits it gives (clip, authority) against
brute force, its QP rows against Clarabel, the compiled kernels against the readable twins on
real flights, and every refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance import step_kernel
from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.guidance.constraints import (
    AccelerationBox,
    ThrustBox,
    ThrustPyramid,
    lateral_authority_at_hover,
)
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission, corner_speed
from waypoint_mpc.guidance.solver import PrioritySoftenedSolver, SoftenedQPSolver
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

PHI = math.radians(35.0)
PYRAMID = ThrustPyramid(PHI, 2.0, 19.81)
K = math.tan(PHI) / math.sqrt(2.0)
G = 9.81


# --- the pyramid by hand -------------------------------------------------------------------


def test_pyramid_rows_and_bounding_box_by_hand() -> None:
    # tan 35 deg = 0.70020754; / sqrt 2 = 0.49512150; F_top = 19.81 x 0.81915204 = 16.227402 N.
    assert PYRAMID.lateral_slope == pytest.approx(0.4951215, abs=1e-7)
    assert PYRAMID.top == pytest.approx(16.227402, abs=1e-6)
    np.testing.assert_allclose(PYRAMID.upper, [K * PYRAMID.top, K * PYRAMID.top, PYRAMID.top])
    np.testing.assert_allclose(PYRAMID.lower, [-K * PYRAMID.top, -K * PYRAMID.top, 2.0])
    # At hover (1 kg): 9.81 x 0.4951215 = 4.857 N on x and on y, against the prism's 0.990 N.
    assert PYRAMID.lateral_authority(G) == pytest.approx(4.857, abs=1e-3)
    prism = ThrustBox.from_envelope(PHI, 2.0, 19.81)
    assert prism.upper[0] == pytest.approx(0.990, abs=1e-3)
    lower, upper = lateral_authority_at_hover(PYRAMID, 1.0, G)
    np.testing.assert_allclose(upper, [K * G, K * G])
    np.testing.assert_allclose(lower, -upper)


def test_pyramid_lies_inside_the_tilt_cone_and_the_magnitude_limits() -> None:
    """Random points of the pyramid (uniform in its bounding box, kept if inside) never tilt
    past phi nor leave [F_lo, F_hi]; its top corners are on both boundaries at once."""
    rng = np.random.default_rng(3)
    F = rng.uniform(PYRAMID.lower, PYRAMID.upper, size=(20000, 3))
    inside = np.all(np.abs(F[:, :2]) <= K * F[:, 2:3], axis=1)
    F = F[inside]
    assert len(F) > 2000
    tilt = np.arctan2(np.hypot(F[:, 0], F[:, 1]), F[:, 2])
    magnitude = np.linalg.norm(F, axis=1)
    assert tilt.max() <= PHI + 1e-12
    assert magnitude.min() >= 2.0 and magnitude.max() <= 19.81 + 1e-9
    corner = PYRAMID.upper
    assert np.linalg.norm(corner) == pytest.approx(19.81, rel=1e-12)
    assert math.atan2(math.hypot(*corner[:2]), corner[2]) == pytest.approx(PHI, rel=1e-12)


def test_pyramid_acceleration_limits_by_hand() -> None:
    box = PYRAMID.acceleration_box(1.0, G)
    assert box.pyramid and box.lateral_slope == K
    np.testing.assert_allclose(box.apex, [0.0, 0.0, -G])
    assert box.lower[2] == pytest.approx(2.0 - G) and box.upper[2] == pytest.approx(16.227402 - G)
    assert box.rows_lower[:2].tolist() == [-math.inf, -math.inf]
    assert box.hover_lateral_authority() == pytest.approx(K * G)
    # |u_x| <= k (u_z + g): at u_z = 0 the half-width is k g = 4.857 m/s^2.
    assert box.contains(np.array([4.85, -4.85, 0.0]))
    assert not box.contains(np.array([4.86, 0.0, 0.0]))
    np.testing.assert_allclose(box.clip(np.array([9.0, -9.0, 0.0])), [K * G, -K * G, 0.0])
    # The clip takes u_z into its range first, then x, y at that u_z.
    np.testing.assert_allclose(box.clip(np.array([9.0, 0.0, -20.0])), [K * 2.0, 0.0, 2.0 - G])


def _brute_authority(box: AccelerationBox, d: np.ndarray) -> float:
    """The largest t with t d inside the limits, by bisection on ``contains``."""
    lo, hi = 0.0, 100.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if box.contains(mid * d) else (lo, mid)
    return lo


def test_authority_is_the_exit_of_a_ray_from_the_pyramid_and_the_kernel_agrees() -> None:
    rng = np.random.default_rng(8)
    box = PYRAMID.acceleration_box(1.2, G)
    shifted = box.shifted(np.array([0.8, -0.5, 0.3]))  # a steady wind's braking limits
    for limits in (box, shifted):
        for _ in range(300):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            expected = _brute_authority(limits, d)
            got = limits.authority(d)
            assert got == pytest.approx(expected, abs=1e-9)
            compiled = step_kernel.pyramid_authority(
                limits.rows_lower, limits.rows_upper, limits.apex, limits.lateral_slope, *d
            )
            assert compiled == got  # the same arithmetic, bit for bit
    w = rng.normal(scale=5.0, size=(200, 3, 3))
    for waypoints in w:
        expected = corner_speed(waypoints, 1, box, 0.6, 0.5)
        got = step_kernel.corner_speed(
            waypoints, 1, box.rows_lower, box.rows_upper, box.apex, K, 0.6, 0.5
        )
        assert got == expected


# --- refusals ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "field", "reason"),
    [
        ((0.0, 2.0, 19.81), "controller.thrust.max_tilt", "tilt limit must be in (0, 90)"),
        ((math.pi / 2, 2.0, 19.81), "controller.thrust.max_tilt", "tilt limit must be in"),
        ((PHI, 0.0, 19.81), "controller.thrust.min_thrust", "must be > 0"),
        ((math.radians(80.0), 2.0, 10.0), "controller.thrust.max_thrust", "must exceed F_lo"),
    ],
)
def test_pyramid_refuses_bad_limits_and_names_the_field(
    args: tuple[float, float, float], field: str, reason: str
) -> None:
    with pytest.raises(ConfigError) as err:
        ThrustPyramid(*args)
    assert err.value.field == field and reason in err.value.reason


def test_pyramid_refuses_a_hover_outside_it() -> None:
    with pytest.raises(ConfigError) as err:
        ThrustPyramid(PHI, 2.0, 19.81).acceleration_box(2.0, G)  # 19.62 N > 16.23 N
    assert err.value.field == "controller.thrust"
    assert "cannot hold hover" in err.value.reason and "19.62" in err.value.reason


@pytest.mark.parametrize(
    ("thrust", "field", "reason"),
    [
        (
            "{shape: pyramid, max_tilt_deg: 95, min_thrust: 2, max_thrust: 19.81}",
            "controller.thrust.max_tilt_deg",
            "less than 90",
        ),
        (
            "{shape: pyramid, max_tilt_deg: 80, min_thrust: 2, max_thrust: 10}",
            "controller.thrust.max_thrust",
            "F_hi cos(phi_max)",
        ),
        (
            "{shape: pyramid, max_tilt_deg: 35, min_thrust: 12, max_thrust: 19.81}",
            "controller.thrust",
            "cannot hold hover",
        ),
        (
            "{shape: cone, max_tilt_deg: 35, min_thrust: 2, max_thrust: 19.81}",
            "controller.thrust.shape",
            "'prism' or 'pyramid'",
        ),
        (
            "{shape: pyramid, min: [-1, -1, 2], max: [1, 1, 19.81]}",
            "controller.thrust",
            "shape belongs to the tilt form",
        ),
    ],
)
def test_the_loader_refuses_a_bad_pyramid_with_field_and_reason(
    thrust: str, field: str, reason: str
) -> None:
    from waypoint_mpc import load_scenario

    with pytest.raises(ConfigError) as err:
        load_scenario("thesis-a1", [f"controller.thrust={thrust}"]).build_controller_config()
    assert err.value.field == field, err.value
    assert reason in str(err.value.reason), err.value


# --- the QP rows -----------------------------------------------------------------------------

ENV = EnvironmentBox(np.array([-20.0, -20.0, -5.0]), np.array([40.0, 40.0, 30.0]))


def _controller(avoidance: str, **kwargs: float) -> GuidanceController:
    config = ControllerConfig(
        environment=ENV,
        thrust=PYRAMID,
        avoidance=avoidance,  # type: ignore[arg-type]
        control_weight=5.0,
        perception_radius=1.0,
        mass=1.2,
        **kwargs,  # type: ignore[arg-type]
    )
    mission = Mission(np.array([[0.0, 0, 2], [25, 0, 2], [25, 20, 12], [0, 0, 1]]), 8.0, 0.5)
    wall = Polytope.from_box([24.0, 8.0, 0.0], [26.0, 9.0, 5.0], name="wall")
    return GuidanceController(config, mission, [wall])


def _finite_rows(qp: object) -> tuple[np.ndarray, np.ndarray]:
    Xi, xi = qp.Xi, qp.xi  # type: ignore[attr-defined]
    keep = np.isfinite(xi)
    return Xi[keep], xi[keep]


def _clarabel(H: np.ndarray, b: np.ndarray, A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    import clarabel
    from scipy import sparse

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sparse.triu(sparse.csc_matrix(2.0 * H)).tocsc(),
        -2.0 * b,
        sparse.csc_matrix(A),
        rhs,
        [clarabel.NonnegativeConeT(A.shape[0])],
        settings,
    )
    sol = solver.solve()
    assert str(sol.status) == "Solved"
    return np.asarray(sol.x)


@pytest.mark.parametrize("avoidance", ["face", "separating"])
def test_the_qp_with_an_active_pyramid_matches_clarabel(avoidance: str) -> None:
    """Hand cases: from hover and from a sideways drift, a reference 8 m/s away asks for more
    than the pyramid gives, so its rows bind; DAQP (both solvers) agrees with Clarabel on the
    rows of ``GuidanceQP.Xi`` as written (inf rows dropped)."""
    ctl = _controller(avoidance)
    cases = [(np.array([0.0, 0, 2]), np.zeros(3)), (np.array([3.0, 1, 2]), np.array([2.0, -3, 1]))]
    for position, velocity in cases:
        ctl.reset(position, velocity)
        qp = ctl.build_qp(position, velocity)
        assert qp.n_pyramid_rows == 4 * ctl.model.control_horizon
        A, rhs = _finite_rows(qp)
        expected = _clarabel(qp.H, qp.b, A, rhs)
        solver = SoftenedQPSolver if avoidance == "face" else PrioritySoftenedSolver
        got = solver(qp).solve(qp)
        np.testing.assert_allclose(got.dU, expected, atol=2e-5)
        assert abs(qp.cost(got.dU) - qp.cost(expected)) <= 1e-6 * max(1.0, abs(qp.cost(expected)))
        slack = qp.pyramid_bounds() - qp.pyramid_matrix() @ got.dU
        assert slack.min() >= -1e-7 and np.count_nonzero(slack < 1e-6) >= 1  # binding
        inputs = qp.inputs(got.dU)
        box = ctl.acceleration_box
        assert all(box.contains(u, 1e-7) for u in inputs)


@pytest.mark.parametrize(("avoidance", "steps"), [("face", 120), ("separating", 120)])
def test_every_step_with_the_pyramid_matches_the_readable_twin(avoidance: str, steps: int) -> None:
    """A real flight (the model in closed loop, hard turns at 8 m/s, a wall): at every step
    the compiled rows' bounds equal the readable ``rows_of``, the solution a fresh solve of
    the readable QP, and the command the readable clip. (The corridor mode fills the same
    thrust rows through the same kernel helper as the separating mode.)"""
    ctl = _controller(avoidance)
    T = ctl.config.period
    x = np.concatenate([ctl.mission.waypoints[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    binding = 0
    for _ in range(steps):
        p, v = x[:3].copy(), x[3:].copy()
        previous = ctl.previous_input
        if avoidance == "face":
            qp = ctl._prepare(p, x.copy())[3]
            upper, lower, _, _ = SoftenedQPSolver(qp).rows_of(qp)
        else:
            qp = ctl._prepare_avoiding(p, x.copy()).qp
            _, upper, lower, _ = PrioritySoftenedSolver(qp).rows_of(qp)
        out = ctl.step(p, v)
        kernel_upper = (ctl._upper if avoidance == "face" else ctl._avoid_upper)[: upper.size]
        kernel_lower = (ctl._lower if avoidance == "face" else ctl._avoid_lower)[: lower.size]
        np.testing.assert_allclose(kernel_upper, upper, rtol=0, atol=1e-12)
        np.testing.assert_allclose(kernel_lower, lower, rtol=0, atol=1e-12)
        fresh = (SoftenedQPSolver if avoidance == "face" else PrioritySoftenedSolver)(qp).solve(qp)
        d = out.diagnostics
        assert d.solution.status is fresh.status
        np.testing.assert_allclose(d.solution.dU, fresh.dU, rtol=0, atol=1e-6)
        u = ctl.acceleration_box.clip(previous + d.solution.dU[:3])
        np.testing.assert_allclose(out.command.acceleration, u, rtol=0, atol=1e-15)
        slack = qp.pyramid_bounds() - qp.pyramid_matrix() @ d.solution.dU
        binding += bool(slack.min() < 1e-6)
        a = out.command.acceleration
        x = np.concatenate([p + v * T + 0.5 * a * T**2, v + a * T])
    assert binding > 10  # the pyramid was active on many steps


def test_the_fallback_brakes_inside_the_pyramid() -> None:
    ctl = _controller("face")
    ctl.reset(np.array([0.0, 0, 2]), np.zeros(3))
    p, v = np.array([0.0, 0, 2]), np.array([30.0, -30.0, 40.0])
    out = ctl._command(p, v, np.zeros(3 * ctl.model.control_horizon), True)[0]
    u = out.acceleration
    box = ctl.acceleration_box
    assert box.contains(u, 1e-12)
    np.testing.assert_allclose(u, box.clip(-v / ctl.config.period), rtol=0, atol=1e-15)
    assert u[2] == box.lower[2] and abs(u[0]) == pytest.approx(K * 2.0 / 1.2)


def test_the_face_margin_uses_the_pyramids_farthest_vertex() -> None:
    config = _controller("face").config
    box = config.acceleration_box
    top = box.upper[2]
    h = K * (top + G)
    assert box.largest_norm() == pytest.approx(math.sqrt(2 * h * h + top * top))
    assert config.face_margin == pytest.approx(0.1**2 / 8.0 * box.largest_norm())


# --- what reads the limits -------------------------------------------------------------------


def _windy(intensity: str, **controller: object) -> object:
    from waypoint_mpc.scenarios.loading import scenario_from_dict

    data = {
        "name": "windy",
        "plant": "point-mass",
        "mission": {"speed": 2.0, "waypoints": [[0, 0, 10], [10, 0, 10]]},
        "environment": {"min": [-5, -5, 0], "max": [15, 5, 20]},
        "simulation": {"max_time": 30.0},
        "planning": {"enabled": False},
        "wind": {"turbulence": {"intensity": intensity}},
        "controller": controller,
    }
    return scenario_from_dict(data)


def test_check_names_the_pyramids_lateral_authority_at_hover() -> None:
    """The default pyramid at hover: 9.81 x 0.4951 = 4.86 N a side. At 10 m, 3 sigma_u of
    moderate turbulence (8.74 m/s) drags 0.045 x 9.81 x 8.74 + 0.005 x 8.74^2 = 4.24 N:
    held; severe (13.11 m/s): 5.79 + 0.86 = 6.65 N: the warning, naming the pyramid."""
    from waypoint_mpc.evaluation.preflight import CheckCode, check_scenario

    def warnings(intensity: str) -> list[str]:
        report = check_scenario(_windy(intensity))  # type: ignore[arg-type]
        return [f.message for f in report.warnings if f.code is CheckCode.WIND_AUTHORITY]

    assert warnings("moderate") == []
    (message,) = warnings("severe")
    assert "6.65 N of lateral drag" in message and "x: -6.65 N needed" in message
    assert "tilt pyramid's lateral authority at hover thrust (9.81 N x tan(35 deg) / sqrt 2)" in (
        message
    )
    assert "thrust range [-4.86, 4.86] N" in message and "max_tilt_deg" in message


def test_saturation_is_judged_against_each_commands_own_lateral_bound() -> None:
    """A command on the pyramid's face at a low u_z is saturated (and not violating),
    though far inside the bounding box; one past it violates."""
    from waypoint_mpc.evaluation.analysis import _axes

    box = PYRAMID.acceleration_box(1.0, G)
    u_z = -5.0  # k (u_z + g) = 0.4951 x 4.81 = 2.3816
    on_face = K * (u_z + G)
    result = type("R", (), {})()
    result.accelerations = np.array([[on_face, 0.0, u_z], [0.0, 0.0, 0.0]])
    x, y, _ = _axes(result, box, 0.1)  # type: ignore[arg-type]
    assert x.saturated_time_s == pytest.approx(0.1) and not x.violated
    assert y.saturated_time_s == 0.0 and x.limit_max == pytest.approx(K * PYRAMID.top)
    result.accelerations = np.array([[on_face + 0.01, 0.0, u_z]])
    assert _axes(result, box, 0.1)[0].violated  # type: ignore[arg-type]


def test_the_default_thrust_is_the_pyramid_and_the_study_keeps_its_box() -> None:
    from waypoint_mpc.experiments.study_runs import study_runs

    config = _windy("none").build_controller_config()  # type: ignore[attr-defined]
    assert isinstance(config.thrust, ThrustPyramid)
    assert (math.degrees(config.thrust.max_tilt), config.thrust.min_thrust) == (35.0, 2.0)
    assert config.thrust.max_thrust == 19.81
    for run in study_runs():  # docs/method.md §8.1: the study's box, bit for bit
        thrust = run.load().build_controller_config().thrust
        assert isinstance(thrust, ThrustBox), run.name
        assert thrust.lower.tolist() == [-1.0, -1.0, 2.0], run.name
        assert thrust.upper.tolist() == [1.0, 1.0, 19.81], run.name


def test_the_limits_corners_and_diameter_by_hand() -> None:
    """The box: its 8 corners, diameter its diagonal. The pyramid (35 deg, 2 to 19.81 N,
    1 kg): squares of half-width k F_z at F_z = 2 N and 19.81 cos 35 deg N about the apex
    -g e3; its diameter the top square's diagonal 2 F_hi sin(phi) = 22.72 m/s^2, longer
    than its slanted one (19.1)."""
    box = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])).acceleration_box(1.0)
    assert box.corners().shape == (8, 3)
    assert box.diameter() == pytest.approx(math.sqrt(2.0**2 + 2.0**2 + 17.81**2))
    phi = math.radians(35.0)
    pyramid = ThrustPyramid(phi, 2.0, 19.81).acceleration_box(1.0)
    corners = pyramid.corners()
    top, k = 19.81 * math.cos(phi), math.tan(phi) / math.sqrt(2.0)
    np.testing.assert_allclose(sorted(set(corners[:, 2].round(9))), [2.0 - GRAVITY, top - GRAVITY])
    for z, f in ((2.0 - GRAVITY, 2.0), (top - GRAVITY, top)):
        at = corners[np.isclose(corners[:, 2], z)]
        np.testing.assert_allclose(np.abs(at[:, :2]), k * f, rtol=1e-12)
    assert pyramid.diameter() == pytest.approx(2.0 * 19.81 * math.sin(phi), rel=1e-12)
