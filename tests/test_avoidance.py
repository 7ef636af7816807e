"""Perception (docs/method.md §4, eq. 4.20) and the face rule of ``avoidance``'s docstring, on the
SCENARIOS.md boxes at the positions the missions fly through and on non-axis-aligned
polytopes, each expectation derived by hand from the face signed distances; then the
separating half-spaces, the corridors and the braking limits of the other two modes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import (
    MAX_CORRIDOR_FACES,
    AvoidanceMode,
    FaceChoice,
    FaceRule,
    ObstacleField,
    active_corridor,
    avoidance_mode,
    braking_limits,
    choose_face,
    corridor_halfspaces,
    nearest_obstacles,
    perceive_along,
    perception_reach,
    ray_entry,
    ray_exit,
    separating_halfspace,
    separating_halfspaces,
    shifted_plan,
    validate_corridors,
    validate_perception_radius,
)
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.polytope import Polytope

BOX_A = Polytope.from_box([6.0, 6.0, 0.0], [16.0, 16.0, 10.0], name="A")
"""Family A obstacle; faces in SCENARIOS.md order: +x, -x, +y, -y, +z, -z."""
PLUS_X, MINUS_X, PLUS_Y, MINUS_Y, PLUS_Z, MINUS_Z = range(6)

S = 1.0 / math.sqrt(2.0)
DIAMOND = Polytope.from_vertices(
    np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    @ np.array([[S, -S, 0.0], [S, S, 0.0], [0.0, 0.0, 1.0]]).T,
    name="diamond",
)
"""The cube [-1, 1]^3 turned 45 deg about z: faces n . r <= 1 with n = (+-1, +-1, 0)/sqrt 2
and (0, 0, +-1)."""

TETRA = Polytope.from_vertices([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], name="tetra")
"""Faces -x <= 0, -y <= 0, -z <= 0 and (x + y + z)/sqrt 3 <= 1/sqrt 3."""


def _face(poly: Polytope, normal: list[float]) -> int:
    """Index of the face with this outward normal (hull face order is Qhull's)."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    (index,) = np.nonzero(np.all(np.abs(poly.normals - n) < 1e-9, axis=1))[0]
    return int(index)


# --- perception ------------------------------------------------------------------------


def test_zero_perception_radius_perceives_nothing_even_inside() -> None:
    field = ObstacleField([BOX_A])
    assert field.perceive(np.array([10.0, 10.0, 5.0]), 0.0) == []
    assert field.perceive(np.array([16.0, 10.0, 5.0]), 0.0) == []  # on the boundary
    assert field.choose_faces(np.array([10.0, 10.0, 5.0]), np.array([25.0, 5.0, 5.0]), 0.0) == ()


def test_an_empty_field_perceives_nothing() -> None:
    field = ObstacleField([])
    assert len(field) == 0
    assert field.perceive(np.zeros(3), 10.0) == []


def test_an_obstacle_exactly_at_the_perception_radius_is_perceived() -> None:
    field = ObstacleField([BOX_A])
    assert field.perceive(np.array([17.0, 10.0, 5.0]), 1.0) == [(0, 1.0)]
    assert field.perceive(np.array([17.0 + 1e-9, 10.0, 5.0]), 1.0) == []
    # Off a corner: distance hypot(3, 4) = 5 exactly.
    assert field.perceive(np.array([19.0, 20.0, 5.0]), 5.0) == [(0, 5.0)]


def test_the_face_bound_does_not_admit_an_obstacle_beyond_the_radius() -> None:
    # Off the tetrahedron's corner at the origin: every face is 1 m away, the corner sqrt 3.
    field = ObstacleField([TETRA])
    p = np.array([-1.0, -1.0, -1.0])
    assert field.perceive(p, 1.5) == []
    ((index, d),) = field.perceive(p, 1.8)
    assert index == 0 and d == pytest.approx(math.sqrt(3.0), abs=1e-9)


def test_perceived_obstacles_and_distances_agree_with_polytope_distance() -> None:
    shifted_tetra = Polytope.from_vertices(TETRA.vertices * 3.0 + [20.0, 0.0, 0.0])
    obstacles = [
        BOX_A,
        Polytope.from_vertices(DIAMOND.vertices * 2 + [0.0, 20.0, 5.0]),
        shifted_tetra,
    ]
    field = ObstacleField(obstacles)
    rng = np.random.default_rng(0)
    seen = set()
    for p in rng.uniform([-5, -5, -5], [30, 30, 15], size=(300, 3)):
        radius = float(rng.uniform(0.0, 8.0))
        got = field.perceive(p, radius)
        expected = [(i, o.distance(p)) for i, o in enumerate(obstacles) if o.distance(p) <= radius]
        assert [i for i, _ in got] == [i for i, _ in expected]
        for (_, d), (_, e) in zip(got, expected, strict=True):
            assert d == pytest.approx(e, abs=1e-12)
        seen.update(i for i, _ in got)
    assert seen == {0, 1, 2}


def test_choose_faces_gives_one_face_per_perceived_obstacle() -> None:
    far_box = Polytope.from_box([40.0, 40.0, 0.0], [45.0, 45.0, 10.0])
    field = ObstacleField([far_box, BOX_A])
    position, target = np.array([8.0, 5.0, 5.0]), np.array([25.0, 5.0, 5.0])
    (choice,) = field.choose_faces(position, target, radius=1.5)
    assert choice == FaceChoice(
        obstacle=1, face=MINUS_Y, rule=FaceRule.POSITION_AND_TARGET, distance=1.0
    )
    np.testing.assert_array_equal(field.face_normal(choice), [0.0, -1.0, 0.0])
    assert field.face_offset(choice) == -6.0  # -y <= -6, i.e. the half-space y <= 6 is kept out


def test_choose_faces_keeps_the_previous_face_per_obstacle() -> None:
    field = ObstacleField([BOX_A])
    # On the A2 last leg both +x and +z admit position and target (see the margin test).
    position, target = np.array([19.0, 11.0, 10.5]), np.array([20.0, 11.0, 10.5])
    (fresh,) = field.choose_faces(position, target, radius=5.0)
    assert fresh.face == PLUS_X
    previous = (
        FaceChoice(obstacle=0, face=PLUS_Z, rule=FaceRule.POSITION_AND_TARGET, distance=1.0),
    )
    (kept,) = field.choose_faces(position, target, radius=5.0, previous=previous)
    assert kept.face == PLUS_Z
    # A previous choice for another obstacle index does not leak across.
    other = (FaceChoice(obstacle=3, face=PLUS_Z, rule=FaceRule.POSITION_AND_TARGET, distance=1.0),)
    assert field.choose_faces(position, target, radius=5.0, previous=other)[0].face == PLUS_X


# --- the face rule on the scenario boxes -----------------------------------------------


@pytest.mark.parametrize(
    "position",
    [[8.0, 5.0, 5.0], [8.0, 4.5, 5.0], [7.9, 5.1, 4.9], [12.0, 5.2, 5.0], [15.5, 5.9, 5.0]],
)
def test_a1_leg_to_w4_imposes_the_side_face_y_below_6(position: list[float]) -> None:
    # Heading from near w3 = [8, 5, 5] to w4 = [25, 5, 5]: only the -y face has both the
    # position (y < 6) and the target (y = 5) on its exterior.
    face, rule = choose_face(BOX_A, np.array(position), np.array([25.0, 5.0, 5.0]))
    assert (face, rule) == (MINUS_Y, FaceRule.POSITION_AND_TARGET)
    np.testing.assert_array_equal(BOX_A.normals[face], [0.0, -1.0, 0.0])


def test_a1_leg_from_w2_to_w3_also_uses_the_side_face() -> None:
    face, rule = choose_face(BOX_A, np.array([8.0, 1.5, 5.0]), np.array([8.0, 5.0, 5.0]))
    assert (face, rule) == (MINUS_Y, FaceRule.POSITION_AND_TARGET)


@pytest.mark.parametrize(
    ("position", "target"),
    [
        ([12.0, 11.0, 16.0], [12.0, 11.0, 10.5]),  # descending from w2 to w3
        ([12.0, 11.0, 11.0], [12.0, 11.0, 10.5]),
        ([12.0, 11.0, 10.5], [20.0, 11.0, 10.5]),  # at w3, heading to w4
        ([14.0, 11.0, 10.4], [20.0, 11.0, 10.5]),
    ],
)
def test_a2_imposes_the_top_face(position: list[float], target: list[float]) -> None:
    face, rule = choose_face(BOX_A, np.array(position), np.array(target))
    assert (face, rule) == (PLUS_Z, FaceRule.POSITION_AND_TARGET)


def test_a_position_on_the_face_plane_counts_as_outside_it() -> None:
    face, rule = choose_face(BOX_A, np.array([12.0, 11.0, 10.0]), np.array([20.0, 11.0, 10.5]))
    assert (face, rule) == (PLUS_Z, FaceRule.POSITION_AND_TARGET)


def test_when_two_faces_qualify_the_larger_margin_wins() -> None:
    # Near w4 of A2: +x has sd 3 (position) and 4 (target), margin 3; +z has 0.5 and 0.5.
    position, target = np.array([19.0, 11.0, 10.5]), np.array([20.0, 11.0, 10.5])
    np.testing.assert_allclose(BOX_A.face_signed_distances(position)[[PLUS_X, PLUS_Z]], [3.0, 0.5])
    assert choose_face(BOX_A, position, target) == (PLUS_X, FaceRule.POSITION_AND_TARGET)
    # Corner region beside +x and +y: margins min(2, 4) = 2 for +x, min(1, 2) = 1 for +y.
    corner, target = np.array([18.0, 17.0, 5.0]), np.array([20.0, 18.0, 5.0])
    assert choose_face(BOX_A, corner, target) == (PLUS_X, FaceRule.POSITION_AND_TARGET)
    # Swap the roles: +y now has the larger margin.
    corner, target = np.array([17.0, 18.0, 5.0]), np.array([18.0, 20.0, 5.0])
    assert choose_face(BOX_A, corner, target) == (PLUS_Y, FaceRule.POSITION_AND_TARGET)


def test_the_previous_face_is_kept_while_it_still_qualifies() -> None:
    corner, target = np.array([18.0, 17.0, 5.0]), np.array([20.0, 18.0, 5.0])
    assert choose_face(BOX_A, corner, target, previous=PLUS_Y) == (
        PLUS_Y,
        FaceRule.POSITION_AND_TARGET,
    )
    # Once the previous face no longer admits the target, the largest margin decides again.
    target_below = np.array([20.0, 15.0, 5.0])
    assert choose_face(BOX_A, corner, target_below, previous=PLUS_Y) == (
        PLUS_X,
        FaceRule.POSITION_AND_TARGET,
    )
    # A previous index that is not a face of this obstacle is ignored.
    assert choose_face(BOX_A, corner, target, previous=17) == (PLUS_X, FaceRule.POSITION_AND_TARGET)


def test_target_behind_the_obstacle_takes_the_face_the_target_violates_least() -> None:
    # Position outside -x (sd 3) and -y (sd 3); target [20, 12, 5] violates -x by 14 and -y
    # by 6 and the faces it is outside (+x) do not hold the position: rule 2 picks -y.
    position, target = np.array([3.0, 3.0, 5.0]), np.array([20.0, 12.0, 5.0])
    np.testing.assert_allclose(
        BOX_A.face_signed_distances(target)[[MINUS_X, MINUS_Y]], [-14.0, -6.0]
    )
    assert choose_face(BOX_A, position, target) == (MINUS_Y, FaceRule.POSITION_ONLY)
    # Never a face the position already violates, even one the target is well outside (+x).
    assert BOX_A.face_signed_distances(target)[PLUS_X] > 0


def test_target_inside_the_obstacle_also_falls_to_the_position_only_rule() -> None:
    position, target = np.array([3.0, 10.0, 5.0]), np.array([11.0, 10.0, 5.0])
    assert choose_face(BOX_A, position, target) == (MINUS_X, FaceRule.POSITION_ONLY)


@pytest.mark.parametrize(
    ("position", "face"),
    [
        ([7.0, 10.0, 5.0], MINUS_X),  # 1 m in from -x, 4 m or more from the others
        ([10.0, 15.5, 5.0], PLUS_Y),
        ([11.0, 11.0, 9.8], PLUS_Z),
        ([11.0, 11.0, 0.1], MINUS_Z),
    ],
)
def test_a_position_inside_takes_the_nearest_face(position: list[float], face: int) -> None:
    assert choose_face(BOX_A, np.array(position), np.array([25.0, 5.0, 5.0])) == (
        face,
        FaceRule.INSIDE,
    )


# --- the face rule on non-axis-aligned polytopes ---------------------------------------


def test_diamond_has_the_hand_derived_faces() -> None:
    assert DIAMOND.n_faces == 6 and DIAMOND.box_bounds is None
    for normal in ([1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0], [0, 0, 1], [0, 0, -1]):
        assert DIAMOND.offsets[_face(DIAMOND, normal)] == pytest.approx(1.0, abs=1e-12)


def test_diamond_only_face_admitting_both_is_chosen() -> None:
    # (3, 0, 0) and (0, 3, 0) are both outside n = (1, 1, 0)/sqrt 2 only (sd 3/sqrt 2 - 1).
    face, rule = choose_face(DIAMOND, np.array([3.0, 0.0, 0.0]), np.array([0.0, 3.0, 0.0]))
    assert (face, rule) == (_face(DIAMOND, [1, 1, 0]), FaceRule.POSITION_AND_TARGET)


def test_diamond_two_qualifying_faces_larger_margin_or_previous() -> None:
    # Position (3, 0, 0): sd 1.1213 on both (1, 1) and (1, -1). Target (3, 0.5, 0): sd 1.4749 on
    # (1, 1) and 0.7678 on (1, -1); margins 1.1213 and 0.7678.
    position, target = np.array([3.0, 0.0, 0.0]), np.array([3.0, 0.5, 0.0])
    pp, pm = _face(DIAMOND, [1, 1, 0]), _face(DIAMOND, [1, -1, 0])
    np.testing.assert_allclose(
        DIAMOND.face_signed_distances(target)[[pp, pm]], [3.5 * S - 1, 2.5 * S - 1], atol=1e-12
    )
    assert choose_face(DIAMOND, position, target) == (pp, FaceRule.POSITION_AND_TARGET)
    assert choose_face(DIAMOND, position, target, previous=pm) == (pm, FaceRule.POSITION_AND_TARGET)


def test_diamond_target_behind_picks_the_least_violated_face_of_the_position() -> None:
    # Position (3, 0, 0) is outside (1, 1) and (1, -1); target (-3, 0.2, 0) violates them by
    # 1 + 2.8/sqrt 2 and 1 + 3.2/sqrt 2: the first wins.
    face, rule = choose_face(DIAMOND, np.array([3.0, 0.0, 0.0]), np.array([-3.0, 0.2, 0.0]))
    assert (face, rule) == (_face(DIAMOND, [1, 1, 0]), FaceRule.POSITION_ONLY)


def test_diamond_inside_picks_the_nearest_face() -> None:
    # (0.5, 0.1, 0.3): 1 - 0.6/sqrt 2 = 0.576 from (1, 1), 0.717 from (1, -1), 0.7 from the top.
    face, rule = choose_face(DIAMOND, np.array([0.5, 0.1, 0.3]), np.array([5.0, 0.0, 0.0]))
    assert (face, rule) == (_face(DIAMOND, [1, 1, 0]), FaceRule.INSIDE)
    assert DIAMOND.penetration([0.5, 0.1, 0.3]) == pytest.approx(1 - 0.6 * S, abs=1e-12)


@pytest.mark.parametrize(
    ("position", "normal"),
    [
        ([0.3, 0.3, 0.3], [1, 1, 1]),  # 0.1/sqrt 3 = 0.058 from the slanted face, 0.3 from others
        ([0.1, 0.2, 0.3], [-1, 0, 0]),  # 0.1 from x = 0, 0.23 from the slanted face
        ([0.2, 0.05, 0.3], [0, -1, 0]),
    ],
)
def test_tetrahedron_inside_picks_the_nearest_face(
    position: list[float], normal: list[float]
) -> None:
    face, rule = choose_face(TETRA, np.array(position), np.array([2.0, 2.0, 2.0]))
    assert (face, rule) == (_face(TETRA, normal), FaceRule.INSIDE)


def test_tetrahedron_slanted_face_admits_position_and_target() -> None:
    face, rule = choose_face(TETRA, np.array([1.0, 1.0, 0.2]), np.array([0.2, 1.0, 1.0]))
    assert (face, rule) == (_face(TETRA, [1, 1, 1]), FaceRule.POSITION_AND_TARGET)


def test_tetrahedron_target_behind_picks_the_least_violated_face() -> None:
    # Position (-1, -1, 0.2) is outside -x and -y (sd 1 each); the target (0.5, 0.2, 2) is
    # outside only the slanted face, which the position is inside; it violates -x by 0.5 and
    # -y by 0.2: -y.
    face, rule = choose_face(TETRA, np.array([-1.0, -1.0, 0.2]), np.array([0.5, 0.2, 2.0]))
    assert (face, rule) == (_face(TETRA, [0, -1, 0]), FaceRule.POSITION_ONLY)


# --- perception radius -----------------------------------------------------------------


def test_perception_radius_zero_is_valid_and_means_off() -> None:
    assert validate_perception_radius(0) == 0.0
    assert validate_perception_radius(1.5) == 1.5


@pytest.mark.parametrize("radius", [-0.1, math.nan, math.inf])
def test_perception_radius_must_be_finite_and_non_negative(radius: float) -> None:
    with pytest.raises(ConfigError, match=r">= 0 \[m\]") as info:
        validate_perception_radius(radius)
    assert info.value.field == "controller.perception_radius"


# --- avoidance modes -------------------------------------------------------------------


def test_avoidance_mode_takes_its_names_and_refuses_others() -> None:
    assert avoidance_mode("face") is AvoidanceMode.FACE
    assert avoidance_mode(AvoidanceMode.CORRIDOR) is AvoidanceMode.CORRIDOR
    assert [m.value for m in AvoidanceMode] == ["face", "separating", "corridor"]
    for bad in ("faces", "", None, 1):
        with pytest.raises(ConfigError, match="choose one of face, separating, corridor") as info:
            avoidance_mode(bad)
        assert info.value.field == "controller.avoidance"


# --- separating half-spaces ---------------------------------------------------------------

UNIT = Polytope.from_box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], name="unit")


