"""Stacked obstacles, their grid and the compiled distances, against independent answers:
one polytope at a time, a brute-force scan of every bounding box, and DAQP's projection."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world import polytope_kernels
from waypoint_mpc.world.city_worlds import city_world
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.spatial_index import MAX_ENTRIES_PER_OBSTACLE, ObstacleGrid


def _random_boxes(rng: np.random.Generator, n: int, span: float = 100.0) -> tuple:
    lower = rng.uniform(0.0, span, size=(n, 3))
    sizes = rng.lognormal(mean=0.0, sigma=1.2, size=(n, 3))  # very uneven sizes
    return lower, lower + sizes


def _qp_projection(polytope: Polytope, point: np.ndarray) -> np.ndarray:
    x, _, exitflag, _ = daqp.solve(
        np.eye(3), -point, np.array(polytope.normals), np.array(polytope.offsets), primal_tol=1e-12
    )
    assert exitflag == 1
    return np.asarray(x)


def test_boxes_stack_exactly_as_one_polytope_at_a_time() -> None:
    rng = np.random.default_rng(3)
    lower, upper = _random_boxes(rng, 50)
    stacked = ObstacleSet.from_boxes(lower, upper)
    assert len(stacked) == 50
    for k in range(50):
        one = Polytope.from_box(lower[k], upper[k], name=f"box.{k}")
        got = stacked[k]
        assert got.name == one.name
        np.testing.assert_array_equal(got.normals, one.normals)
        np.testing.assert_array_equal(got.offsets, one.offsets)
        np.testing.assert_array_equal(got.vertices, one.vertices)
        assert got.box_bounds is not None and one.box_bounds is not None
        np.testing.assert_array_equal(got.box_bounds[0], one.box_bounds[0])
        assert stacked[k] is got  # made once
    assert [p.name for p in stacked][-1] == "box.49"
    assert stacked[-1] is stacked[49]
    with pytest.raises(IndexError, match="out of range"):
        stacked[50]


def test_a_bad_box_among_many_is_refused_with_its_name_and_own_message() -> None:
    lower = np.zeros((5, 3))
    upper = np.ones((5, 3))
    upper[3, 2] = -1.0
    with pytest.raises(GeometryError, match=r"tower\.3\.max.*must exceed min") as info:
        ObstacleSet.from_boxes(lower, upper, name_prefix="tower")
    assert "on z" in str(info.value) or "(not on z)" in str(info.value)
    upper[3, 2] = 1.0
    lower[1, 0] = np.nan
    with pytest.raises(GeometryError, match=r"tower\.1.*finite"):
        ObstacleSet.from_boxes(lower, upper, name_prefix="tower")
    lower[1, 0] = 0.0
    upper[2] = lower[2] + 1e-10  # thinner than a box may be
    with pytest.raises(GeometryError, match="no interior"):
        ObstacleSet.from_boxes(lower, upper)


def test_mixed_sets_keep_order_and_the_polytopes_given() -> None:
    hull = Polytope.from_vertices(np.random.default_rng(0).normal(size=(10, 3)), name="rock")
    boxes = ObstacleSet.from_boxes([[5.0, 5, 5]], [[6.0, 6, 6]], names=["shed"])
    both = ObstacleSet.concatenate([boxes, as_obstacle_set([hull]), boxes])
    assert [p.name for p in both] == ["shed", "rock", "shed"]
    assert both[1] is hull
    assert both.is_box.tolist() == [True, False, True]
    np.testing.assert_array_equal(
        both.normals[both.face_starts[1] : both.face_starts[2]], hull.normals
    )
    np.testing.assert_array_equal(both.lower[1], hull.vertices.min(axis=0))
    assert hull.contains(both.centres[1])
    assert as_obstacle_set(both) is both
    empty = ObstacleSet.empty()
    assert len(empty) == 0 and empty.near_box(np.zeros(3), np.ones(3)).size == 0


def _brute_force(grid: ObstacleGrid, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    meets = np.all(grid.lower <= hi, axis=1) & np.all(grid.upper >= lo, axis=1)
    return np.flatnonzero(meets)


@pytest.mark.parametrize("n", [1, 7, 300, 3000])
def test_grid_queries_equal_a_scan_of_every_box(n: int) -> None:
    rng = np.random.default_rng(n)
    lower, upper = _random_boxes(rng, n)
    upper[0] = lower[0] + [90.0, 80.0, 5.0]  # one obstacle spanning most of the grid
    grid = ObstacleSet.from_boxes(lower, upper).grid
    assert len(grid.items) <= MAX_ENTRIES_PER_OBSTACLE * n + grid.n_cells
    for _ in range(200):
        centre = rng.uniform(-20.0, 120.0, size=3)
        half = rng.lognormal(0.0, 1.5, size=3)
        lo, hi = centre - half, centre + half
        np.testing.assert_array_equal(grid.near_box(lo, hi), _brute_force(grid, lo, hi))
    everything = grid.near_box(np.full(3, -np.inf), np.full(3, np.inf))
    np.testing.assert_array_equal(everything, np.arange(n))
    assert grid.near_box(np.full(3, np.nan), np.full(3, np.nan)).size == 0


def test_many_queries_at_once_give_every_pair() -> None:
    rng = np.random.default_rng(11)
    grid = ObstacleSet.from_boxes(*_random_boxes(rng, 500)).grid
    centres = rng.uniform(0.0, 100.0, size=(64, 3))
    lo, hi = centres - 3.0, centres + 3.0
    queries, obstacles = grid.near_boxes(lo, hi)
    expected = [(q, k) for q in range(64) for k in _brute_force(grid, lo[q], hi[q])]
    assert list(zip(queries.tolist(), obstacles.tolist(), strict=True)) == expected


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1e3, 1e3),
            st.floats(-1e3, 1e3),
            st.floats(-50, 50),
            st.floats(1e-3, 300),
            st.floats(1e-3, 300),
            st.floats(1e-3, 60),
        ),
        min_size=1,
        max_size=40,
    ),
    st.tuples(st.floats(-1.2e3, 1.2e3), st.floats(-1.2e3, 1.2e3), st.floats(-60, 60)),
    st.floats(0.0, 400.0),
)
def test_grid_never_misses_a_box_the_query_touches(
    boxes: list[tuple[float, ...]], centre: tuple[float, float, float], radius: float
) -> None:
    data = np.array(boxes)
    stacked = ObstacleSet.from_boxes(data[:, :3], data[:, :3] + data[:, 3:])
    c = np.array(centre)
    got = set(stacked.near_box(c - radius, c + radius).tolist())
    for k, p in enumerate(stacked):
        if p.distance(c) <= radius:  # within the ball: its box meets the query box
            assert k in got


@pytest.mark.slow
def test_compiled_distances_match_daqp_and_the_box_closed_form() -> None:
    rng = np.random.default_rng(5)
    for trial in range(30):
        points = rng.normal(size=(rng.integers(5, 14), 3)) * rng.uniform(0.5, 4.0, size=3)
        hull = Polytope.from_vertices(points, name=f"hull-{trial}")
        for q in rng.normal(scale=6.0, size=(20, 3)):
            expected = q if hull.contains(q) else _qp_projection(hull, q)
            got = hull.closest_point(q)
            np.testing.assert_allclose(got, expected, atol=1e-8)
            assert hull.distance(q) == pytest.approx(np.linalg.norm(q - expected), abs=1e-8)
        cloud = rng.normal(scale=6.0, size=(40, 3))
        best, index = hull.min_distance(cloud)
        brute = [
            np.linalg.norm(q - (q if hull.contains(q) else _qp_projection(hull, q))) for q in cloud
        ]
        assert best == pytest.approx(min(brute), abs=1e-8)
        assert brute[index] == pytest.approx(min(brute), abs=1e-8)
    box = Polytope.from_box([0.0, 0, 0], [1.0, 2, 3])
    general = Polytope(box.halfspaces, box.vertices, None, "box as H-form")
    for q in rng.normal(scale=4.0, size=(50, 3)):
        assert general.distance(q) == pytest.approx(box.distance(q), abs=1e-12)
        np.testing.assert_allclose(general.closest_point(q), box.closest_point(q), atol=1e-12)


def test_min_point_distance_is_exact_within_its_limit() -> None:
    hull = Polytope.from_vertices(np.random.default_rng(2).normal(size=(9, 3)))
    pts = np.linspace([-10.0, -10, -10], [10.0, 10, 10], 41)
    exact = min(hull.distance(p) for p in pts)
    best, _ = polytope_kernels.min_point_distance(
        hull.normals, hull.offsets, 0, hull.n_faces, hull.centre, pts, exact + 1e-9
    )
    assert best == pytest.approx(exact, abs=1e-12)
    far = pts + 100.0
    best, index = polytope_kernels.min_point_distance(
        hull.normals, hull.offsets, 0, hull.n_faces, hull.centre, far, 1.0
    )
    assert best == np.inf and index == -1  # nothing within the limit: nothing projected


def test_city_worlds_are_reproducible_and_keep_their_waypoints_free() -> None:
    a = city_world(400, 40, seed=7)
    b = city_world(400, 40, seed=7)
    np.testing.assert_array_equal(a.obstacles.normals, b.obstacles.normals)
    assert a.obstacles.names == b.obstacles.names
    assert 300 < len(a.obstacles) <= 440
    assert not a.obstacles.is_box[-1]  # the turned buildings come last
    for w in a.waypoints:
        near = a.obstacles.near_points(w[None], 10.0)
        assert all(a.obstacles[int(k)].distance(w) >= 10.0 for k in near)


def test_one_grid_answers_several_threads_at_once() -> None:
    """The runs of a multi-threaded Dask worker share one obstacle set (obstacles files are
    read once per process); its compiled queries release the GIL, so they run truly at
    once and must not share scratch."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(8)
    stacked = ObstacleSet.from_boxes(*_random_boxes(rng, 20000, span=1000.0))
    grid = stacked.grid
    # Large query boxes: long compiled loops overlap in time (with one shared scratch,
    # about one answer in ten came out wrong on two cores).
    boxes = [(c - 300.0, c + 300.0) for c in rng.uniform(0.0, 1000.0, size=(100, 3))]
    expected = [_brute_force(grid, lo, hi) for lo, hi in boxes]

    def answer(k: int) -> bool:
        lo, hi = boxes[k]
        return bool(np.array_equal(stacked.near_box(lo, hi), expected[k]))

    with ThreadPoolExecutor(max_workers=4) as pool:
        assert all(pool.map(answer, list(range(len(boxes))) * 5))
