"""The compiled step against the readable functions it mirrors (``mission``, ``avoidance``,
``qp``, ``commands``) and against a fresh solve of the QP that ``build_qp`` gives."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from waypoint_mpc.guidance import avoidance, step_kernel
from waypoint_mpc.guidance.avoidance import FaceRule, choose_face
from waypoint_mpc.guidance.commands import command_from_acceleration
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SoftenedQPSolver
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


def _config(beta: float) -> ControllerConfig:
    return ControllerConfig(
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


@pytest.mark.parametrize("beta", [0.0, 0.4, 1.5])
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
        # The same QP solved from scratch, from the Python-built blocks of METHOD §3.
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
    )
    ctl = GuidanceController(cfg, mission, boxes)
    hard, soft = ctl._solver._hard._workspaces, ctl._solver._soft._workspaces
    models = (next(iter(hard.values())), next(iter(soft.values())))  # set up at construction
    x = np.zeros(6)
    face_sets = set()
    for _ in range(250):
        out = ctl.step(x[:3], x[3:])
        face_sets.add(tuple((c.obstacle, c.face) for c in out.diagnostics.faces))
        a = out.command.acceleration
        x = np.concatenate([x[:3] + x[3:] * 0.1 + 0.005 * a, x[3:] + 0.1 * a])
    assert len(face_sets) >= 3
    assert (next(iter(hard.values())), next(iter(soft.values()))) == models
    assert len(hard) == len(soft) == 1