def test_separating_halfspace_of_a_box_passes_through_the_clamp_point() -> None:
    # Off the edge x = 1, z = 1: the clamp point is (1, 0.5, 1), the gap (1, 0, 2).
    n, c, inside = separating_halfspace(UNIT, np.array([2.0, 0.5, 3.0]), margin=0.1)
    np.testing.assert_allclose(n, np.array([1.0, 0.0, 2.0]) / math.sqrt(5.0), atol=1e-15)
    assert c == pytest.approx(3.0 / math.sqrt(5.0) + 0.1, abs=1e-15)  # n . (1, 0.5, 1) + margin
    assert not inside
    # Above the top face: the plane z >= 1.
    n, c, inside = separating_halfspace(UNIT, np.array([0.3, 0.6, 4.0]))
    np.testing.assert_array_equal(n, [0.0, 0.0, 1.0])
    assert (c, inside) == (1.0, False)
    # Off a vertex: the gap to (1, 1, 1) is (1, 2, 2), length 3.
    n, c, _ = separating_halfspace(UNIT, np.array([2.0, 3.0, 3.0]))
    np.testing.assert_allclose(n, [1 / 3, 2 / 3, 2 / 3], atol=1e-15)
    assert c == pytest.approx(5.0 / 3.0, abs=1e-15)


