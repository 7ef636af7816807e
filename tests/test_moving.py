"""Stage obstacles (``guidance.moving``): the value object's checks, the compiled separating
step against its readable twin and a fresh solve while a box crosses the leg, each stage
row against the translated shape's vertices (an independent answer: the shape must lie
behind its row), the exact flown path against the moving box, and no change without them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.constraints import ThrustBox, ThrustLimits, ThrustPyramid
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.moving import StageObstacles, swept_entry
from waypoint_mpc.guidance.solver import PrioritySoftenedSolver
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

THRUST = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81]))
PYRAMID = ThrustPyramid(math.radians(35.0), 2.0, 19.81)
"""The user default thrust limit (docs/method.md §8.3): the exit face's authority is the
pyramid's, not the box's (whose x, y bounds are then infinite)."""
ENV = EnvironmentBox(np.array([-5.0, -8.0, 0.0]), np.array([25.0, 8.0, 8.0]))
MISSION = Mission(np.array([[0.0, 0.0, 2.0], [20.0, 0.0, 2.0]]), 3.0, 0.5)
PILLAR = Polytope.from_box([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0], name="pillar")
"""A box about its reference point, as a moving obstacle's shape."""
HULL = Polytope.from_vertices(
    np.array([[0.0, 0, 0], [1.2, 0, 0], [0, 1.2, 0], [0, 0, 1.2], [0.8, 0.8, 0.8]]) - 0.4,
    name="hull",
)
"""A general polytope (the exact projection, not the box clamp)."""
ROCK = Polytope.from_box([14.0, 1.0, 0.0], [15.0, 2.0, 4.0], name="rock")


def _config(
    mode: str = "separating", thrust: ThrustLimits = THRUST, **extra: object
) -> ControllerConfig:
    return ControllerConfig(
        environment=ENV,
        thrust=thrust,
        avoidance=mode,  # type: ignore[arg-type]
        control_weight=5.0,
        perception_radius=1.5,
        **extra,  # type: ignore[arg-type]
    )


def _crossing(k: int, T: float, N: int) -> StageObstacles:
    """The pillar crossing the leg at x = 9 (1.2 m/s, +y) and the hull crossing it at
    x = 12 (-y), each predicted at constant velocity (their true motion)."""
    translations = [[9.0, -4.5 + 1.2 * k * T, 2.0], [12.0, 5.0 - 1.0 * k * T, 2.0]]
    return StageObstacles.constant_velocity(
        (PILLAR, HULL), translations, [[0.0, 1.2, 0.0], [0.0, -1.0, 0.0]], T, N
    )


SHAPES_AND_VELOCITIES = ((PILLAR, np.array([0.0, 1.2, 0.0])), (HULL, np.array([0.0, -1.0, 0.0])))


