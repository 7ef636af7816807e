"""Polytope: construction from boxes, hulls and half-spaces, every refusal, and each query
(distance, penetration, containment, segment overlap, faces) against an independent answer:
a closed form in the box's own frame, an SLSQP projection, a hand-derived value or dense
sampling."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waypoint_mpc.errors import ConfigError, GeometryError
from waypoint_mpc.world.polytope import Polytope

CUBE = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
"""Corners of the cube [-1, 1]^3, (8, 3)."""

TETRA = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])

A1_BOX = ([6.0, 6.0, 0.0], [16.0, 16.0, 10.0])
"""The obstacle of SCENARIOS.md family A."""

ROTATION = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
HALF = np.array([1.0, 2.0, 0.5])
CENTRE = np.array([3.0, -1.0, 2.0])


def _rotated_box() -> Polytope:
    """Box of half-widths HALF, rotated by ROTATION and centred at CENTRE (not axis-aligned)."""
    return Polytope.from_vertices(CUBE * HALF @ ROTATION.T + CENTRE, name="rotated")


def _rotated_box_distance(p: np.ndarray) -> float:
    """Closed form: rotate the point into the box frame, then the box formula."""
    q = ROTATION.T @ (p - CENTRE)
    return float(np.linalg.norm(np.maximum(np.abs(q) - HALF, 0.0)))


def _active_set_distance(poly: Polytope, p: np.ndarray) -> float:
    """Exact distance by enumeration, independent of DAQP: the nearest point is the
    projection of ``p`` onto the affine hull of some face, edge or vertex, i.e. onto the
    intersection of 1 to 3 face planes; keep the feasible projections, take the closest."""
    best = math.inf
    for k in (1, 2, 3):
        for rows in itertools.combinations(range(poly.n_faces), k):
            A, b = poly.normals[list(rows)], poly.offsets[list(rows)]
            gram = A @ A.T
            if np.linalg.matrix_rank(gram) < k:
                continue
            q = p - A.T @ np.linalg.solve(gram, A @ p - b)
            if poly.contains(q, tolerance=1e-10):
                best = min(best, float(np.linalg.norm(q - p)))
    return best


def _prism() -> Polytope:
    """Right prism over the triangle (0, 0), (2, 0), (0, 1), from z = 0 to z = 3."""
    triangle = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    bottom = np.column_stack([triangle, np.zeros(3)])
    return Polytope.from_vertices(
        np.vstack([bottom, bottom + np.array([0.0, 0.0, 3.0])]), name="prism"
    )


def _has_face(poly: Polytope, normal: list[float], offset: float) -> bool:
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    scale = np.linalg.norm(normal)
    return any(
        np.allclose(row, n, atol=1e-12) and math.isclose(c, offset / scale, abs_tol=1e-12)
        for row, c in zip(poly.normals, poly.offsets, strict=True)
    )


# --- construction ----------------------------------------------------------------------


def test_from_box_gives_six_unit_faces_and_the_corners() -> None:
    box = Polytope.from_box(*A1_BOX)
    assert box.n_faces == 6
    np.testing.assert_allclose(np.linalg.norm(box.normals, axis=1), 1.0)
    np.testing.assert_array_equal(
        box.normals, [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    )
    np.testing.assert_array_equal(box.offsets, [16, -6, 16, -6, 10, 0])
    assert box.box_bounds is not None
    np.testing.assert_array_equal(box.box_bounds[0], A1_BOX[0])
    np.testing.assert_array_equal(box.box_bounds[1], A1_BOX[1])
    expected = {tuple(c) for c in itertools.product((6.0, 16.0), (6.0, 16.0), (0.0, 10.0))}
    assert {tuple(v) for v in box.vertices} == expected


def test_polytope_arrays_are_read_only() -> None:
    box = Polytope.from_box([0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="read-only"):
        box.normals[0, 0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        box.offsets[0] = 5.0


def test_cube_hull_of_corners_and_interior_points_has_six_faces() -> None:
    rng = np.random.default_rng(1)
    points = np.vstack([CUBE, rng.uniform(-0.9, 0.9, size=(20, 3))])
    cube = Polytope.from_vertices(rng.permutation(points))
    # Qhull triangulates each square: the 12 triangles must merge back into 6 faces.
    assert cube.n_faces == 6
    assert {tuple(v) for v in cube.vertices} == {tuple(c) for c in CUBE}
    for axis, sign in itertools.product(range(3), (1.0, -1.0)):
        normal = [0.0, 0.0, 0.0]
        normal[axis] = sign
        assert _has_face(cube, normal, 1.0)
    # An axis-aligned hull is recognised as a box, so distance uses the closed form.
    assert cube.box_bounds is not None
    np.testing.assert_allclose(cube.box_bounds[0], -1.0, atol=1e-12)
    np.testing.assert_allclose(cube.box_bounds[1], 1.0, atol=1e-12)


def test_tetrahedron_hull_has_the_four_hand_derived_faces() -> None:
    tet = Polytope.from_vertices(TETRA)
    assert tet.n_faces == 4
    assert tet.box_bounds is None
    assert _has_face(tet, [-1, 0, 0], 0.0)
    assert _has_face(tet, [0, -1, 0], 0.0)
    assert _has_face(tet, [0, 0, -1], 0.0)
    assert _has_face(tet, [1, 1, 1], 1.0)  # x + y + z <= 1
    assert {tuple(v) for v in np.round(tet.vertices, 12)} == {tuple(v) for v in TETRA}


def test_rotated_box_hull_has_six_faces_along_the_rotated_axes() -> None:
    box = _rotated_box()
    assert box.n_faces == 6
    assert box.box_bounds is None
    for axis, sign in itertools.product(range(3), (1.0, -1.0)):
        normal = sign * ROTATION[:, axis]
        assert _has_face(box, list(normal), float(normal @ CENTRE + HALF[axis]))
    assert len(box.vertices) == 8


def test_triangular_prism_hull_has_five_faces() -> None:
    prism = _prism()
    assert prism.n_faces == 5
    assert _has_face(prism, [0, 0, 1], 3.0)
    assert _has_face(prism, [0, 0, -1], 0.0)
    assert _has_face(prism, [-1, 0, 0], 0.0)
    assert _has_face(prism, [0, -1, 0], 0.0)
    assert _has_face(prism, [1, 2, 0], 2.0)  # x + 2y <= 2, the hypotenuse side
    assert len(prism.vertices) == 6


def test_hull_passes_through_its_points_to_machine_precision() -> None:
    rng = np.random.default_rng(8)
    points = rng.normal(size=(30, 3))
    hull = Polytope.from_vertices(points)
    sd = points @ hull.normals.T - hull.offsets
    assert sd.max() <= 1e-12  # every point inside or on the boundary
    on_faces = (np.abs(sd) <= 1e-12).sum(axis=1)
    # Each hull vertex is found again by the H-form, on at least three faces.
    for v in hull.vertices:
        i = int(np.argmin(np.linalg.norm(points - v, axis=1)))
        assert np.linalg.norm(points[i] - v) <= 1e-11
        assert on_faces[i] >= 3


def test_from_halfspaces_normalises_rows_and_keeps_the_set() -> None:
    Theta = [[2, 0, 0], [-3, 0, 0], [0, 0.5, 0], [0, -1, 0], [0, 0, 4], [0, 0, -4]]
    theta = [2, 0, 1, 0, 4, 0]  # the unit cube [0, 1]^3, rows scaled arbitrarily
    cube = Polytope.from_halfspaces(Theta, theta)
    np.testing.assert_allclose(np.linalg.norm(cube.normals, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(cube.offsets, [1, 0, 2, 0, 1, 0])
    assert cube.box_bounds is not None
    np.testing.assert_allclose(cube.box_bounds[0], [0, 0, 0])
    np.testing.assert_allclose(cube.box_bounds[1], [1, 2, 1])
    # With unit rows the face values are true distances [m].
    np.testing.assert_allclose(
        cube.face_signed_distances([3.0, 1.0, 0.5]), [2, -3, -1, -1, -0.5, -0.5]
    )


def test_from_halfspaces_accepts_a_redundant_face() -> None:
    Theta = np.vstack([np.eye(3), -np.eye(3), [[1, 1, 1]]])
    theta = [1, 1, 1, 0, 0, 0, 10]  # x + y + z <= 10 never binds on [0, 1]^3
    poly = Polytope.from_halfspaces(Theta, theta)
    assert poly.n_faces == 7
    assert {tuple(v) for v in np.round(poly.vertices, 12)} == set(
        itertools.product((0.0, 1.0), repeat=3)
    )
    assert poly.contains([0.5, 0.5, 0.5])
    assert poly.distance([3.0, 0.5, 0.5]) == pytest.approx(2.0, abs=1e-7)
    # A cutting face (x + y + z <= 2.5) does change them: the corner (1, 1, 1) becomes a
    # triangle, 7 + 3 vertices.
    cut = Polytope.from_halfspaces(Theta, [1, 1, 1, 0, 0, 0, 2.5])
    vertices = {tuple(v) for v in np.round(cut.vertices, 12)}
    assert (1.0, 1.0, 1.0) not in vertices
    assert {(1.0, 1.0, 0.5), (1.0, 0.5, 1.0), (0.5, 1.0, 1.0)} <= vertices
    assert len(vertices) == 10


def test_from_halfspaces_solves_one_linear_program_for_a_bounded_set(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import scipy.optimize

    calls = []
    real = scipy.optimize.linprog

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(scipy.optimize, "linprog", counted)
    Polytope.from_halfspaces(np.vstack([np.eye(3), -np.eye(3), [[1, 1, 1]]]), [1] * 6 + [2.5])
    assert len(calls) == 1  # the Chebyshev centre; boundedness from the normals' hull
    with pytest.raises(GeometryError, match="unbounded"):
        Polytope.from_halfspaces(np.eye(3), [1, 1, 1])
    assert len(calls) > 2  # a problem: the linear programs say which


def test_from_halfspaces_fast_path_gives_the_linear_programs_vertices() -> None:
    from waypoint_mpc.world import polytope

    rng = np.random.default_rng(11)
    for _ in range(30):
        normals = rng.normal(size=(int(rng.integers(4, 16)), 3))
        norms = np.linalg.norm(normals, axis=1)
        Theta = normals / norms[:, None]
        theta = rng.uniform(0.2, 3.0, size=Theta.shape[0]) + Theta @ rng.uniform(-5, 5, 3)
        cheb = polytope._chebyshev_centre(Theta, theta)
        try:
            reference = polytope._checked_vertices_of(Theta, theta, "p", cheb)
        except GeometryError as exc:  # unbounded: both say so, the same way
            with pytest.raises(GeometryError) as info:
                polytope._vertices_of(Theta, theta, "p")
            assert str(info.value) == str(exc)
            continue
        np.testing.assert_array_equal(polytope._vertices_of(Theta, theta, "p"), reference)


# --- refusals --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lower", "upper", "match"),
    [
        ([0, 0, math.nan], [1, 1, 1], "finite"),
        ([0, 0, 0], [1, math.inf, 1], "finite"),
        ([0, 0], [1, 1, 1], "3-vectors"),
        ([0, 0, 0], [[1, 1, 1]], "3-vectors"),
        ([0, 0, 0], [1, 0, 1], "interior .*not on y|not on y"),
        ([0, 0, 0], [1, 1, -1], "not on z"),
    ],
)
def test_from_box_refuses_bad_corners(lower: list[float], upper: list[float], match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        Polytope.from_box(lower, upper)


def test_geometry_error_is_a_config_error_and_a_value_error() -> None:
    with pytest.raises(ConfigError) as info:
        Polytope.from_box([0, 0, 0], [1, 0, 1], name="tower")
    assert isinstance(info.value, ValueError)
    assert info.value.field == "tower.max"


@pytest.mark.parametrize(
    ("Theta", "theta", "match"),
    [
        (np.eye(3)[:, :2], [1, 1, 1], r"shape \(n_faces, 3\)"),
        ([1.0, 0.0, 0.0], [1.0], r"shape \(n_faces, 3\)"),
        (np.vstack([np.eye(3), -np.eye(3)]), [1, 1, 1, 1, 1], "one offset per face"),
        (np.vstack([np.eye(3), -np.eye(3)]), [[1, 1, 1, 1, 1, 1]], "one offset per face"),
        (np.vstack([np.eye(3), [[-1, 0, math.nan]], -np.eye(3)[1:]]), np.ones(6), "finite"),
        (np.vstack([np.eye(3), -np.eye(3)]), [1, 1, math.inf, 1, 1, 1], "finite"),
    ],
)
def test_from_halfspaces_refuses_malformed_arrays(Theta: object, theta: object, match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        Polytope.from_halfspaces(Theta, theta)  # type: ignore[arg-type]


def test_from_halfspaces_refuses_a_zero_normal_and_names_its_row() -> None:
    Theta = np.vstack([np.eye(3), -np.eye(3), np.zeros((1, 3))])
    with pytest.raises(GeometryError, match="face normal is zero") as info:
        Polytope.from_halfspaces(Theta, np.ones(7), name="wall")
    assert info.value.field == "wall.Theta[6]"


def test_from_halfspaces_refuses_contradictory_halfspaces_as_empty() -> None:
    # x <= 1 and x >= 2.
    with pytest.raises(GeometryError, match="no common point: empty"):
        Polytope.from_halfspaces(np.vstack([np.eye(3), -np.eye(3)]), [1, 1, 1, -2, 1, 1])


def test_from_halfspaces_refuses_a_flat_set() -> None:
    # 1 <= x <= 1: a square, no volume.
    with pytest.raises(GeometryError, match="flat"):
        Polytope.from_halfspaces(np.vstack([np.eye(3), -np.eye(3)]), [1, 1, 1, -1, 1, 1])


@pytest.mark.parametrize(
    ("Theta", "theta", "direction"),
    [
        (np.eye(3), [1, 1, 1], r"-[xyz]"),  # an orthant corner: three faces only
        (np.vstack([np.eye(3)[:2], -np.eye(3)]), [1, 1, 0, 0, 0], r"\+z"),  # z >= 0 slab
        (np.vstack([np.eye(3), -np.eye(3)[1:]]), [1, 1, 1, 1, 1], r"-x"),  # x <= 1 slab
    ],
)
def test_from_halfspaces_refuses_an_unbounded_set_and_says_where(
    Theta: np.ndarray, theta: list[float], direction: str
) -> None:
    with pytest.raises(GeometryError, match=rf"unbounded \(towards {direction}\)"):
        Polytope.from_halfspaces(Theta, theta)


def test_from_vertices_refuses_coplanar_points_as_flat() -> None:
    square = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 0]]
    with pytest.raises(GeometryError, match="coplanar"):
        Polytope.from_vertices(square)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (TETRA[:3], "at least 4 points"),
        (TETRA[:, :2], "at least 4 points"),
        (np.vstack([TETRA[:3], [[0, 0, math.nan]]]), "finite"),
    ],
)
def test_from_vertices_refuses_too_few_or_non_finite_points(points: np.ndarray, match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        Polytope.from_vertices(points)


# --- distance --------------------------------------------------------------------------


def test_distance_is_zero_inside_and_on_the_boundary() -> None:
    for poly in (Polytope.from_box(*A1_BOX), _rotated_box(), Polytope.from_vertices(TETRA)):
        centre = poly.vertices.mean(axis=0)
        assert poly.distance(centre) == 0.0
        for v in poly.vertices:
            assert poly.distance(v) == pytest.approx(0.0, abs=1e-12)


def test_box_distance_matches_hand_values() -> None:
    box = Polytope.from_box(*A1_BOX)
    assert box.distance([17.0, 10.0, 5.0]) == 1.0  # beside the +x face
    assert box.distance([3.0, 2.0, 5.0]) == 5.0  # off the (6, 6) edge: hypot(3, 4)
    assert box.distance([18.0, 18.0, 12.0]) == pytest.approx(math.sqrt(12.0), rel=1e-15)
    assert box.distance([10.0, 10.0, -0.5]) == 0.5


def test_rotated_box_distance_matches_the_closed_form_in_the_box_frame() -> None:
    box = _rotated_box()
    rng = np.random.default_rng(2)
    points = CENTRE + rng.normal(scale=3.0, size=(200, 3))
    for p in points:
        assert box.distance(p) == pytest.approx(_rotated_box_distance(p), abs=1e-6)
    assert sum(_rotated_box_distance(p) > 0.0 for p in points) > 150  # mostly outside


def test_tetrahedron_and_prism_distances_match_active_set_enumeration() -> None:
    rng = np.random.default_rng(3)
    for poly in (Polytope.from_vertices(TETRA), _prism()):
        centre = poly.vertices.mean(axis=0)
        points = centre + rng.normal(scale=2.0, size=(60, 3))
        for p in points:
            if poly.contains(p):
                continue
            assert poly.distance(p) == pytest.approx(_active_set_distance(poly, p), abs=1e-6)


def test_tetrahedron_distance_to_vertex_edge_and_face_regions_by_hand() -> None:
    tet = Polytope.from_vertices(TETRA)
    assert tet.distance([-1.0, -2.0, -2.0]) == pytest.approx(3.0, abs=1e-9)  # vertex 0
    assert tet.distance([0.5, -1.0, -1.0]) == pytest.approx(math.sqrt(2), abs=1e-9)  # edge x
    assert tet.distance([1.0, 1.0, 1.0]) == pytest.approx(2 / math.sqrt(3), abs=1e-9)  # face
    assert tet.distance([3.0, 0.0, 0.0]) == pytest.approx(2.0, abs=1e-9)  # vertex (1, 0, 0)


def test_closest_point_lies_in_the_polytope_at_the_reported_distance() -> None:
    box = _rotated_box()
    rng = np.random.default_rng(4)
    for p in CENTRE + rng.normal(scale=3.0, size=(30, 3)):
        q = box.closest_point(p)
        assert box.contains(q, tolerance=1e-6)
        assert np.linalg.norm(q - p) == pytest.approx(_rotated_box_distance(p), abs=1e-6)


def test_distances_agree_with_distance_point_by_point() -> None:
    rng = np.random.default_rng(5)
    for poly in (Polytope.from_box(*A1_BOX), _rotated_box(), Polytope.from_vertices(TETRA)):
        centre = poly.vertices.mean(axis=0)
        points = centre + rng.normal(scale=4.0, size=(40, 3))
        points[:3] = centre  # some inside
        expected = [poly.distance(p) for p in points]
        np.testing.assert_allclose(poly.distances(points), expected, rtol=0, atol=1e-12)


def test_min_distance_returns_the_smallest_distance_and_its_index() -> None:
    rng = np.random.default_rng(6)
    for poly in (Polytope.from_box(*A1_BOX), _rotated_box(), Polytope.from_vertices(TETRA)):
        centre = poly.vertices.mean(axis=0)
        points = centre + rng.normal(scale=6.0, size=(50, 3))
        # keep every point outside so the minimum is unique and positive
        points = points[[poly.distance(p) > 0.1 for p in points]]
        d = [poly.distance(p) for p in points]
        best, index = poly.min_distance(points)
        assert best == pytest.approx(min(d), abs=1e-12)
        assert index == int(np.argmin(d))


def test_min_distance_is_zero_when_a_point_is_inside() -> None:
    tet = Polytope.from_vertices(TETRA)
    points = np.array([[5.0, 5.0, 5.0], [0.1, 0.1, 0.1], [-3.0, 0.0, 0.0]])
    assert tet.min_distance(points) == (0.0, 1)


# --- containment, penetration, face distances ------------------------------------------


def test_contains_includes_the_boundary_and_honours_the_tolerance() -> None:
    box = Polytope.from_box(*A1_BOX)
    assert box.contains([10.0, 10.0, 5.0])
    assert box.contains([16.0, 10.0, 5.0])  # on the +x face
    assert not box.contains([16.001, 10.0, 5.0])
    assert box.contains([16.001, 10.0, 5.0], tolerance=0.01)
    tet = Polytope.from_vertices(TETRA)
    assert tet.contains([0.2, 0.2, 0.2])
    assert not tet.contains([0.4, 0.4, 0.4])  # x + y + z = 1.2 > 1


def test_penetration_of_a_box_is_the_distance_to_the_nearest_face() -> None:
    box = Polytope.from_box(*A1_BOX)
    assert box.penetration([7.0, 10.0, 5.0]) == 1.0  # 1 m inside the -x face
    assert box.penetration([10.0, 12.0, 9.5]) == 0.5  # top face nearest
    assert box.penetration([11.0, 11.0, 5.0]) == 5.0  # the centre: 5 m from four faces
    assert box.penetration([20.0, 10.0, 5.0]) == 0.0  # outside
    np.testing.assert_allclose(
        box.penetrations([[7.0, 10.0, 5.0], [10.0, 12.0, 9.5], [20.0, 10.0, 5.0]]), [1.0, 0.5, 0.0]
    )


def test_penetration_of_a_tetrahedron_is_the_distance_to_its_nearest_face() -> None:
    tet = Polytope.from_vertices(TETRA)
    # The insphere centre of the unit corner tetrahedron is (r, r, r), r = 1 / (3 + sqrt 3).
    r = 1.0 / (3.0 + math.sqrt(3.0))
    assert tet.penetration([r, r, r]) == pytest.approx(r, abs=1e-12)
    assert tet.penetration([0.1, 0.2, 0.3]) == pytest.approx(0.1, abs=1e-12)


def test_face_signed_distances_match_hand_values() -> None:
    box = Polytope.from_box(*A1_BOX)
    np.testing.assert_array_equal(
        box.face_signed_distances([8.0, 5.0, 5.0]), [-8.0, -2.0, -11.0, 1.0, -5.0, -5.0]
    )
    tet = Polytope.from_halfspaces(np.vstack([-np.eye(3), [[1, 1, 1]]]), [0, 0, 0, 1])
    np.testing.assert_allclose(
        tet.face_signed_distances([1.0, 1.0, 1.0]), [-1, -1, -1, 2 / math.sqrt(3)], atol=1e-15
    )


# --- segment overlap -------------------------------------------------------------------


def test_segment_overlap_hand_cases_on_a_box() -> None:
    box = Polytope.from_box(*A1_BOX)
    starts = np.array(
        [
            [8.0, 8.0, 2.0],  # fully inside
            [11.0, 11.0, 5.0],  # from the centre out through +x: half inside
            [0.0, 0.0, 20.0],  # passes above
            [0.0, 20.0, 5.0],  # parallel to the +y face, outside it
            [0.0, 11.0, 5.0],  # through the whole box: 10 of 20 m inside
            [16.0, 8.0, 5.0],  # along the +x face, on it
        ]
    )
    ends = np.array(
        [
            [14.0, 14.0, 8.0],
            [21.0, 11.0, 5.0],
            [20.0, 20.0, 20.0],
            [20.0, 20.0, 5.0],
            [20.0, 11.0, 5.0],
            [16.0, 14.0, 5.0],
        ]
    )
    np.testing.assert_allclose(box.segment_overlap(starts, ends), [1.0, 0.5, 0.0, 0.0, 0.5, 1.0])


def test_segment_overlap_of_a_point_segment_is_one_inside_and_zero_outside() -> None:
    box = Polytope.from_box(*A1_BOX)
    p = np.array([[10.0, 10.0, 5.0], [20.0, 10.0, 5.0]])
    np.testing.assert_array_equal(box.segment_overlap(p, p), [1.0, 0.0])


def test_segment_overlap_matches_dense_sampling_on_non_box_polytopes() -> None:
    rng = np.random.default_rng(7)
    n_samples = 20_001
    t = np.linspace(0.0, 1.0, n_samples)
    for poly in (_rotated_box(), Polytope.from_vertices(TETRA)):
        centre = poly.vertices.mean(axis=0)
        starts = centre + rng.normal(scale=2.0, size=(40, 3))
        ends = centre + rng.normal(scale=2.0, size=(40, 3))
        overlap = poly.segment_overlap(starts, ends)
        for s, e, got in zip(starts, ends, overlap, strict=True):
            samples = s + t[:, None] * (e - s)
            inside = np.max(samples @ poly.normals.T - poly.offsets, axis=1) <= 0.0
            assert got == pytest.approx(inside.mean(), abs=2.0 / n_samples)
        assert np.any(overlap > 0.0) and np.any(overlap == 0.0)


# --- faces -----------------------------------------------------------------------------


def _polygon_area(vertices: np.ndarray) -> float:
    """Area of a planar polygon given in order around it (3-D shoelace)."""
    total = np.zeros(3)
    for a, b in zip(vertices, np.roll(vertices, -1, axis=0), strict=True):
        total += np.cross(a, b)
    return 0.5 * float(np.linalg.norm(total))


def test_cube_faces_are_six_ordered_squares_on_their_planes() -> None:
    cube = Polytope.from_vertices(2.0 * CUBE)
    faces = cube.faces()
    assert len(faces) == 6
    for face, n, c in zip(faces, cube.normals, cube.offsets, strict=True):
        assert face.shape == (4, 3)
        np.testing.assert_allclose(face @ n, c, atol=1e-9)
        # In order around the face, the square of side 4 has area 16 (a crossed order has 0).
        assert _polygon_area(face) == pytest.approx(16.0, rel=1e-12)


def test_faces_of_hulls_lie_on_their_planes_and_cover_the_surface() -> None:
    prism = _prism()
    # Surface areas by hand: prism 2 * 1 + 3 * (2 + 1 + sqrt 5); tetrahedron 3/2 + sqrt(3)/2;
    # rotated box 8 (hx hy + hy hz + hz hx).
    hx, hy, hz = HALF
    cases = [
        (prism, 5, 2.0 + 3.0 * (3.0 + math.sqrt(5.0))),
        (Polytope.from_vertices(TETRA), 4, 1.5 + math.sqrt(3.0) / 2.0),
        (_rotated_box(), 6, 8.0 * (hx * hy + hy * hz + hz * hx)),
    ]
    for poly, n_faces, area in cases:
        faces = poly.faces()
        assert len(faces) == n_faces
        for face, n, c in zip(faces, poly.normals, poly.offsets, strict=True):
            np.testing.assert_allclose(face @ n, c, atol=1e-9)
        assert sum(_polygon_area(f) for f in faces) == pytest.approx(area, rel=1e-12)


# --- thin wedges ---------------------------------------------------------------------------


def _wedge_footprint(width: float, shift: float, turn: float) -> np.ndarray:
    """The corners (5, 3), (12, 3 + width), (19, 3), turned by ``turn`` [rad] about the
    origin and moved by ``shift`` [m] along x and y: a triangle ``width`` [m] thin."""
    corners = np.array([[5.0, 3.0], [12.0, 3.0 + width], [19.0, 3.0]])
    c, s = math.cos(turn), math.sin(turn)
    return corners @ np.array([[c, s], [-s, c]]) + shift


def _wedge(footprint: np.ndarray, name: str = "wedge") -> Polytope:
    """The prism over ``footprint`` from z = 0 to z = 10."""
    return Polytope.from_vertices(
        np.vstack([np.column_stack([footprint, np.full(3, z)]) for z in (0.0, 10.0)]), name=name
    )


def _exact_vertices(poly: Polytope) -> list[np.ndarray]:
    """The H-form's own vertices in exact rational arithmetic: every point where three face
    planes meet that all faces hold (independent of Qhull and of rounding)."""
    from fractions import Fraction

    A = [[Fraction(float(v)) for v in row] for row in poly.normals]
    b = [Fraction(float(v)) for v in poly.offsets]

    def det(m: list[list[Fraction]]) -> Fraction:
        return (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )

    out = []
    for rows in itertools.combinations(range(poly.n_faces), 3):
        m = [A[r] for r in rows]
        d = det(m)
        if d == 0:
            continue
        x = [
            det([[b[r] if col == c else m[k][col] for col in range(3)] for k, r in enumerate(rows)])
            / d
            for c in range(3)
        ]
        if all(
            sum(a * v for a, v in zip(row, x, strict=True)) <= off
            for row, off in zip(A, b, strict=True)
        ):
            out.append(np.array([float(v) for v in x]))
    return out


@pytest.mark.parametrize("width", [1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
@pytest.mark.parametrize(("shift", "turn"), [(0.0, 0.0), (0.0, 0.7), (1000.0, 2.1)])
def test_a_thin_wedge_is_its_corners_hull_or_refused_by_its_width(
    width: float, shift: float, turn: float
) -> None:
    from shapely.geometry import Point, Polygon

    from waypoint_mpc.world.polytope import HULL_MIN_WIDTH_FACTOR, HULL_TOLERANCE

    footprint = _wedge_footprint(width, shift, turn)
    size = 1.0 + float(np.abs(footprint).max())
    try:
        poly = _wedge(footprint, name="sliver")
    except GeometryError as exc:
        # Refused only where its faces cannot hold it: thinner than the stated minimum.
        assert "obstacle 'sliver' is thinner than the minimum width" in str(exc)
        assert width < 2.0 * HULL_MIN_WIDTH_FACTOR * size * 14.0
        return
    assert shift > 0.0 or width >= 1e-7  # near the origin every width here is accepted
    triangle = Polygon(footprint)
    # The H-form holds every corner, and its own vertices (exactly) lie on the corners' hull.
    corners = np.vstack([np.column_stack([footprint, np.full(3, z)]) for z in (0.0, 10.0)])
    assert np.all(corners @ poly.normals.T - poly.offsets <= 1e-9 * size)
    vertices = _exact_vertices(poly)
    assert len(vertices) >= 6
    for v in vertices:
        assert -1e-9 <= v[2] <= 10.0 + 1e-9
        assert triangle.distance(Point(v[:2])) <= HULL_TOLERANCE
    # The distance from points around it, beyond its tips and its long side, is the
    # triangle's (shapely), to the tolerance: no division by zero, no body past its tips.
    centre = footprint.mean(axis=0)
    for angle in np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False):
        for reach in (0.5, 20.0):
            p2 = centre + (7.0 + reach) * np.array([math.cos(angle), math.sin(angle)])
            expected = triangle.distance(Point(p2))
            got = poly.distance(np.array([p2[0], p2[1], 5.0]))
            assert got == pytest.approx(expected, abs=10 * HULL_TOLERANCE)
    # A segment beyond a tip misses it; one across the long side goes through it.
    tip = footprint[2] + (footprint[2] - footprint[0]) / 14.0  # 1 m past the tip
    normal = np.array([footprint[0][1] - footprint[2][1], footprint[2][0] - footprint[0][0]])
    normal /= np.linalg.norm(normal)
    starts = np.array([[*(tip - 5.0 * normal), 5.0], [*(centre - 5.0 * normal), 5.0]])
    ends = np.array([[*(tip + 5.0 * normal), 5.0], [*(centre + 5.0 * normal), 5.0]])
    overlap = poly.segment_overlap(starts, ends)
    assert overlap[0] == 0.0
    assert 0.0 < overlap[1] < 1e-3


def test_a_wedge_too_thin_for_its_faces_is_refused_naming_it() -> None:
    # 1e-10 m off the line: its two short sides round alike at 9 decimals; merged, the
    # face kept for both ran without end past the tips (distance 0 at 41 m past a tip).
    footprint = _wedge_footprint(1e-10, 0.0, 0.0)
    with pytest.raises(GeometryError, match=r"obstacle 'sliver' is thinner than the minimum"):
        _wedge(footprint, name="sliver")


def test_the_projection_is_exact_at_a_thin_wedges_tip() -> None:
    # Two faces meeting at 1.4e-7 rad: the normal equations' 1 - g^2 loses every digit;
    # the distance from 41 m past the tip along the long side is 41 m (hand value).
    poly = _wedge(_wedge_footprint(1e-6, 0.0, 0.0))
    assert poly.distance([60.0, 3.0, 5.0]) == pytest.approx(41.0, abs=1e-7)
    assert poly.distance([40.0, -20.0, 5.0]) == pytest.approx(math.hypot(21.0, 23.0), abs=1e-7)
    assert np.allclose(poly.closest_point([60.0, 3.0, 5.0]), [19.0, 3.0, 5.0], atol=1e-7)