def test_a_point_inside_or_on_the_obstacle_is_flagged_with_the_nearest_face() -> None:
    n, c, inside = separating_halfspace(UNIT, np.array([0.5, 0.5, 0.9]))  # 0.1 below the top
    np.testing.assert_array_equal(n, [0.0, 0.0, 1.0])
    assert (c, inside) == (1.0, True)
    n, c, inside = separating_halfspace(UNIT, np.array([0.0, 0.5, 0.5]))  # on the -x face
    np.testing.assert_array_equal(n, [-1.0, 0.0, 0.0])
    assert (c, inside) == (0.0, True)


@pytest.mark.parametrize("polytope", [UNIT, DIAMOND, TETRA], ids=lambda p: p.name)
def test_every_separating_halfspace_keeps_the_whole_obstacle_behind_it(polytope: Polytope) -> None:
    """The plane through the closest point supports the obstacle: every vertex is behind it,
    the point in front at its distance, and nothing of the obstacle is nearer."""
    rng = np.random.default_rng(3)
    centre = polytope.vertices.mean(axis=0)
    for q in centre + rng.normal(scale=2.0, size=(300, 3)):
        n, c, inside = separating_halfspace(polytope, q)
        assert np.max(polytope.vertices @ n) <= c + 1e-9
        if not inside:
            assert n @ q - c == pytest.approx(polytope.distance(q), abs=1e-7)
            assert abs(np.linalg.norm(n) - 1.0) < 1e-12


