"""The compiled step against the readable functions it mirrors (``mission``, ``avoidance``,
``qp``, ``commands``) and against a fresh solve of the QP that ``build_qp`` gives: the face
mode's ``prepare_step``, and the separating and corridor modes' ``prepare_avoiding_step``
with its exact polytope projection (against a QP projection)."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.guidance import avoidance, step_kernel
from waypoint_mpc.guidance.avoidance import AvoidanceMode, FaceRule, choose_face
from waypoint_mpc.guidance.commands import command_from_acceleration
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission, corner_speed
from waypoint_mpc.guidance.solver import PrioritySoftenedSolver, SoftenedQPSolver
from waypoint_mpc.world import polytope_kernels
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

S = 1.0 / math.sqrt(2.0)
DIAMOND = Polytope.from_vertices(
    np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    @ np.array([[S, -S, 0.0], [S, S, 0.0], [0.0, 0.0, 1.0]]).T
    + [4.0, 3.0, 2.0],
    name="diamond",
)
TETRA = Polytope.from_vertices(
    np.array([[7.0, 0, 0], [10, 0, 0], [7, 3, 0], [7, 0, 3]]), name="tetra"
)
BOX = Polytope.from_box([1.0, -1.0, 0.0], [2.0, 1.5, 4.0], name="box")
WEDGE = Polytope.from_vertices(
    [[9, 4, 0], [11, 4, 0], [9, 6, 0], [11, 6, 0], [9, 4, 2], [9, 6, 2]], name="wedge"
)
"""Axis faces (bottom, back, sides) and one slanted face: both kinds of rows at once."""


def test_constants_agree_with_the_reference() -> None:
    assert step_kernel.ON_FACE_TOLERANCE == avoidance._ON_FACE_TOLERANCE
    codes = (
        step_kernel.RULE_POSITION_AND_TARGET,
        step_kernel.RULE_POSITION_ONLY,
        step_kernel.RULE_INSIDE,
    )
    rules = [FaceRule.POSITION_AND_TARGET, FaceRule.POSITION_ONLY, FaceRule.INSIDE]
    assert [list(FaceRule)[code] for code in codes] == rules  # the controller's lookup


def test_only_exact_coordinate_axes_are_folded() -> None:
    codes = step_kernel.face_axis_codes(BOX.normals)
    assert codes.tolist() == [0, 1, 2, 3, 4, 5]  # +x, -x, +y, -y, +z, -z
    assert np.all(
        step_kernel.face_axis_codes(DIAMOND.normals)[np.abs(DIAMOND.normals[:, 2]) < 1] < 0
    )
    slanted = step_kernel.face_axis_codes(np.array([[1.0, 1e-17, 0.0], [0.0, 0.0, -1.0]]))
    assert slanted.tolist() == [step_kernel.GENERAL_FACE, 5]


@pytest.mark.parametrize("polytope", [BOX, DIAMOND, TETRA, WEDGE], ids=lambda p: p.name)
def test_compiled_face_rule_matches_avoidance_choose_face(polytope: Polytope) -> None:
    rng = np.random.default_rng(7)
    centre = polytope.vertices.mean(axis=0)
    n = polytope.n_faces
    for _ in range(3000):
        position, target = centre + rng.normal(scale=2.5, size=(2, 3))
        if rng.random() < 0.3:  # put the position on a face plane: the tolerance cases
            k = rng.integers(n)
            position = position - polytope.face_signed_distances(position)[k] * polytope.normals[k]
        previous = int(rng.integers(-1, n))
        expected = choose_face(polytope, position, target, None if previous < 0 else previous)
        face, rule = step_kernel.choose_face(
            polytope.normals, polytope.offsets, 0, n, position, target, previous
        )
        assert (face, list(FaceRule)[rule]) == expected


def _config(beta: float, avoidance: str = "face") -> ControllerConfig:
    return ControllerConfig(
        avoidance=avoidance,  # type: ignore[arg-type]
        environment=EnvironmentBox(np.array([-5.0, -5.0, -1.0]), np.array([15.0, 10.0, 8.0])),
        thrust=ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])),
        control_weight=5.0,
        perception_radius=beta,
        heading=0.3,
        mass=1.2,
    )


MISSION = Mission(
    np.array(
        [
            [0, -2.5, 1],
            [3, -2.5, 1],
            [3, 5, 4],
            [8.5, 4.6, 2.5],
            [10, 6.6, 2.5],
            [12, 5, 1],
            [12, -1, 1],
            [8.5, -1, 1],
            [8.5, 1.5, 4.5],
            [0.5, 0.5, 2],
        ]
    ),
    speed=4.0,
    detection_radius=0.5,
)
"""Beside the box, over the diamond, past the wedge and the tetrahedron, then head-on
into the box (the last target lies behind it): every face rule, both kinds of face, and
softened steps where the vehicle cannot stop in time."""


def _slow(value: float) -> Any:
    """A parameter left out of the fast selection (``-m "not slow"``)."""
    return pytest.param(value, marks=pytest.mark.slow)


@pytest.mark.parametrize("beta", [_slow(0.0), 0.4, _slow(1.5)])  # 0.4: obstacles perceived
def test_every_step_matches_the_python_twin_and_a_fresh_solve(beta: float) -> None:
    ctl = GuidanceController(_config(beta), MISSION, [BOX, DIAMOND, TETRA, WEDGE])
    T = ctl.config.period
    x = np.concatenate([MISSION.waypoints[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    rules: set[FaceRule] = set()
    softened = general = 0
    for _ in range(400):
        p, v = x[:3].copy(), x[3:].copy()
        previous_input = ctl.previous_input
        progress, faces, reference, qp = ctl._prepare(p, x.copy())
        out = ctl.step(p, v)
        d = out.diagnostics
        assert (d.target, d.finished) == (progress.target, progress.finished)
        assert [(c.obstacle, c.face, c.rule) for c in d.faces] == [
            (c.obstacle, c.face, c.rule) for c in faces
        ]
        np.testing.assert_allclose([c.distance for c in d.faces], [c.distance for c in faces])
        np.testing.assert_allclose(d.reference, reference, rtol=0, atol=1e-12)
        rules.update(c.rule for c in d.faces)
        general += any(
            step_kernel.face_axis_codes(ctl.obstacles.obstacles[c.obstacle].normals)[c.face] < 0
            for c in d.faces
        )
        # The same QP solved from scratch, from the Python-built blocks of docs/method.md §3.
        # (A cold start may stop up to DAQP's primal tolerance from the optimum: ~1e-7.)
        fresh = SoftenedQPSolver(qp).solve(qp)
        assert d.solution.status is fresh.status
        np.testing.assert_allclose(d.solution.dU, fresh.dU, rtol=0, atol=1e-6)
        np.testing.assert_allclose(d.solution.slack, fresh.slack, rtol=0, atol=1e-6)
        softened += d.softened
        np.testing.assert_allclose(
            d.predicted, qp.predicted_positions(d.solution.dU), rtol=0, atol=1e-12
        )
        u = ctl.acceleration_box.clip(previous_input + d.solution.dU[:3])
        np.testing.assert_allclose(out.command.acceleration, u, rtol=0, atol=1e-15)
        expected = command_from_acceleration(u, 1.2, 0.3)
        for name in ("thrust_vector", "thrust", "tilt", "tilt_axis", "heading", "attitude"):
            np.testing.assert_allclose(
                getattr(out.command, name), getattr(expected, name), rtol=0, atol=1e-14
            )
        a = out.command.acceleration
        x = np.concatenate([p + v * T + 0.5 * a * T**2, v + a * T])
    assert d.target == MISSION.n_waypoints - 1
    if beta == 0.0:
        assert not rules
    else:  # the last leg ends in the box: it enters, and the QP is softened
        assert FaceRule.INSIDE in rules and softened > 0
    if beta > 1.0:
        assert rules == set(FaceRule) and general > 50


def test_a_mission_among_boxes_keeps_one_workspace_per_stage() -> None:
    """Box faces share the environment rows: no DAQP set-up after construction (not even in
    the first step), however often the chosen faces change."""
    boxes = [Polytope.from_box([x, 1, 0], [x + 2, 11, 10]) for x in (2.0, 7.0, 12.0)]
    mission = Mission(
        np.array(
            [[0, 0, 0], [0, 2, 12], [3, 2, 10.1], [3, 10, 10.1], [8, 10, 10.1], [13, 2, 10.1]]
        ),
        speed=4.0,
        detection_radius=0.5,
    )
    cfg = ControllerConfig(
        environment=EnvironmentBox(np.array([-5.0, -5.0, -5.0]), np.array([15.0, 20.0, 15.0])),
        thrust=ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])),
        control_weight=5.0,
        perception_radius=1.5,
        avoidance="face",  # type: ignore[arg-type]
    )
    ctl = GuidanceController(cfg, mission, boxes, compiled_solve=False)
    compiled = GuidanceController(cfg, mission, boxes)
    assert compiled._compiled is not None
    hard, soft = ctl._solver._hard._workspaces, ctl._solver._soft._workspaces
    models = (next(iter(hard.values())), next(iter(soft.values())))  # set up at construction
    x = np.zeros(6)
    face_sets = set()
    for _ in range(250):
        out = ctl.step(x[:3], x[3:])
        compiled.step(x[:3], x[3:])
        face_sets.add(tuple((c.obstacle, c.face) for c in out.diagnostics.faces))
        a = out.command.acceleration
        x = np.concatenate([x[:3] + x[3:] * 0.1 + 0.005 * a, x[3:] + 0.1 * a])
    assert len(face_sets) >= 3
    assert (next(iter(hard.values())), next(iter(soft.values()))) == models
    assert len(hard) == len(soft) == 1
    # The compiled step's workspaces: the template's alone, in slot 0 (keys of length 0).
    for stage in (compiled._compiled.hard, compiled._compiled.soft):
        assert stage.keys[:, 0].tolist() == [0] + [-1] * (stage.keys.shape[0] - 1)


# --- the separating and corridor modes ---------------------------------------------------

OCTAHEDRON = Polytope.from_vertices(
    np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) * 1.5,
    name="octahedron",
)
"""Four faces meet at each vertex: the degenerate case of an active-set projection."""
PYRAMID = Polytope.from_vertices(
    [[1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0], [0, 0, 2]], name="pyramid"
)


def _qp_projection(polytope: Polytope, q: np.ndarray) -> np.ndarray:
    """min ||y - q||^2 s.t. Theta y <= theta, by Clarabel (interior point, tight)."""
    import clarabel
    from scipy import sparse

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix(2.0 * np.eye(3)),
        -2.0 * q,
        sparse.csc_matrix(polytope.normals),
        np.array(polytope.offsets),
        [clarabel.NonnegativeConeT(polytope.n_faces)],
        settings,
    )
    return np.asarray(solver.solve().x)


@pytest.mark.parametrize(
    "polytope",
    [
        DIAMOND,
        TETRA,
        WEDGE,
        OCTAHEDRON,
        PYRAMID,
        *[
            Polytope.from_vertices(np.random.default_rng(n).normal(size=(n, 3)), name=f"hull{n}")
            for n in (6, 12, 40)
        ],
    ],
    ids=lambda p: p.name,
)
def test_compiled_projection_matches_a_qp_projection(polytope: Polytope) -> None:
    rng = np.random.default_rng(11)
    centre = polytope.vertices.mean(axis=0)
    x, active = np.empty(3), np.zeros(3, dtype=np.int64)
    warm, warm_active, n_warm = centre.copy(), np.zeros(3, dtype=np.int64), 0
    for k in range(400):
        q = centre + rng.normal(scale=3.0, size=3)
        if k % 4 == 0:  # near a vertex, where several faces meet
            q = polytope.vertices[rng.integers(len(polytope.vertices))] + 0.3 * rng.normal(size=3)
        expected = _qp_projection(polytope, q) if polytope.contains(q) is False else q
        x[:] = centre
        n = polytope_kernels.project_polytope(
            polytope.normals, polytope.offsets, 0, polytope.n_faces, q, x, active, 0
        )
        assert n >= 0
        np.testing.assert_allclose(x, expected, atol=1e-7)
        assert np.linalg.norm(x - q) == pytest.approx(polytope.distance(q), abs=1e-6)
        assert np.max(polytope.face_signed_distances(x)) <= 1e-9  # feasible
        # Warm-started from the previous answer and its active faces: the same point.
        n_warm = polytope_kernels.project_polytope(
            polytope.normals, polytope.offsets, 0, polytope.n_faces, q, warm, warm_active, n_warm
        )
        assert n_warm >= 0
        np.testing.assert_allclose(warm, x, atol=1e-9)


def test_compiled_rays_and_corner_speeds_match_the_readable_ones() -> None:
    rng = np.random.default_rng(5)
    corridor = DIAMOND.halfspaces
    for _ in range(2000):
        origin = DIAMOND.vertices.mean(axis=0) + rng.normal(scale=3.0, size=3)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        n, c = DIAMOND.normals, DIAMOND.offsets
        assert step_kernel.ray_entry(n, c, 0, DIAMOND.n_faces, origin, d) == pytest.approx(
            avoidance.ray_entry(DIAMOND, origin, d), abs=1e-12
        )
        assert step_kernel.ray_exit(n, c, 0, DIAMOND.n_faces, origin, d) == pytest.approx(
            avoidance.ray_exit(corridor, origin, d), abs=1e-12
        )
    box = ThrustBox(np.array([-1.0, -1.5, 2.0]), np.array([1.0, 1.0, 19.81])).acceleration_box(1.0)
    for _ in range(500):
        w = rng.normal(scale=5.0, size=(3, 3))
        expected = corner_speed(w, 1, box, 0.6, 0.5)
        got = step_kernel.corner_speed(w, 1, box.lower, box.upper, box.apex, 0.0, 0.6, 0.5)
        assert got == pytest.approx(expected, rel=1e-12)
        d = w[0] / np.linalg.norm(w[0])
        assert step_kernel.authority(box.lower, box.upper, *d) == pytest.approx(box.authority(d))


def _fly_and_compare(
    ctl: GuidanceController, steps: int, start: np.ndarray | None = None
) -> dict[str, float]:
    """Fly the model in closed loop (from ``start``, default the first waypoint); at every
    step the compiled step must equal its Python twin (``_prepare_avoiding``) and the QP
    solved afresh. Returns counts of what happened."""
    T = ctl.config.period
    origin = ctl.mission.waypoints[0] if start is None else start
    x = np.concatenate([origin, np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    seen = {"rows": 0, "softened": 0, "corridors": 0, "penetration": 0.0}
    legs = set()
    for _ in range(steps):
        p, v = x[:3].copy(), x[3:].copy()
        twin = ctl._prepare_avoiding(p, x.copy())
        out = ctl.step(p, v)
        d = out.diagnostics
        assert (d.target, d.finished) == (twin.progress.target, twin.progress.finished)
        assert d.obstacles == twin.obstacles
        np.testing.assert_allclose(d.reference, twin.reference, rtol=0, atol=1e-12)
        assert d.speed_limit == pytest.approx(twin.speed_limit, abs=1e-12)
        qp = twin.qp
        if d.obstacles:
            width = 2 * len(d.obstacles)
            np.testing.assert_allclose(ctl._stage_normals[:, :width], qp.stage_normals, atol=1e-9)
            np.testing.assert_allclose(ctl._stage_offsets[:, :width], qp.stage_offsets, atol=1e-9)
            n = ctl._n_perceived
            kernel = dict(
                zip(
                    ctl._perceived_obstacles[:n].tolist(),
                    ctl._obstacle_distances[:n].tolist(),
                    strict=True,
                )
            )
            assert sorted(kernel) == sorted(twin.distances)  # the index misses none
            for i, dist in twin.distances.items():
                assert kernel[i] == pytest.approx(dist, abs=1e-8)
            seen["rows"] += 1
        if ctl.mode is AvoidanceMode.CORRIDOR:
            assert d.corridor == twin.corridor
            legs.add(d.corridor)
        fresh = PrioritySoftenedSolver(qp).solve(qp)
        assert d.solution.status is fresh.status
        np.testing.assert_allclose(d.solution.dU, fresh.dU, rtol=0, atol=1e-6)
        np.testing.assert_allclose(
            d.predicted, qp.predicted_positions(d.solution.dU), rtol=0, atol=1e-12
        )
        seen["softened"] += d.softened
        a = out.command.acceleration
        for tau in np.linspace(0.0, T, 11)[1:]:  # the exact parabola between the samples
            y = p + v * tau + 0.5 * a * tau**2
            for o in ctl.obstacles.obstacles:
                seen["penetration"] = max(seen["penetration"], o.penetration(y))
        x = np.concatenate([p + v * T + 0.5 * a * T**2, v + a * T])
        if d.finished and np.linalg.norm(v) < 0.05:
            break
    seen["corridors"] = len(legs)
    return seen


@pytest.mark.parametrize("beta", [_slow(0.0), 0.4, _slow(1.5)])  # 0.4: obstacles perceived
def test_every_separating_step_matches_the_python_twin_and_a_fresh_solve(beta: float) -> None:
    """MISSION past and over boxes, hulls and a wedge, ending head-on into the box: the
    separating rows keep the vehicle out (in front of the box, it stops)."""
    ctl = GuidanceController(_config(beta, "separating"), MISSION, [BOX, DIAMOND, TETRA, WEDGE])
    seen = _fly_and_compare(ctl, 450)
    if beta == 0.0:
        assert seen["rows"] == 0
    else:
        assert seen["rows"] > 100 and seen["softened"] == 0 and seen["penetration"] == 0.0


def test_every_corridor_step_matches_the_python_twin_and_a_fresh_solve() -> None:
    """A dog-leg round a wall through two corridors, the second taking over at the corner."""
    wall = Polytope.from_box([4.0, -3.0, 0.0], [5.0, 3.0, 6.0], name="wall")
    mission = Mission(np.array([[0.0, 0, 2], [4.5, -4.0, 2], [9.0, 0, 2]]), 3.0, 0.5)
    s = 1.0 / math.sqrt(2.0)
    corridors = [
        (np.array([[s, s, 0.0]]), np.array([s * (4.0 - 3.0) - 0.1])),  # x + y <= 1 - ..
        (np.array([[-s, s, 0.0]]), np.array([s * (-5.0 - 3.0) - 0.1])),  # y - x <= -8 - ..
    ]
    config = ControllerConfig(
        environment=EnvironmentBox(np.array([-5.0, -8.0, 0.0]), np.array([15.0, 8.0, 8.0])),
        thrust=ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])),
        control_weight=5.0,
        perception_radius=1.0,
        avoidance=AvoidanceMode.CORRIDOR,
    )
    ctl = GuidanceController(config, mission, [wall], corridors=corridors)
    seen = _fly_and_compare(ctl, 300)
    assert seen["corridors"] == 2 and seen["penetration"] == 0.0 and seen["softened"] == 0
    assert ctl.progress.finished


@pytest.mark.slow
def test_a_target_hidden_behind_an_obstacle_is_reached_by_way_of_the_legs_start() -> None:
    """Off the clear leg A -> B, close to a box that hides B (the line p -> B crosses it)
    while p -> A and the leg itself are clear: the reference heads back towards A instead
    of stopping in front of the box for good, then flies on to B; compiled and readable
    steps agree throughout."""
    box = Polytope.from_box([4.0, 0.5, 0.0], [6.0, 3.0, 5.0], name="box")
    mission = Mission(np.array([[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]]), 2.0, 0.5)
    ctl = GuidanceController(_config(1.5, "separating"), mission, [box])
    p = np.array([3.3, 2.5, 2.0])
    assert avoidance.reference_aim(p, 1, mission, [box]) == 0
    seen = _fly_and_compare(ctl, 400, start=p)
    assert ctl.progress.finished
    assert seen["penetration"] == 0.0 and seen["softened"] == 0


def test_a_leg_through_an_obstacle_is_not_flown_back_to_its_start() -> None:
    """With the leg A -> B itself crossing the box (planning off), going back to A cannot
    help: the reference keeps heading for B and stops in front of the box."""
    box = Polytope.from_box([4.0, -1.0, 0.0], [6.0, 3.0, 5.0], name="box")
    mission = Mission(np.array([[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]]), 2.0, 0.5)
    p = np.array([2.0, 0.0, 2.0])
    assert avoidance.reference_aim(p, 1, mission, [box]) == 1
    hidden = Polytope.from_box([4.0, 0.5, 0.0], [6.0, 3.0, 5.0], name="box")
    assert avoidance.reference_aim(np.array([2.0, 2.0, 2.0]), 1, mission, [hidden]) == 0
    assert avoidance.reference_aim(np.array([2.0, 2.0, 2.0]), 1, mission, []) == 1


def test_constants_of_the_new_modes_agree_with_the_reference() -> None:
    assert step_kernel.INSIDE_TOLERANCE == avoidance.INSIDE_TOLERANCE
    assert (step_kernel.MODE_SEPARATING, step_kernel.MODE_CORRIDOR) == (0, 1)
