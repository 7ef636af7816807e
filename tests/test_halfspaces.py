"""HalfSpaces: the one H-form type. Checked against sets whose answers are worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError, GeometryError
from waypoint_mpc.world import HalfSpaces
from waypoint_mpc.world.halfspaces import UNIT_TOLERANCE
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope

EYE = np.eye(3)
CUBE = HalfSpaces(np.vstack([EYE, -EYE]), np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0]))
"""The box [0, 1] x [0, 2] x [0, 3]: rows +x, +y, +z, -x, -y, -z."""


def test_signed_distances_and_slack_are_the_face_distances_worked_by_hand() -> None:
    # (0.25, 0.5, 2.0): 0.75 below x = 1, 1.5 below y = 2, 1 below z = 3, and 0.25, 0.5, 2
    # above the three lower faces.
    np.testing.assert_allclose(
        CUBE.signed_distances([0.25, 0.5, 2.0]), [-0.75, -1.5, -1.0, -0.25, -0.5, -2.0]
    )
    # The slack is the nearest face's distance: 0.25 (x = 0) inside; -1 for (2, 1, 1),
    # one metre beyond x = 1; 0 on a face.
    np.testing.assert_allclose(
        CUBE.slack([[0.25, 0.5, 2.0], [2.0, 1.0, 1.0], [1.0, 1.0, 1.0]]), [0.25, -1.0, 0.0]
    )
    assert CUBE.slack([0.5, 1.0, 1.5]).shape == (1,)  # one point is a batch of one


def test_contains_includes_the_boundary_and_honours_the_tolerance() -> None:
    assert CUBE.contains([0.5, 1.0, 1.5])
    assert CUBE.contains([1.0, 2.0, 3.0])  # a vertex
    assert not CUBE.contains([1.0 + 1e-6, 1.0, 1.0])
    assert CUBE.contains([1.0 + 1e-6, 1.0, 1.0], tolerance=1e-6)
    np.testing.assert_array_equal(
        CUBE.contains_points([[0.5, 1.0, 1.5], [-0.1, 1.0, 1.0], [-0.1, 1.0, 1.0]], 0.0),
        [True, False, False],
    )
    np.testing.assert_array_equal(
        CUBE.contains_points([[-0.1, 1.0, 1.0]], tolerance=0.1 + 1e-12), [True]
    )


def test_an_oblique_face_is_a_euclidean_distance() -> None:
    # x + y <= 1 scaled to a unit row: the origin is 1/sqrt(2) from the plane.
    half = HalfSpaces.normalised([[1.0, 1.0, 0.0]], [1.0])
    np.testing.assert_allclose(half.A, [[1 / math.sqrt(2), 1 / math.sqrt(2), 0.0]])
    assert half.signed_distances([0.0, 0.0, 0.0])[0] == pytest.approx(-1 / math.sqrt(2))
    assert half.signed_distances([1.0, 1.0, 5.0])[0] == pytest.approx(1 / math.sqrt(2))


def test_normalised_scales_each_row_and_its_offset_together() -> None:
    scaled = HalfSpaces.normalised([[2.0, 0.0, 0.0], [0.0, -4.0, 0.0]], [6.0, 2.0])
    np.testing.assert_array_equal(scaled.A, [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    np.testing.assert_array_equal(scaled.b, [3.0, 0.5])  # x <= 3, y >= -0.5: the same set


def test_grown_moves_every_face_and_intersection_stacks_the_rows() -> None:
    grown = CUBE.grown(0.5)
    np.testing.assert_array_equal(grown.b, [1.5, 2.5, 3.5, 0.5, 0.5, 0.5])
    assert grown.A is CUBE.A  # the same normals, not a copy
    slab = HalfSpaces(np.array([[0.0, 0.0, 1.0]]), np.array([1.0]))
    both = CUBE.intersection(slab)
    assert both.n_faces == 7
    assert both.contains([0.5, 0.5, 0.5]) and not both.contains([0.5, 0.5, 2.0])


def test_vertices_of_a_box_are_its_eight_corners() -> None:
    vertices = CUBE.vertices()
    assert vertices is not None
    expected = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 2.0) for z in (0.0, 3.0)])
    np.testing.assert_allclose(vertices, expected, atol=1e-12)
    flat = HalfSpaces(np.vstack([EYE, -EYE]), np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    assert flat.vertices() is None  # z in [0, 0]: no interior


def test_the_arrays_are_read_only_and_never_the_callers() -> None:
    A = np.vstack([EYE, -EYE])
    b = np.ones(6)
    faces = HalfSpaces(A, b)
    assert not faces.A.flags.writeable and not faces.b.flags.writeable
    A[0, 0] = 5.0  # the caller's array may change; the set does not
    assert faces.A[0, 0] == 1.0
    assert A.flags.writeable  # and the caller's array was not frozen under them
    with pytest.raises(ValueError, match="read-only"):
        faces.b[0] = 2.0


@pytest.mark.parametrize(
    ("A", "b", "field", "match"),
    [
        (np.eye(3)[:, :2], np.ones(3), "halfspaces.A", r"shape \(n_faces, 3\): one normal per"),
        ([1.0, 0.0, 0.0], [1.0], "halfspaces.A", r"shape \(n_faces, 3\)"),
        (np.eye(3), np.ones(2), "halfspaces.b", r"one offset per face row of A, shape \(3,\)"),
        (np.eye(3), [[1.0, 1.0, 1.0]], "halfspaces.b", "one offset per face row"),
        (np.eye(3), [1.0, math.nan, 1.0], "halfspaces", "A and b must be finite numbers"),
        ([[math.inf, 0, 0]], [1.0], "halfspaces", "must be finite"),
        (np.vstack([EYE, np.zeros((1, 3))]), np.ones(4), "halfspaces.A[3]", "normal is zero"),
        ([[1.0, "x", 0.0]], [1.0], "halfspaces", "must be arrays of numbers"),
    ],
)
def test_malformed_arrays_are_refused_naming_the_part(
    A: object, b: object, field: str, match: str
) -> None:
    for build in (HalfSpaces, HalfSpaces.normalised):
        with pytest.raises(GeometryError, match=match) as info:
            build(A, b)  # type: ignore[operator]
        assert info.value.field == field
        assert isinstance(info.value, ConfigError) and isinstance(info.value, ValueError)


def test_a_row_that_is_not_a_unit_normal_is_refused_with_the_fix() -> None:
    with pytest.raises(GeometryError, match=r"HalfSpaces.normalised\(A, b\)") as info:
        HalfSpaces([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]], [1.0, 1.0])
    assert info.value.field == "halfspaces.A[1]"
    assert "its length is 2.0" in str(info.value)
    # Rounding-level deviations are unit normals: kept bit for bit.
    row = np.array([[1.0 + 0.5 * UNIT_TOLERANCE, 0.0, 0.0]])
    assert HalfSpaces(row, [1.0]).A.tobytes() == row.tobytes()


def test_messages_name_the_set_and_its_arrays_as_the_caller_calls_them() -> None:
    with pytest.raises(GeometryError, match="face normal is zero") as info:
        HalfSpaces.normalised(
            np.zeros((1, 3)), [1.0], name="obstacles.2", labels=("Theta", "theta")
        )
    assert info.value.field == "obstacles.2.Theta[0]"


def test_no_rows_is_the_whole_space() -> None:
    everything = HalfSpaces(np.zeros((0, 3)), np.zeros(0))
    assert everything.n_faces == 0
    assert everything.contains_points([[1e6, -1e6, 0.0]]).tolist() == [True]


def test_polytopes_and_obstacle_sets_hand_out_their_faces_as_halfspaces() -> None:
    box = Polytope.from_box([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    assert isinstance(box.halfspaces, HalfSpaces)
    assert box.normals is box.halfspaces.A and box.offsets is box.halfspaces.b  # aliases
    again = Polytope.from_halfspaces(CUBE, name="cube")
    np.testing.assert_array_equal(again.vertices, box.vertices)
    assert again.halfspaces is CUBE  # unit rows already: kept as given
    stacked = ObstacleSet.from_polytopes([box, again])
    faces = stacked.halfspaces(1)
    assert faces.A.tobytes() == CUBE.A.tobytes() and faces.b.tobytes() == CUBE.b.tobytes()
    boxes = ObstacleSet.from_boxes([[0.0, 0.0, 0.0]], [[1.0, 2.0, 3.0]])
    assert boxes[0].halfspaces.b.base is not None  # a view of the stack, not a copy
    np.testing.assert_array_equal(boxes[0].halfspaces.b, box.offsets)


def test_from_halfspaces_takes_a_set_or_two_arrays_never_both() -> None:
    with pytest.raises(GeometryError, match="pass it alone") as info:
        Polytope.from_halfspaces(CUBE, CUBE.b, name="cube")
    assert info.value.field == "cube.theta"
    with pytest.raises(GeometryError, match="give the offsets with the normals"):
        Polytope.from_halfspaces(CUBE.A, name="cube")
    with pytest.raises(GeometryError, match="must be a HalfSpaces"):
        Polytope(CUBE.A, CUBE.b, None, "old order")  # type: ignore[arg-type]