def test_shifted_plan_drops_the_first_stage_and_repeats_the_last_or_is_the_free_response() -> None:
    plan = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(shifted_plan(plan, np.zeros(12)), plan[[1, 2, 3, 3]])
    free = np.arange(6.0)  # no plan yet: the free response, one stage a row
    np.testing.assert_array_equal(shifted_plan(None, free), [[0, 1, 2], [3, 4, 5]])


def test_separating_rows_carry_the_plane_before_an_inside_point_and_bind_each_chord() -> None:
    """Position above the unit box; stage points: above, inside, inside, off the +x side.
    Slot 0: each stage's own plane (the inside stages keep the one before); slot 1: the
    previous stage's (the position's for stage 0)."""
    field = ObstacleField([UNIT])
    position = np.array([0.5, 0.5, 2.0])
    points = np.array([[0.5, 0.5, 1.5], [0.5, 0.5, 0.5], [0.6, 0.5, 0.2], [1.5, 0.5, 0.5]])
    normals, offsets = separating_halfspaces(field, (0,), points, 0.05, position)
    top, side = [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]
    np.testing.assert_array_equal(normals[:, 0], [top, top, top, side])
    np.testing.assert_allclose(offsets[:, 0], [1.05, 1.05, 1.05, 1.05])
    np.testing.assert_array_equal(normals[:, 1], [top, top, top, top])  # the stage before's
    np.testing.assert_allclose(offsets[:, 1], [1.05] * 4)


