"""The run analysis in large worlds: it visits only the obstacles near the dense path, and
its figures equal a brute-force scan of every obstacle with the ``Polytope`` formulas
(bit for bit for boxes, to rounding for other polytopes), with hull clearances also checked
against DAQP's projection. Worlds mix boxes, rotated boxes and hulls, with obstacles larger
than a grid cell, and paths that cross, graze (along a face, through a corner) and pass."""

from __future__ import annotations

import dataclasses

import daqp
import numpy as np
import pytest
from numpy.typing import NDArray

from waypoint_mpc.evaluation.analysis import NEAR_PATH_M, ObstacleReport, RunSummary, summarize
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.simulation import ExitStatus, SimulationResult
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

PERIOD = 0.1
ACCEL = AccelerationBox(np.array([-1.0, -1.0, -7.81]), np.array([1.0, 1.0, 10.0]))
SIZE = 300.0
ENV = EnvironmentBox(np.array([-50.0, -50.0, -10.0]), np.array([SIZE + 50, SIZE + 50, 60.0]))
MISSION = Mission(np.array([[0.0, 0.0, 5.0], [SIZE, SIZE, 5.0]]), 2.0, 0.5)


def _flown(points: FloatArray, duration: float = 100.0) -> SimulationResult:
    """A result whose dense path is ``points`` (m, 3), sampled evenly over ``duration`` [s]."""
    K = 2
    zeros = np.zeros(K)
    times = np.linspace(0.0, duration, points.shape[0])
    return SimulationResult(
        plant="test",
        times=np.array([0.0, PERIOD, 2 * PERIOD]),
        positions=points[[0, 0, 0]],
        velocities=np.zeros((K + 1, 3)),
        accelerations=np.zeros((K, 3)),
        thrust_vectors=np.tile([0.0, 0.0, 9.81], (K, 1)),
        tilt_commands=zeros,
        targets=np.ones(K, dtype=np.int64),
        softened=np.zeros(K, dtype=bool),
        max_slack=zeros,
        fallback=np.zeros(K, dtype=bool),
        exitflags=np.ones(K, dtype=np.int64),
        iterations=np.ones(K, dtype=np.int64),
        solve_times=np.full(K, 1e-5),
        step_times=np.full(K, 1e-5),
        n_perceived=np.zeros(K, dtype=np.int64),
        predictions=np.zeros((K, 20, 3)),
        path_times=times,
        path_positions=points,
        path_velocities=np.zeros_like(points),
        channels={},
        events=(),
        exit_status=ExitStatus.COMPLETED,
        waypoint_times={0: 0.0},
    )


def _rotation(yaw: float, pitch: float) -> FloatArray:
    cz, sz, cy, sy = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    return np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]]
    )


def _world(seed: int, boxes: int = 400, others: int = 40) -> list[Polytope]:
    """Boxes of 2-16 m over a SIZE square, rotated boxes and hulls, and two obstacles many
    grid cells wide (a 90 m slab and a 60 m hull)."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(0.0, SIZE, size=(boxes, 2))
    half = rng.uniform(1.0, 8.0, size=(boxes, 2))
    base = np.where(rng.uniform(size=boxes) < 0.7, 0.0, rng.uniform(2.0, 10.0, size=boxes))
    height = rng.uniform(2.0, 20.0, size=boxes)
    out = [
        Polytope.from_box([*(c - h), z], [*(c + h), z + t], name=f"box-{k}")
        for k, (c, h, z, t) in enumerate(zip(centre, half, base, height, strict=True))
    ]
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for j in range(others):
        middle = np.array([*rng.uniform(0.0, SIZE, 2), rng.uniform(2.0, 12.0)])
        if j % 2:
            corners = (signs * rng.uniform(1.0, 6.0, 3)) @ _rotation(
                rng.uniform(0, np.pi), rng.uniform(-0.3, 0.3)
            ).T
            out.append(Polytope.from_vertices(middle + corners, name=f"rotated-{j}"))
        else:
            points = middle + rng.normal(size=(10, 3)) * rng.uniform(1.0, 5.0)
            out.append(Polytope.from_vertices(points, name=f"hull-{j}"))
    out.append(Polytope.from_box([100.0, 20.0, 0.0], [190.0, 110.0, 3.0], name="slab"))
    big = np.array([200.0, 220.0, 10.0]) + rng.normal(size=(20, 3)) * [20.0, 20.0, 4.0]
    out.append(Polytope.from_vertices(big, name="big-hull"))
    return out


def _path(seed: int, n: int = 4000) -> FloatArray:
    """A wandering polyline across the square at 1-14 m height, ``n`` samples."""
    rng = np.random.default_rng(1000 + seed)
    corners = np.column_stack([rng.uniform(0.0, SIZE, (6, 2)), rng.uniform(1.0, 14.0, 6)])
    s = np.linspace(0.0, 5.0, n)
    leg = np.minimum(s.astype(int), 4)
    f = (s - leg)[:, None]
    points = corners[leg] * (1.0 - f) + corners[leg + 1] * f
    return points + np.cumsum(rng.normal(scale=0.01, size=points.shape), axis=0)


def _reference(result: SimulationResult, obstacles: list[Polytope]) -> list[ObstacleReport]:
    """Every obstacle against the whole path, as the analysis did before the spatial index."""
    pts = result.path_positions
    dt = np.diff(result.path_times)
    out = []
    for o in obstacles:
        inside = float(np.sum(o.segment_overlap(pts[:-1], pts[1:]) * dt))
        depth = float(o.penetrations(pts).max())
        collided = inside > 0.0 or depth > 0.0
        clearance = 0.0 if collided else o.min_distance(pts)[0]
        out.append(ObstacleReport(o.name, collided, inside, depth, clearance))
    return out


def _daqp_distance(obstacle: Polytope, point: FloatArray) -> float:
    """Distance by DAQP's projection QP, independent of the compiled projection."""
    x, _, exitflag, _ = daqp.solve(
        np.eye(3), -point, np.array(obstacle.normals), np.array(obstacle.offsets), primal_tol=1e-12
    )
    assert exitflag == 1
    return float(np.linalg.norm(point - np.asarray(x)))