def test_every_step_with_crossing_obstacles_matches_the_twin_and_keeps_out() -> None:
    ctl = GuidanceController(_config(), MISSION, [ROCK])
    T, N = ctl.config.period, ctl.config.horizon
    x = np.concatenate([MISSION.waypoints[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    shapes = _crossing(0, T, N).shapes
    with_rows = both = 0
    clearance = math.inf
    for k in range(200):
        p, v = x[:3].copy(), x[3:].copy()
        stage = _crossing(k, T, N)
        stage = StageObstacles(shapes, stage.offsets, stage.current)  # the same shapes
        twin = ctl._prepare_avoiding(p, x.copy(), stage=stage)
        out = ctl.step(p, v, stage_obstacles=stage)
        d = out.diagnostics
        assert d.moving_obstacles == twin.moving and d.obstacles == twin.obstacles
        np.testing.assert_allclose(d.reference, twin.reference, rtol=0, atol=1e-12)
        assert d.speed_limit == pytest.approx(twin.speed_limit, abs=1e-12)
        n = ctl._n_moving_perceived
        kernel = dict(
            zip(ctl._moving.perceived[:n].tolist(), ctl._moving.distances[:n].tolist(), strict=True)
        )
        assert sorted(kernel) == sorted(twin.moving_distances)
        for i, dist in twin.moving_distances.items():
            assert kernel[i] == pytest.approx(dist, abs=1e-8)
        qp = twin.qp
        if d.moving_obstacles:
            with_rows += 1
            both += len(d.moving_obstacles) == 2
            width = 2 * (len(d.obstacles) + len(d.moving_obstacles))
            normals, offsets = ctl._stage_normals[:, :width], ctl._stage_offsets[:, :width]
            np.testing.assert_allclose(normals, qp.stage_normals, rtol=0, atol=1e-9)
            np.testing.assert_allclose(offsets, qp.stage_offsets, rtol=0, atol=1e-9)
            # Independent: each moving row's shape, translated to the stage it binds, lies
            # behind the row (all its vertices), margin included.
            ks, km = len(d.obstacles), len(d.moving_obstacles)
            margin = ctl.config.face_margin
            poses = stage.poses()
            for j, i in enumerate(d.moving_obstacles):
                for slot in (ks + j, 2 * ks + km + j):
                    for t in range(N):
                        vertices = stage.shapes[i].vertices + poses[i, t + 1]
                        worst = np.max(vertices @ normals[t, slot]) - (offsets[t, slot] - margin)
                        assert worst <= 1e-9
        fresh = PrioritySoftenedSolver(qp).solve(qp)
        assert d.solution.status is fresh.status
        np.testing.assert_allclose(d.solution.dU, fresh.dU, rtol=0, atol=1e-6)
        a = out.command.acceleration
        for tau in np.linspace(0.0, T, 11)[1:]:  # the exact path and poses between samples
            y = p + v * tau + 0.5 * a * tau**2
            for (shape, velocity), o in zip(SHAPES_AND_VELOCITIES, stage.current, strict=True):
                clearance = min(clearance, shape.distance(y - (o + velocity * tau)))
        x = np.concatenate([p + v * T + 0.5 * a * T**2, v + a * T])
        if d.finished and np.linalg.norm(v) < 0.05:
            break
    assert ctl.progress.finished
    assert with_rows > 20 and both > 0
    assert clearance > 0.0


def test_no_stage_obstacles_is_the_step_without_them_bit_for_bit() -> None:
    plain = GuidanceController(_config(), MISSION, [ROCK])
    empty = GuidanceController(_config(), MISSION, [ROCK])
    none = StageObstacles((), np.zeros((0, 20, 3)))
    x = np.concatenate([MISSION.waypoints[0], np.zeros(3)])
    for _ in range(60):
        a = plain.step(x[:3], x[3:])
        b = empty.step(x[:3], x[3:], stage_obstacles=none)
        assert np.array_equal(a.command.acceleration, b.command.acceleration)
        assert np.array_equal(a.diagnostics.predicted, b.diagnostics.predicted)
        u = a.command.acceleration
        x = np.concatenate([x[:3] + 0.1 * x[3:] + 0.005 * u, x[3:] + 0.1 * u])


@pytest.mark.parametrize("mode", ["face", "corridor"])
def test_the_face_and_corridor_modes_refuse_stage_obstacles(mode: str) -> None:
    corridors = [(np.array([[0.0, 1.0, 0.0]]), np.array([3.0]))] if mode == "corridor" else None
    ctl = GuidanceController(_config(mode), MISSION, [], corridors=corridors)
    stage = _crossing(0, 0.1, 20)
    with pytest.raises(ConfigError, match=r"stage_obstacles.*need controller.avoidance"):
        ctl.step(MISSION.waypoints[0], np.zeros(3), stage_obstacles=stage)
    ctl.step(MISSION.waypoints[0], np.zeros(3), stage_obstacles=StageObstacles((), []))


def test_offsets_that_do_not_cover_the_horizon_are_refused() -> None:
    ctl = GuidanceController(_config(), MISSION, [])
    with pytest.raises(ConfigError, match=r"stage_obstacles.offsets.*N = 20"):
        ctl.step(MISSION.waypoints[0], np.zeros(3), stage_obstacles=_crossing(0, 0.1, 12))


@pytest.mark.parametrize(
    ("shapes", "offsets", "current", "message"),
    [
        ((PILLAR,), np.zeros((2, 5, 3)), None, r"offsets.*shape \(n, N, 3\) with n = 1"),
        ((PILLAR,), np.zeros((1, 5, 2)), None, r"offsets.*shape \(n, N, 3\)"),
        ((PILLAR,), np.full((1, 5, 3), np.nan), None, r"offsets.*finite"),
        ((PILLAR,), np.zeros((1, 5, 3)), np.zeros((2, 3)), r"current.*\(1, 3\)"),
        (("box",), np.zeros((1, 5, 3)), None, r"shapes\[0\].*Polytope"),
    ],
)
def test_malformed_stage_obstacles_are_refused_by_field(
    shapes: tuple[object, ...], offsets: np.ndarray, current: object, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        StageObstacles(shapes, offsets, current)  # type: ignore[arg-type]


def test_constant_velocity_and_the_extrapolated_current_pose() -> None:
    stage = StageObstacles.constant_velocity((PILLAR,), [[1.0, 2.0, 3.0]], [[2.0, 0, -1]], 0.5, 3)
    np.testing.assert_allclose(stage.offsets[0], [[2, 2, 2.5], [3, 2, 2], [4, 2, 1.5]])
    again = StageObstacles(stage.shapes, stage.offsets)  # current: 2 o_1 - o_2
    np.testing.assert_allclose(again.current, [[1.0, 2.0, 3.0]])
    assert again.poses().shape == (1, 4, 3)


def test_the_braking_rule_stops_short_of_a_predicted_path_unless_it_covers_the_vehicle() -> None:
    poses = np.array([[5.0, -2.0, 0.0], [5.0, 0.0, 0.0], [5.0, 2.0, 0.0]])
    e = np.array([1.0, 0.0, 0.0])
    # Crossing ahead: the first pose on the line is the middle one, entered at x = 4.5.
    assert swept_entry(PILLAR, poses, np.zeros(3), e) == pytest.approx(4.5)
    # A path that sweeps over the origin: stopping cannot help.
    assert swept_entry(PILLAR, poses - [5.0, 0, 0], np.zeros(3), e) == math.inf


def test_a_stage_point_inside_leaves_by_the_face_the_box_reaches_soonest() -> None:
    """A point 0.3 m behind the pillar's -x face and 2.5 m below its top: with the same
    authority everywhere the -x face (0.3 m to clear); with 16 times the authority upwards
    the top (2.5 / 16 < 0.3 / 1); the half-space at the position first, if in time."""
    from waypoint_mpc.guidance.constraints import AccelerationBox
    from waypoint_mpc.guidance.moving import exit_face

    point = np.array([-0.2, 0.0, 0.5])
    even = AccelerationBox(lower=np.full(3, -1.0), upper=np.full(3, 1.0))
    strong_up = AccelerationBox(lower=np.full(3, -1.0), upper=np.array([1.0, 1.0, 16.0]))
    faces = PILLAR.normals
    assert faces[exit_face(PILLAR, point, 0.0, even)].tolist() == [-1.0, 0.0, 0.0]
    assert faces[exit_face(PILLAR, point, 0.0, strong_up)].tolist() == [0.0, 0.0, 1.0]
    # The half-space at the position, the -x face's plane here (0.3 m to clear at 1 m/s^2):
    # reached in time within 1 s (the static rule then), not within 0.5 s (a face then).
    natural = (np.array([-1.0, 0.0, 0.0]), 0.5)
    assert exit_face(PILLAR, point, 0.0, strong_up, natural, 1.0) == -1
    assert faces[exit_face(PILLAR, point, 0.0, strong_up, natural, 0.5)].tolist() == [0, 0, 1.0]


@pytest.mark.parametrize(
    ("thrust", "face"),
    [(THRUST, [0.0, 0.0, 1.0]), (PYRAMID, None)],
    ids=["box", "pyramid"],
)
def test_a_previous_plan_through_a_moving_shape_gets_exit_faces_as_in_the_twin(
    thrust: ThrustLimits, face: list[float] | None
) -> None:
    """The last plan runs straight through the pillar's predicted poses 0.3 s ahead (a
    vehicle that had not perceived it; 0.5 m back at 1 m/s^2 takes 1 s): the compiled
    rows equal the twin's, every stage takes one face of the shape (with the box the top:
    3 m to climb at 10 m/s^2 beats 0.5 m aside at 1 m/s^2; with the default pyramid, 4.9
    m/s^2 sideways and 6.4 m/s^2 up, a side), and the translated shape lies behind every
    row."""
    from waypoint_mpc.guidance.kernel_state import HAS_PLAN

    ctl = GuidanceController(_config(thrust=thrust), MISSION, [])
    p, v = np.array([6.0, 0.0, 2.0]), np.array([2.0, 0.0, 0.0])
    ctl.reset(p, v)
    ctl._plan[:] = p + np.arange(1, 21)[:, None] * 0.1 * v  # through x = 6.6 at t = 0.3 s
    ctl._has_plan = True
    ctl._codes[HAS_PLAN] = 1
    stage = StageObstacles.constant_velocity(
        (PILLAR,), [[6.6, -0.1, 2.0]], [[0.0, 0.4, 0.0]], 0.1, 20
    )
    twin = ctl._prepare_avoiding(p, np.concatenate([p, v]), stage=stage)
    out = ctl.step(p, v, stage_obstacles=stage)
    assert out.diagnostics.moving_obstacles == twin.moving == (0,)
    normals, offsets = ctl._stage_normals[:, :2], ctl._stage_offsets[:, :2]
    np.testing.assert_allclose(normals, twin.qp.stage_normals, rtol=0, atol=1e-9)
    np.testing.assert_allclose(offsets, twin.qp.stage_offsets, rtol=0, atol=1e-9)
    shifted = p + np.minimum(np.arange(2, 22), 20)[:, None] * 0.1 * v  # the shifted plan
    poses = stage.poses()
    inside = [t for t in range(20) if PILLAR.contains(shifted[t] - poses[0, t + 1])]
    assert inside  # the case under test
    if face is None:  # the pyramid: a side face, the same at every stage
        face = normals[0, 0].tolist()
        assert face[2] == 0.0
    np.testing.assert_array_equal(normals[:, 0], np.tile(face, (20, 1)))
    for t in range(20):
        for slot in (0, 1):
            vertices = PILLAR.vertices + poses[0, t + 1]
            margin = ctl.config.face_margin
            assert np.max(vertices @ normals[t, slot]) <= offsets[t, slot] - margin + 1e-9