def test_perception_is_a_tube_about_the_previous_plan() -> None:
    box = Polytope.from_box([5.0, 2.0, 0.0], [6.0, 3.0, 1.0])
    field = ObstacleField([BOX_A, box])
    position = np.array([0.0, 0.0, 0.5])
    points = np.array([[1.0, 0.0, 0.5], [2.0, 0.0, 0.5], [3.0, 0.0, 0.5], [5.5, 0.0, 0.5]])
    reach = perception_reach(1.0, position, points)
    assert reach == pytest.approx(1.0 + 0.5 * 2.5)  # beta + half the longest chord
    assert perception_reach(0.0, position, points) == 0.0  # beta = 0: avoidance off
    # The box is 2 m from the last stage point (and > 5 m from the position); BOX_A is
    # sqrt(0.5^2 + 6^2) > 6 m from every point.
    perceived = perceive_along(field, position, points, reach)
    assert [i for i, _ in perceived] == [1]
    assert perceived[0][1] == pytest.approx(2.0)
    assert perceive_along(field, position, points, 1.9) == []


def test_the_nearest_obstacles_are_kept_in_index_order() -> None:
    perceived = [(0, 3.0), (1, 0.5), (2, 2.0), (3, 0.5), (4, 9.0)]
    assert nearest_obstacles(perceived, 3) == (1, 2, 3)
    assert nearest_obstacles(perceived, 1) == (1,)  # ties: the lower index
    assert nearest_obstacles(perceived, 10) == (0, 1, 2, 3, 4)


