"""Exact segment distances and inflations against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from waypoint_mpc.planning import segment_polytope_distance
from waypoint_mpc.planning.geometry import (
    SPIKE_FACTOR,
    halfspace_vertices,
    inflation_planes,
    segment_segment_closest,
)
from waypoint_mpc.world.polytope import Polytope


def _random_polytopes(rng: np.random.Generator) -> list[Polytope]:
    out = [Polytope.from_box([-1.0, -0.5, 0.0], [1.0, 0.5, 2.0], name="box")]
    for k in range(5):
        pts = rng.normal(size=(int(rng.integers(5, 12)), 3)) * rng.uniform(0.3, 1.5, size=3)
        out.append(Polytope.from_vertices(pts, name=f"hull{k}"))
    return out


def _along_segment(a: np.ndarray, b: np.ndarray, obstacle: Polytope) -> float:
    """Independent answer: the distance to a convex set is convex along a line, so a bounded
    scalar search with the exact point distance (a projection QP) finds the minimum."""
    at = lambda t: obstacle.distance(a + t * (b - a))  # noqa: E731
    res = minimize_scalar(at, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-12})
    return min(at(0.0), at(1.0), float(res.fun))


def test_segment_distance_matches_a_scalar_search_over_the_exact_point_distance() -> None:
    rng = np.random.default_rng(1)
    polytopes = _random_polytopes(rng)
    checked = 0
    for obstacle in polytopes:
        for _ in range(25):
            a, b = rng.uniform(-3.0, 3.0, size=(2, 3))
            mine = segment_polytope_distance(a, b, obstacle)
            other = _along_segment(a, b, obstacle)
            # Ours is the exact minimum: never above a sampled value, and close to it.
            assert mine.distance <= other + 1e-9
            assert mine.distance == pytest.approx(other, abs=1e-6)
            # The closest pair is consistent.
            assert np.linalg.norm(mine.on_segment - mine.on_polytope) == pytest.approx(
                mine.distance, abs=1e-9
            )
            assert obstacle.contains(mine.on_polytope, tolerance=1e-9)
            assert np.allclose(mine.on_segment, a + mine.t * (b - a))
            checked += 1
    assert checked == 150


def test_segment_distance_matches_a_general_qp_on_the_pair() -> None:
    rng = np.random.default_rng(7)
    obstacle = _random_polytopes(rng)[2]
    for _ in range(10):
        a, b = rng.uniform(-3.0, 3.0, size=(2, 3))
        d = b - a

        def objective(z: np.ndarray, a: np.ndarray = a, d: np.ndarray = d) -> float:
            return float(np.sum((a + z[0] * d - z[1:]) ** 2))

        constraints = [
            {"type": "ineq", "fun": lambda z: obstacle.offsets - obstacle.normals @ z[1:]}
        ]
        best = np.inf
        for t0 in (0.0, 0.5, 1.0):
            res = minimize(
                objective,
                np.concatenate([[t0], obstacle.vertices.mean(axis=0)]),
                bounds=[(0.0, 1.0), (None, None), (None, None), (None, None)],
                constraints=constraints,
                method="SLSQP",
                options={"ftol": 1e-14, "maxiter": 500},
            )
            best = min(best, float(np.sqrt(max(res.fun, 0.0))))
        assert segment_polytope_distance(a, b, obstacle).distance == pytest.approx(best, abs=1e-5)


def test_a_crossing_or_touching_segment_has_distance_zero() -> None:
    box = Polytope.from_box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    assert (
        segment_polytope_distance(
            np.array([-1.0, 0.5, 0.5]), np.array([2.0, 0.5, 0.5]), box
        ).distance
        == 0.0
    )
    touching = segment_polytope_distance(np.array([-1.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.0]), box)
    assert touching.distance == 0.0 and np.allclose(touching.on_segment, [0.0, 1.0, 1.0])


def test_segment_segment_distance_matches_a_dense_grid() -> None:
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 401)
    for _ in range(20):
        p0, p1, q0, q1 = rng.uniform(-1.0, 1.0, size=(4, 3))
        if rng.uniform() < 0.25:
            q1 = q0 + 0.5 * (p1 - p0)  # parallel
        _, _, dist = segment_segment_closest(p0, p1, q0[None, :], q1[None, :])
        P = p0 + s[:, None] * (p1 - p0)
        Q = q0 + s[:, None] * (q1 - q0)
        brute = float(np.min(np.linalg.norm(P[:, None, :] - Q[None, :, :], axis=2)))
        assert float(dist[0]) <= brute + 1e-12
        assert float(dist[0]) == pytest.approx(brute, abs=5e-3)


@pytest.mark.parametrize("radius", [0.3, 1.0])
def test_points_outside_the_inflation_keep_the_radius(radius: float) -> None:
    rng = np.random.default_rng(5)
    for obstacle in _random_polytopes(rng):
        planes = inflation_planes(obstacle, radius)
        A, h = planes.A, planes.b
        # Support planes: the polytope touches every one.
        assert np.allclose((obstacle.vertices @ A.T).max(axis=0), h, atol=1e-9)
        pts = rng.uniform(-4.0, 4.0, size=(3000, 3))
        outside = (pts @ A.T - h - radius).max(axis=1) >= 0.0
        assert float(obstacle.distances(pts[outside]).min()) >= radius - 1e-9
        # Spikes are cut: no vertex of the inflation is much farther than a box corner's.
        vertices = halfspace_vertices(A, h + radius, obstacle.vertices.mean(axis=0))
        assert vertices is not None
        worst = max(obstacle.distance(v) for v in vertices)
        assert worst <= SPIKE_FACTOR * radius * 1.5


def test_the_scene_hands_out_each_obstacles_support_planes_as_halfspaces() -> None:
    from waypoint_mpc.planning.scene import Scene
    from waypoint_mpc.world.environment import EnvironmentBox
    from waypoint_mpc.world.halfspaces import HalfSpaces

    rng = np.random.default_rng(7)
    box = Polytope.from_box([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0], name="box")
    obstacles = [box, *_random_polytopes(rng)[:3]]
    scene = Scene(obstacles, EnvironmentBox([-20, -20, -20], [20, 20, 20]), 0.5, 1.0, 3)
    planes = scene.support_planes(0)
    assert isinstance(planes, HalfSpaces)
    np.testing.assert_array_equal(planes.A, box.normals)  # a box's planes are its faces
    np.testing.assert_array_equal(planes.b, box.offsets)
    for k, obstacle in enumerate(obstacles[1:], start=1):
        planes = scene.support_planes(k)
        expected = inflation_planes(obstacle, 0.5)
        assert planes.A.tobytes() == expected.A.tobytes()
        # Support planes: the obstacle touches each one (h_i = max over P of A_i y).
        np.testing.assert_allclose(
            (obstacle.vertices @ planes.A.T).max(axis=0), planes.b, atol=1e-9
        )
        # I_c, the planes grown by c, holds every point within c of the obstacle.
        assert planes.grown(0.5).contains(obstacle.vertices[0] + 0.49 * planes.A[0])