def _assert_matches(
    summary: RunSummary, reference: list[ObstacleReport], obstacles: list[Polytope]
) -> None:
    """The summary reports exactly the reference's obstacles within NEAR_PATH_M, with
    their figures (== for boxes, to rounding for other polytopes), and the run figures."""
    boxes = {o.name for o in obstacles if o.box_bounds is not None}
    near = [r for r in reference if r.min_clearance_m <= NEAR_PATH_M]
    assert [r.name for r in summary.obstacles] == [r.name for r in near]
    assert summary.obstacles_total == len(obstacles)
    assert summary.obstacles_near_path == len(near)
    for got, want in zip(summary.obstacles, near, strict=True):
        assert got.collided == want.collided, got.name
        if got.name in boxes:
            assert got == want
        else:
            for field in ("time_inside_s", "max_penetration_m", "min_clearance_m"):
                assert getattr(got, field) == pytest.approx(
                    getattr(want, field), rel=1e-12, abs=1e-12
                ), (got.name, field)
    assert summary.collided == any(r.collided for r in reference)
    assert summary.time_inside_s == pytest.approx(sum(r.time_inside_s for r in reference))
    assert summary.max_penetration_m == pytest.approx(max(r.max_penetration_m for r in reference))
    least = min(r.min_clearance_m for r in reference)
    assert summary.min_clearance_m == pytest.approx(least, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_figures_equal_a_brute_force_scan_of_every_obstacle(seed: int) -> None:
    obstacles = _world(seed)
    result = _flown(_path(seed))
    reference = _reference(result, obstacles)
    summary = summarize(result, MISSION, obstacles, ENV, ACCEL, PERIOD)
    assert summary.collided  # the path crosses the city: a test of collisions too
    assert 0 < summary.obstacles_near_path < len(obstacles)
    _assert_matches(summary, reference, obstacles)


def test_a_box_world_gives_the_brute_force_figures_bit_for_bit() -> None:
    obstacles = [o for o in _world(7) if o.box_bounds is not None]
    result = _flown(_path(7))
    reference = _reference(result, obstacles)
    summary = summarize(result, MISSION, obstacles, ENV, ACCEL, PERIOD)
    near = [r for r in reference if r.min_clearance_m <= NEAR_PATH_M]
    assert summary.obstacles == near
    assert summary.time_inside_s == float(sum(r.time_inside_s for r in reference))
    assert summary.max_penetration_m == max(r.max_penetration_m for r in reference)
    assert summary.min_clearance_m == min(r.min_clearance_m for r in reference)


def test_a_stacked_set_and_a_list_give_the_same_summary() -> None:
    obstacles = _world(2)
    result = _flown(_path(2))
    from_list = summarize(result, MISSION, obstacles, ENV, ACCEL, PERIOD)
    from_set = summarize(result, MISSION, ObstacleSet.from_polytopes(obstacles), ENV, ACCEL, PERIOD)
    assert from_set.to_dict() == from_list.to_dict()


def test_hull_clearances_agree_with_daqp_projections() -> None:
    obstacles = [o for o in _world(3) if o.box_bounds is None]
    points = _path(3, n=800)
    summary = summarize(_flown(points), MISSION, obstacles, ENV, ACCEL, PERIOD)
    by_name = {o.name: o for o in obstacles}
    checked = 0
    for report in summary.obstacles:
        if report.collided:
            continue
        o = by_name[report.name]
        bound = (points @ o.normals.T - o.offsets).max(axis=1)  # <= the distance
        close = points[bound <= report.min_clearance_m + 1e-9]
        expected = min(_daqp_distance(o, p) for p in close)
        assert report.min_clearance_m == pytest.approx(expected, abs=1e-9)
        checked += 1
    assert checked >= 3


def test_paths_along_a_face_and_through_a_corner_count_as_they_did() -> None:
    """A leg on the top face z = 4 of one box (time on the boundary is time inside), a
    sample exactly on another's corner (clearance 0, no collision), and a pass exactly
    NEAR_PATH_M beside a third (listed)."""
    roof = Polytope.from_box([10.0, -2.0, 0.0], [20.0, 2.0, 4.0], name="roof")
    corner = Polytope.from_box([30.0, 1.0, 0.0], [32.0, 3.0, 4.0], name="corner")
    beside = Polytope.from_box([40.0, 10.0, 0.0], [42.0, 16.0, 8.0], name="beside")
    far = Polytope.from_box([40.0, 30.0, 0.0], [42.0, 36.0, 8.0], name="far")
    x = np.arange(501) / 10.0  # steps of 0.1 m, x = 30 exactly among them
    points = np.column_stack([x, np.zeros_like(x), np.full_like(x, 4.0)])
    points[(x > 25.0) & (x < 35.0), 1] = 1.0 - np.abs(x[(x > 25.0) & (x < 35.0)] - 30.0)
    points[(x > 25.0) & (x < 35.0), 2] = 3.0 + np.abs(x[(x > 25.0) & (x < 35.0)] - 30.0)
    obstacles = [roof, corner, beside, far]
    result = _flown(points, duration=25.0)
    summary = summarize(result, MISSION, obstacles, ENV, ACCEL, PERIOD)
    reference = _reference(result, obstacles)
    assert [r.name for r in summary.obstacles] == ["roof", "corner", "beside"]
    assert summary.obstacles == reference[:3]
    roof_report, corner_report, beside_report = summary.obstacles
    assert roof_report.collided and roof_report.time_inside_s == pytest.approx(5.0)
    assert not corner_report.collided and corner_report.min_clearance_m == 0.0
    assert beside_report.min_clearance_m == NEAR_PATH_M
    assert summary.min_clearance_m == 0.0


def test_with_nothing_near_the_search_widens_to_the_nearest_obstacle() -> None:
    """A path 300 m above the world: no reports, and the exact nearest distance."""
    obstacles = [o for o in _world(5) if o.box_bounds is not None]
    points = _path(5, n=1000)
    points[:, 2] += 300.0
    result = _flown(points)
    summary = summarize(result, MISSION, obstacles, ENV, ACCEL, PERIOD)
    reference = _reference(result, obstacles)
    assert summary.obstacles == [] and summary.obstacles_near_path == 0
    assert summary.obstacles_total == len(obstacles)
    assert not summary.collided and summary.time_inside_s == 0.0
    assert summary.max_penetration_m == 0.0
    assert summary.min_clearance_m == min(r.min_clearance_m for r in reference)
    assert summary.min_clearance_m > 250.0


def test_an_empty_world_has_no_reports_and_no_clearance() -> None:
    summary = summarize(_flown(_path(0, n=200)), MISSION, [], ENV, ACCEL, PERIOD)
    assert summary.obstacles == [] and summary.min_clearance_m is None
    assert (summary.obstacles_total, summary.obstacles_near_path) == (0, 0)
    assert not summary.collided and summary.max_penetration_m == 0.0
    summary = summarize(_flown(_path(0, n=200)), MISSION, ObstacleSet.empty(), ENV, ACCEL, PERIOD)
    assert summary.min_clearance_m is None


def test_a_one_sample_path_inside_an_obstacle_has_its_depth() -> None:
    box = Polytope.from_box([0.0, 0.0, 0.0], [2.0, 2.0, 2.0], name="cube")
    result = dataclasses.replace(
        _flown(np.array([[1.0, 1.0, 1.5], [5.0, 5.0, 5.0]])),
        path_times=np.array([0.0]),
        path_positions=np.array([[1.0, 1.0, 1.5]]),
        path_velocities=np.zeros((1, 3)),
    )
    summary = summarize(result, MISSION, [box], ENV, ACCEL, PERIOD)
    assert summary.collided and summary.time_inside_s == 0.0
    assert summary.max_penetration_m == 0.5 and summary.min_clearance_m == 0.0


def test_a_diverged_plants_non_finite_samples_are_left_out() -> None:
    box = Polytope.from_box([4.0, -1.0, 0.0], [6.0, 1.0, 1.0], name="shed")
    x = np.linspace(0.0, 10.0, 101)
    points = np.column_stack([x, np.zeros_like(x), np.full_like(x, 0.7)])
    times = np.arange(101) / 10.0
    finite = dataclasses.replace(_flown(points[:60]), path_times=times[:60])
    broken = points.copy()
    broken[60:] = np.nan
    result = dataclasses.replace(_flown(broken), path_times=times)
    got = summarize(result, MISSION, [box], ENV, ACCEL, PERIOD)
    want = summarize(finite, MISSION, [box], ENV, ACCEL, PERIOD)
    assert got.obstacles == want.obstacles and got.collided
    assert got.min_clearance_m == want.min_clearance_m == 0.0