# --- corridors -------------------------------------------------------------------------

LEGS = Mission(np.array([[0.0, 0, 1], [4, 0, 1], [4, 4, 1]]), 2.0, 0.5)
SLAB_X = (np.array([[0.0, 2.0, 0.0], [0.0, -1.0, 0.0]]), np.array([2.0, 1.0]))  # -1 <= y <= 1
SLAB_Y = (np.array([[3.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([15.0, -3.0]))  # 3 <= x <= 5


def test_corridors_are_scaled_to_unit_rows_and_must_hold_their_legs() -> None:
    first, second = validate_corridors([SLAB_X, SLAB_Y], LEGS)
    assert isinstance(first, HalfSpaces) and isinstance(second, HalfSpaces)
    np.testing.assert_allclose(first.A, [[0, 1, 0], [0, -1, 0]])
    np.testing.assert_allclose(first.b, [1.0, 1.0])
    np.testing.assert_allclose(second.b, [5.0, -3.0])
    assert first.contains(np.array([3.0, 1.0, 7.0])) and not first.contains(np.array([0, 1.1, 0]))
    with pytest.raises(ConfigError, match="one corridor per mission leg: 2"):
        validate_corridors([SLAB_X], LEGS)
    with pytest.raises(ConfigError, match=r"waypoints 1 and 2") as info:
        validate_corridors([SLAB_X, SLAB_X], LEGS)  # (4, 4, 1) is outside |y| <= 1
    assert info.value.field == "corridors[1]"


@pytest.mark.parametrize(
    ("second", "field", "match"),
    [
        ((np.zeros((1, 3)), np.ones(1)), "corridors[1].A[0]", "face normal is zero"),
        ((np.ones((2, 2)), np.ones(2)), "corridors[1].A", r"shape \(n_faces, 3\)"),
        ((np.eye(3), np.ones(2)), "corridors[1].b", r"one offset per face row of A, shape \(3,\)"),
        (
            (
                np.tile([[0.0, 1.0, 0.0]], (MAX_CORRIDOR_FACES + 1, 1)),
                np.full(MAX_CORRIDOR_FACES + 1, 9.0),
            ),
            "corridors[1]",
            f"at most {MAX_CORRIDOR_FACES} faces",
        ),
        ((np.zeros((0, 3)), np.zeros(0)), "corridors[1]", "needs at least one face"),
        ((SLAB_Y[0], np.array([np.nan, 1.0])), "corridors[1]", "A and b must be finite numbers"),
        ((1.0, 2.0, 3.0), "corridors[1]", r"a Corridor, a HalfSpaces or a pair \(A \(m, 3\)"),
        (("ab", "cd"), "corridors[1]", "A and b must be arrays of numbers"),
    ],
)
def test_a_bad_corridor_is_refused_naming_it_and_what_is_wrong(
    second: object, field: str, match: str
) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        validate_corridors([SLAB_X, second], LEGS)  # type: ignore[list-item]
    assert info.value.field == field


def test_corridor_and_halfspaces_objects_are_taken_as_they_are() -> None:
    """A Corridor (the planner's) or a HalfSpaces crosses the boundary unchanged, bit for bit;
    a raw pair becomes the same HalfSpaces as HalfSpaces.normalised makes of it."""
    region = HalfSpaces.normalised(*SLAB_Y)
    leg = Corridor(region, LEGS.waypoints[1], LEGS.waypoints[2], 0.5)
    first, second = validate_corridors([HalfSpaces.normalised(*SLAB_X), leg], LEGS)
    assert second is region
    raw_first, _ = validate_corridors([SLAB_X, SLAB_Y], LEGS)
    assert raw_first.A.tobytes() == first.A.tobytes()
    assert raw_first.b.tobytes() == first.b.tobytes()
    # The leg must still lie in the object given: (4, 4, 1) is outside |y| <= 1.
    with pytest.raises(ConfigError, match=r"waypoints 1 and 2"):
        validate_corridors([SLAB_X, HalfSpaces.normalised(*SLAB_X)], LEGS)


def test_the_next_corridor_takes_over_only_once_the_position_is_inside_it() -> None:
    corridors = validate_corridors([SLAB_X, SLAB_Y], LEGS)
    # Target switched to waypoint 2 (leg 1), position not yet in 3 <= x <= 5: keep leg 0.
    assert active_corridor(0, 2, np.array([2.9, 0.0, 1.0]), corridors) == 0
    assert active_corridor(0, 2, np.array([3.0, 0.0, 1.0]), corridors) == 1  # on its face
    assert active_corridor(0, 1, np.array([3.5, 0.0, 1.0]), corridors) == 0  # still leg 0
    assert active_corridor(1, 2, np.array([0.0, 0.0, 1.0]), corridors) == 1  # never back


def test_corridor_rows_keep_every_stage_inside_less_the_margin() -> None:
    (first,) = validate_corridors([SLAB_X], Mission(np.array([[0.0, 0, 1], [4, 0, 1]]), 2, 0.5))
    normals, offsets = corridor_halfspaces(first, 3, 0.1)
    assert normals.shape == (3, 2, 3) and offsets.shape == (3, 2)
    # n . y >= c with n = -A, c = -(b - margin): y <= 0.9 and -y <= 0.9.
    np.testing.assert_allclose(normals[2], [[0, -1, 0], [0, 1, 0]])
    np.testing.assert_allclose(offsets[2], [-0.9, -0.9])


# --- braking ---------------------------------------------------------------------------


def test_rays_enter_and_leave_convex_sets_where_hand_geometry_says() -> None:
    x = np.array([1.0, 0.0, 0.0])
    assert ray_entry(UNIT, np.array([-2.0, 0.5, 0.5]), x) == pytest.approx(2.0)
    assert ray_entry(UNIT, np.array([-2.0, 0.5, 0.5]), -x) == math.inf  # away from it
    assert ray_entry(UNIT, np.array([-2.0, 1.5, 0.5]), x) == math.inf  # passes beside it
    assert ray_entry(UNIT, np.array([0.5, 0.5, 0.5]), x) == 0.0  # inside
    d = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)  # towards the edge x = y = 0
    assert ray_entry(UNIT, np.array([-1.0, -1.0, 0.5]), d) == pytest.approx(math.sqrt(2.0))
    (slab,) = validate_corridors([SLAB_X], Mission(np.array([[0.0, 0, 1], [4, 0, 1]]), 2, 0.5))
    up = np.array([0.0, 1.0, 0.0])
    assert ray_exit(slab, np.array([0.0, 0.25, 0.0]), up) == pytest.approx(0.75)
    assert ray_exit(slab, np.array([0.0, 0.25, 0.0]), x) == math.inf
    assert ray_exit(slab, np.array([0.0, 2.0, 0.0]), up) == 0.0  # outside


BOX_ACCEL = AccelerationBox(np.array([-1.0, -1.0, -7.81]), np.array([1.0, 1.0, 10.0]))


def test_braking_limits_stop_before_what_lies_ahead() -> None:
    """Flying along +x at 2 m/s towards a wall 5 m ahead; the target beyond it is the last."""
    wall = Polytope.from_box([5.0, -3.0, 0.0], [6.0, 3.0, 4.0])
    mission = Mission(np.array([[0.0, 0, 1], [10.0, 0, 1]]), 3.0, 0.5)
    p, v = np.array([0.0, 0.0, 1.0]), np.array([2.0, 0.0, 0.0])
    limits = braking_limits(
        AvoidanceMode.SEPARATING, p, v, 1, mission, BOX_ACCEL, 0.5, 0.3, obstacles=[wall]
    )
    assert limits.deceleration == pytest.approx(0.5 * 1.0)  # half the -x authority
    assert (limits.waypoint_at, limits.waypoint_speed) == (10.0, 0.0)  # the last: stop there
    assert limits.stop_at == pytest.approx(5.0 - 0.3)
    assert limits.cap == pytest.approx(math.sqrt(2 * 0.5 * (5.0 - 0.3)))
    # Nothing perceived: only the waypoint limit; at rest: no cap.
    free = braking_limits(AvoidanceMode.SEPARATING, p, np.zeros(3), 1, mission, BOX_ACCEL, 0.5, 0.3)
    assert (free.stop_at, free.cap) == (math.inf, math.inf)


def test_braking_limits_reach_an_inner_waypoint_at_its_corner_speed() -> None:
    mission = Mission(np.array([[0.0, 0, 1], [10.0, 0, 1], [10.0, 10.0, 1]]), 3.0, 0.5)
    limits = braking_limits(
        AvoidanceMode.SEPARATING,
        np.array([2.0, 0, 1]),
        np.zeros(3),
        1,
        mission,
        BOX_ACCEL,
        0.6,
        0.3,
    )
    assert limits.waypoint_at == pytest.approx(8.0 - 0.5)  # at the ball's edge
    # A 90 deg turn: all of the speed along +x is lost, at 0.6 of 1 m/s^2, within 0.5 m.
    assert limits.waypoint_speed == pytest.approx(math.sqrt(2 * 0.6 * 1.0 * 0.5))


def test_corridor_braking_caps_the_speed_by_the_distance_to_the_boundary() -> None:
    (slab,) = validate_corridors([SLAB_X], Mission(np.array([[0.0, 0, 1], [4, 0, 1]]), 2, 0.5))
    mission = Mission(np.array([[0.0, 0, 1], [4.0, 0, 1]]), 2.0, 0.5)
    v = np.array([0.0, 1.0, 0.0])  # drifting towards y = 1, 1 m away
    limits = braking_limits(
        AvoidanceMode.CORRIDOR, np.zeros(3), v, 1, mission, BOX_ACCEL, 0.5, 0.2, corridor=slab
    )
    assert limits.cap == pytest.approx(math.sqrt(2 * 0.5 * (1.0 - 0.2)))
    assert limits.stop_at == math.inf  # corridors do not stop the reference line
