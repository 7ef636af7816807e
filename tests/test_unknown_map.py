"""Range sensing and the online map (issue 22, docs/unknown.md): exact rays against closed
forms and against a brute-force second implementation, the voxel map against an independent
re-trace of its beams, the boxes against the voxels, the refused inputs, ``map.mode: known``
bit-identical, and a flight in an unknown world."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import SHORT_SCENARIO_YAML
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.mapping.occupancy import FREE, OCCUPIED, VoxelMap, trace_ray
from waypoint_mpc.mapping.online import LOGGED_POINTS_PER_SCAN, MAX_LOGGED_POINTS, ReturnsLog
from waypoint_mpc.mapping.range_sensors import (
    RangePreset,
    RangeSensorKind,
    RangeSensorModel,
    preset_model,
)
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.raycast import RayCaster

SQRT2 = math.sqrt(2.0)


def unit(*v: float) -> np.ndarray:
    a = np.array(v, dtype=float)
    return a / np.linalg.norm(a)


def cast_one(obstacles: list[Polytope], origin: tuple[float, ...], d: np.ndarray) -> float:
    ranges, _ = RayCaster(ObstacleSet.from_polytopes(obstacles)).cast(
        np.array(origin, dtype=float), d[None, :], 100.0
    )
    return float(ranges[0])


# --- rays against closed forms -----------------------------------------------------------


def test_ray_against_an_axis_box_closed_form() -> None:
    box = [Polytope.from_box([1, -1, -1], [2, 1, 1])]
    assert cast_one(box, (0, 0, 0), unit(1, 0, 0)) == pytest.approx(1.0, abs=1e-12)
    # Slanted: enters the face x = 1 at y = 0.5, after sqrt(1 + 0.25).
    assert cast_one(box, (0, 0, 0), unit(1, 0.5, 0)) == pytest.approx(math.sqrt(1.25), abs=1e-12)
    # Through the edge region: enters y = 1 first? (1, 2, 0) reaches x = 1 at y = 2: misses.
    assert cast_one(box, (0, 0, 0), unit(1, 2, 0)) == math.inf
    assert cast_one(box, (0, 0, 0), unit(-1, 0, 0)) == math.inf
    assert cast_one(box, (1.5, 0, 0), unit(0, 1, 0)) == 0.0  # from inside
    assert cast_one(box, (1.5, 0, 5), unit(0, 0, -1)) == pytest.approx(4.0, abs=1e-12)


def test_ray_against_a_rotated_box_closed_form() -> None:
    # A 2 m square turned 45 deg about z, centred at (5, 0): corners at (5 +- sqrt2, 0) and
    # (5, +- sqrt2); the edge facing the origin's upper side is x - y = 5 - sqrt2.
    corners = [(5 - SQRT2, 0), (5, SQRT2), (5 + SQRT2, 0), (5, -SQRT2)]
    rotated = [Polytope.from_vertices([(x, y, z) for x, y in corners for z in (-1.0, 1.0)])]
    assert cast_one(rotated, (0, 0, 0), unit(1, 0, 0)) == pytest.approx(5 - SQRT2, abs=1e-9)
    assert cast_one(rotated, (0, 0.5, 0), unit(1, 0, 0)) == pytest.approx(5 - SQRT2 + 0.5, abs=1e-9)
    # Along the inward normal of that edge, 3 m out from its midpoint: exactly 3 m.
    midpoint = np.array([5 - SQRT2 / 2, SQRT2 / 2, 0.0])
    start = midpoint + 3.0 * unit(-1, 1, 0)
    assert cast_one(rotated, tuple(start), unit(1, -1, 0)) == pytest.approx(3.0, abs=1e-9)
    assert cast_one(rotated, (0, 2.0, 0), unit(1, 0, 0)) == math.inf


def test_ray_against_a_general_hull_closed_form() -> None:
    # The octahedron |x - 3| + |y| + |z| <= 1.
    octahedron = [
        Polytope.from_vertices([(2, 0, 0), (4, 0, 0), (3, 1, 0), (3, -1, 0), (3, 0, 1), (3, 0, -1)])
    ]
    assert cast_one(octahedron, (0, 0, 0), unit(1, 0, 0)) == pytest.approx(2.0, abs=1e-9)
    # y = z = 0.25: |x - 3| <= 0.5, entered at x = 2.5.
    assert cast_one(octahedron, (0, 0.25, 0.25), unit(1, 0, 0)) == pytest.approx(2.5, abs=1e-9)
    assert cast_one(octahedron, (0, 0.6, 0.6), unit(1, 0, 0)) == math.inf
    assert cast_one(octahedron, (3, 0, 5), unit(0, 0, -1)) == pytest.approx(4.0, abs=1e-9)
    # From (3, 0.5, 5) down: |z| <= 0.5, entered at z = 0.5.
    assert cast_one(octahedron, (3, 0.5, 5), unit(0, 0, -1)) == pytest.approx(4.5, abs=1e-9)


def brute_force(
    obstacles: ObstacleSet, origin: np.ndarray, directions: np.ndarray, reach: float
) -> np.ndarray:
    """A second implementation: every obstacle clipped in numpy, every ray at once, no grid."""
    best = np.full(directions.shape[0], np.inf)
    for k in range(len(obstacles)):
        fs, fe = obstacles.face_starts[k], obstacles.face_starts[k + 1]
        n, b = obstacles.normals[fs:fe], obstacles.offsets[fs:fe]
        room, rate = b - n @ origin, directions @ n.T  # (faces,), (rays, faces)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = room / rate
        lo = np.max(np.where(rate < 0, t, 0.0), axis=1, initial=0.0)
        hi = np.min(np.where(rate > 0, t, reach), axis=1, initial=reach)
        parallel_out = np.any((rate == 0) & (room < 0), axis=1)
        meets = (lo <= hi) & ~parallel_out
        best = np.where(meets, np.minimum(best, lo), best)
    return best


def test_grid_walk_finds_the_first_obstacle_among_many() -> None:
    # 300 random boxes and 30 hulls over 200 m x 200 m: 2,000 rays, the grid's answer equals
    # the brute-force clip of every obstacle (the walk may never skip a nearer obstacle).
    rng = np.random.default_rng(5)
    lower = rng.uniform([-100, -100, 0], [100, 100, 5], size=(300, 3))
    boxes = ObstacleSet.from_boxes(lower, lower + rng.uniform(0.5, 8.0, size=(300, 3)))
    hulls = ObstacleSet.from_polytopes(
        [Polytope.from_vertices(c + rng.normal(size=(8, 3))) for c in rng.uniform(-90, 90, (30, 3))]
    )
    world = ObstacleSet.concatenate([boxes, hulls])
    origin = np.array([3.0, -7.0, 2.0])
    directions = rng.normal(size=(2000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    ranges, hit = RayCaster(world).cast(origin, directions, 150.0)
    expected = brute_force(world, origin, directions, 150.0)
    assert np.array_equal(np.isfinite(ranges), np.isfinite(expected))
    finite = np.isfinite(expected)
    assert finite.sum() > 200  # the test means something
    np.testing.assert_allclose(ranges[finite], expected[finite], rtol=0, atol=1e-9)
    assert np.all(hit[~finite] == -1) and np.all(hit[finite] >= 0)


# --- sensor patterns ---------------------------------------------------------------------


def test_lidar_and_camera_patterns_span_their_fields_of_view() -> None:
    vlp = preset_model(RangePreset.VELODYNE_VLP16)
    d = vlp.directions()
    assert d.shape == (16 * 1800, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    elevation = np.degrees(np.arcsin(d[:, 2]))
    assert elevation.min() == pytest.approx(-15.0) and elevation.max() == pytest.approx(15.0)
    assert len(np.unique(np.round(elevation, 9))) == 16  # 2 deg apart
    d435 = preset_model(RangePreset.REALSENSE_D435)
    c = d435.directions()
    # Pixel centres: half a pixel inside the edges of the 87 x 58 deg frustum.
    half_w = math.tan(math.radians(87.0) / 2)
    assert np.max(np.abs(c[:, 1] / c[:, 0])) == pytest.approx(half_w * (1 - 1 / 424), rel=1e-12)
    half_h = math.tan(math.radians(58.0) / 2)
    assert np.max(np.abs(c[:, 2] / c[:, 0])) == pytest.approx(half_h * (1 - 1 / 240), rel=1e-12)


# --- the voxel map -----------------------------------------------------------------------


def retrace(origin: np.ndarray, d: np.ndarray, length: float, vmap: VoxelMap) -> list[int]:
    """An independent re-trace: every parameter where the segment crosses a voxel plane,
    sorted; the voxel of each piece's midpoint."""
    cuts = [0.0, length]
    for a in range(3):
        if d[a] != 0.0:
            planes = vmap.lower[a] + vmap.resolution * np.arange(vmap.dims[a] + 1)
            t = (planes - origin[a]) / d[a]
            cuts.extend(t[(t > 0) & (t < length)].tolist())
    cuts = sorted(cuts)
    mids = [(s + e) / 2 for s, e in itertools.pairwise(cuts) if e - s > 1e-9]
    voxels = vmap.voxel_of(origin + np.array(mids)[:, None] * d)
    out: list[int] = []
    for v in voxels.tolist():
        if v >= 0 and (not out or out[-1] != v):
            out.append(v)
    return out


def small_map_scan() -> tuple[VoxelMap, ObstacleSet, np.ndarray, np.ndarray, np.ndarray]:
    env = EnvironmentBox(np.array([-4.0, -4.0, 0.0]), np.array([8.0, 4.0, 4.0]))
    world = ObstacleSet.from_polytopes(
        [
            Polytope.from_box([3, -1, 0], [4, 1, 3]),
            Polytope.from_vertices([(5, 2, 0), (7, 2, 0), (6, 3.5, 0), (6, 2.5, 3.5)]),
        ]
    )
    model = RangeSensorModel(
        kind=RangeSensorKind.LIDAR,
        columns=90,
        rows=9,
        horizontal_fov_deg=360.0,
        vertical_fov_deg=40.0,
        min_range_m=0.0,
        max_range_m=6.0,
        rate_hz=10.0,
    )
    origin = np.array([0.1, 0.2, 1.3])
    directions = model.directions()
    ranges, _ = RayCaster(world).cast(origin, directions, model.max_range_m)
    vmap = VoxelMap(env, 0.5)
    free_to = np.where(np.isfinite(ranges), ranges, model.max_range_m)
    vmap.integrate(origin, directions, ranges, free_to)
    return vmap, world, origin, directions, ranges


def test_traversal_matches_an_independent_retrace() -> None:
    vmap, _, origin, directions, ranges = small_map_scan()
    out = np.empty(1000, dtype=np.int64)
    for i in range(0, directions.shape[0], 37):  # 22 beams, hits and misses
        length = ranges[i] if np.isfinite(ranges[i]) else 6.0
        count = trace_ray(
            origin, directions[i], length, vmap.lower, vmap.resolution, vmap.dims, out
        )
        assert out[:count].tolist() == retrace(origin, directions[i], length, vmap)


def test_free_voxels_were_crossed_and_hits_are_occupied() -> None:
    vmap, world, origin, directions, ranges = small_map_scan()
    hit = np.isfinite(ranges)
    points = origin + ranges[hit, None] * directions[hit]
    hit_voxels = set(vmap.voxel_of(points).tolist())
    crossed: set[int] = set()
    for i in range(directions.shape[0]):
        length = ranges[i] if hit[i] else 6.0
        trace = retrace(origin, directions[i], length, vmap)
        end = vmap.voxel_of((origin + length * directions[i])[None, :])[0] if hit[i] else -1
        crossed.update(v for v in trace if v != end)
    free = set(np.flatnonzero(vmap.state == FREE).tolist())
    occupied = set(np.flatnonzero(vmap.state == OCCUPIED).tolist())
    assert free and occupied
    assert free <= crossed  # every free voxel was crossed by a beam before its return
    assert occupied == hit_voxels  # exactly the voxels that hold a return
    assert not free & hit_voxels
    # Every return lies in a box of the merged map; the boxes cover the occupied voxels only.
    lo, hi = vmap.boxes()
    inside = np.any(
        np.all((points[:, None, :] >= lo - 1e-9) & (points[:, None, :] <= hi + 1e-9), axis=2),
        axis=1,
    )
    assert inside.all()
    volume = float(np.prod(hi - lo, axis=1).sum())
    assert volume == pytest.approx(len(occupied) * vmap.resolution**3, rel=1e-12)
    # And every return is on a true obstacle's surface (within rounding).
    assert all(
        min(float(np.max(p.normals @ q - p.offsets)) for p in world) == pytest.approx(0, abs=1e-9)
        for q in points[::25]
    )


# --- scenarios ---------------------------------------------------------------------------

MAPPED = SHORT_SCENARIO_YAML.replace(
    "simulation: {max_time: 20}\n",
    "simulation: {max_time: 20}\n"
    "sensors:\n  range: {preset: velodyne-vlp16, columns: 180, max_range_m: 20}\n"
    "map: {mode: unknown}\n",
)


def scenario_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("override", "field", "reason"),
    [
        ("sensors.range.columns=0", "sensors.range.columns", "at least one beam"),
        ("sensors.range.rows=0", "sensors.range.rows", "at least one beam"),
        ("sensors.range.max_range_m=0", "sensors.range.max_range_m", "must be a range > 0"),
        ("sensors.range.horizontal_fov_deg=400", "sensors.range.horizontal_fov_deg", "(0, 360]"),
        ("sensors.range.preset=null", "sensors.range.kind", "without a preset needs"),
        ("sensors.range=null", "sensors.range", "maps the world with a range sensor"),
        ("controller.avoidance=corridor", "controller.avoidance", "before take-off"),
        ("map.known_obstacles=[{box: {min: [0,0,0], max: [1,1,1]}}]", "map.known_obstacles", ""),
    ],
)
def test_bad_range_sensor_and_map_refused(
    tmp_path: Path, override: str, field: str, reason: str
) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file(tmp_path, MAPPED), [override])
    assert any(path == field and reason in why for path, _, why in caught.value.problems), (
        caught.value.problems
    )


def test_a_camera_field_of_view_beyond_a_pinhole_refused() -> None:
    with pytest.raises(ConfigError, match=r"sensors.range.horizontal_fov_deg.*\(0, 179\]"):
        RangeSensorModel(RangeSensorKind.DEPTH_CAMERA, 10, 10, 200.0, 40.0, 0.1, 5.0, 10.0)


def test_a_malformed_partial_map_refused(tmp_path: Path) -> None:
    text = MAPPED.replace("map: {mode: unknown}", "map:\n  mode: partial\n  known_obstacles:\n")
    bad = text + "    - box: {min: [3, 3, 0], max: [2, 4, 1]}\n"
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file(tmp_path, bad))
    (problem,) = caught.value.problems
    assert problem[0].startswith("map.known_obstacles.0.box"), problem
    two_forms = text + "    - box: {min: [3, 3, 0], max: [4, 4, 1]}\n      vertices: [[0, 0, 0]]\n"
    with pytest.raises(ScenarioError, match=r"map\.known_obstacles\.0"):
        load_scenario(scenario_file(tmp_path, two_forms))


def test_known_map_flies_bit_identical(tmp_path: Path) -> None:
    plain = run_scenario(load_scenario(scenario_file(tmp_path, SHORT_SCENARIO_YAML)))
    known = SHORT_SCENARIO_YAML + "map: {mode: known}\n"
    scenario = load_scenario(scenario_file(tmp_path, known))
    assert not scenario.mapped
    mapped = run_scenario(scenario)
    for name in ("positions", "accelerations", "path_positions", "predictions"):
        assert np.array_equal(getattr(plain.result, name), getattr(mapped.result, name))
    assert "map" not in mapped.summary.to_dict()
    assert "map" not in plain.scenario.to_yaml()


def test_replacing_the_obstacles_with_the_same_keeps_the_flight(tmp_path: Path) -> None:
    # Handing the controller its own obstacles again mid-flight changes nothing: the
    # progress, memory, plan and warm start it keeps are all a step needs.
    scenario = load_scenario(
        scenario_file(tmp_path, SHORT_SCENARIO_YAML), ["controller.avoidance=separating"]
    )

    def fly(replace_at: int | None) -> np.ndarray:
        controller: GuidanceController = scenario.build_controller()
        p, v = np.array([0.0, 0.0, 1.0]), np.zeros(3)
        controller.reset(p, v)
        out = []
        for k in range(25):
            if k == replace_at:
                controller.replace_obstacles(scenario.build_obstacles())
            u = controller.step(p, v).command.acceleration
            p, v = p + 0.1 * v + 0.005 * u, v + 0.1 * u
            out.append(u)
        return np.array(out)

    np.testing.assert_allclose(fly(12), fly(None), rtol=0, atol=1e-9)


def test_an_unknown_world_is_mapped_and_flown_without_collision(tmp_path: Path) -> None:
    outcome = run_scenario(load_scenario(scenario_file(tmp_path, MAPPED)))
    s = outcome.summary
    assert s.passed and not s.collided, (s.verdict, s.exit_status)
    m = s.to_dict()["map"]
    assert m["mode"] == "unknown" and m["boxes"] >= 1 and m["map_updates"] >= 1
    assert m["rays_cast"] == m["scans"] * 16 * 180 and 0 < m["hits"] < m["rays_cast"]
    assert m["sensing_cpu_s_per_flight_s"] > 0 and 0 < m["sensing_mapping_share"] < 1
    # The verdict is against the true world: the post is in the outcome's obstacles.
    assert len(outcome.obstacles) == 1
    points = outcome.result.sensed_points
    assert points is not None and points.shape[0] > 0
    post = outcome.obstacles[0]
    assert np.all(np.max(points @ post.normals.T - post.offsets, axis=1) < 0.2)  # 3 cm noise
    # Each return carries its scan's time, in the order sensed: a step of the flight at most
    # a step after a tick of the map's 2 Hz clock from t = 0 (one scan a tick), the return
    # within the sensor's 20 m of the vehicle then.
    times = outcome.result.sensed_times
    assert times is not None and times.shape == (points.shape[0],)
    assert np.all(np.diff(times) >= 0)
    scans = np.unique(times)
    ticks = np.floor(scans * 2.0 + 1e-9) / 2.0  # the tick each scan answers
    step = outcome.result.times[1] - outcome.result.times[0]
    assert np.all(scans - ticks <= step + 1e-9) and len(np.unique(ticks)) == len(scans)
    at_scan = np.searchsorted(outcome.result.times, times - 1e-9)
    np.testing.assert_allclose(outcome.result.times[at_scan], times, rtol=0, atol=1e-9)
    seen_from = outcome.result.positions[at_scan]
    assert np.all(np.linalg.norm(points - seen_from, axis=1) <= 20.0 + 0.2)
    pytest.importorskip("plotly")
    from waypoint_mpc.reports.interactive import build_interactive_figure

    figure = build_interactive_figure(outcome)
    # The returns on the slider (tests/test_map_on_slider.py): in time buckets, 5000 at most.
    returns = [t for t in figure.data if t.legendgroup == "returns"]
    assert [t.name for t in returns if t.showlegend] == ["range returns"]
    assert 0 < sum(len(t.x) for t in returns) <= 5000
    # The map over time: every occupied voxel once (few here), each with the time it was
    # mapped, within the flight and not before the first scan.
    voxels = outcome.result.mapped_voxels
    assert voxels is not None and voxels.shape == (m["occupied_voxels"], 4)
    assert np.all((voxels[:, 3] > 0) & (voxels[:, 3] <= outcome.result.duration + 1e-9))
    # Drawn in time buckets and the slider frame's own (tests/test_map_on_slider.py).
    grown = [t for t in figure.data if t.legendgroup == "map"]
    assert sum(len(t.x) for t in grown) == m["occupied_voxels"]


def test_a_partial_map_starts_from_the_users_obstacles(tmp_path: Path) -> None:
    text = MAPPED.replace(
        "map: {mode: unknown}",
        "map:\n  mode: partial\n  known_obstacles:\n"
        "    - box: {min: [6, -3, 0], max: [7, -2, 2]}\n",
    )
    outcome = run_scenario(load_scenario(scenario_file(tmp_path, text)))
    assert outcome.summary.passed and not outcome.summary.collided
    assert outcome.summary.to_dict()["map"]["mode"] == "partial"


def test_the_route_is_planned_on_what_the_vehicle_knows(tmp_path: Path) -> None:
    from waypoint_mpc.scenarios.routes import flight_plan

    # The study's box, as PLANNED_SCENARIO_YAML: its braking sizes a clearance (1.13 m) that
    # puts via-points round the post 1 m beside the leg (the default pyramid's 0.71 m would not).
    planned = MAPPED.replace("planning: {enabled: false}\n", "").replace(
        "controller: {avoidance: face}",
        "controller: {avoidance: face, thrust: {min: [-1, -1, 2], max: [1, 1, 19.81]}}",
    )
    unknown = load_scenario(scenario_file(tmp_path, planned))
    known = load_scenario(scenario_file(tmp_path, planned), ["map.mode=known"])
    # The post stands across the first leg: the known world's route goes round it; the
    # unknown world's is the user's waypoints, and its controller starts with no obstacle.
    assert flight_plan(known).via_points >= 1
    plan = flight_plan(unknown)
    assert plan.via_points == 0
    assert len(plan.build_controller(unknown).obstacles) == 0
    assert len(plan.build_controller(known).obstacles) == 1


def test_a_depth_camera_maps_through_the_sensed_loop(tmp_path: Path) -> None:
    # A 64 x 36 RealSense pattern, flown through the loop with a command delay (the sensed
    # loop): the camera looks where the vehicle goes and sees the post on the first leg.
    text = MAPPED.replace(
        "range: {preset: velodyne-vlp16, columns: 180, max_range_m: 20}",
        "range: {preset: realsense-d435, columns: 64, rows: 36}",
    ).replace("simulation: {max_time: 20}", "simulation: {max_time: 20, command_delay_s: 0.1}")
    outcome = run_scenario(load_scenario(scenario_file(tmp_path, text)))
    s = outcome.summary
    assert s.passed and not s.collided, (s.verdict, s.exit_status)
    m = s.to_dict()["map"]
    # The map's scan: the 64 x 36 pattern resampled to one beam per 2 deg (the default
    # map.angular_step_deg) over 87 x 58 deg: ceil(87 / 2) + 1 = 45 by ceil(58 / 2) + 1 = 30.
    assert m["sensor"] == "realsense-d435" and m["beams_per_scan"] == 45 * 30
    assert m["rays_cast"] == m["scans"] * 45 * 30
    assert m["boxes"] >= 1 and m["hits"] > 0


def test_a_degraded_map_drops_and_moves_the_drawn_shares() -> None:
    from waypoint_mpc.mapping.degraded import degraded_map

    lo = np.array([[4.0 * k, 0.0, 0.0] for k in range(20)])
    world = ObstacleSet.from_boxes(lo, lo + 1.0)
    shown = degraded_map(world, 0.1, 0.1, 2.0, seed=3)
    assert len(shown) == 18  # 10 % of 20 left out
    by_name = {world.names[k]: world[k] for k in range(len(world))}
    moves = []
    for k in range(len(shown)):
        p = shown[k]
        shift = p.vertices.mean(axis=0) - by_name[p.name].vertices.mean(axis=0)
        moves.append(shift)
    norms = np.linalg.norm(moves, axis=1)
    moved = norms > 1e-9
    assert int(moved.sum()) == 2  # 10 % of 20 moved
    np.testing.assert_allclose(norms[moved], 2.0, rtol=1e-9)  # by 2 m, horizontally
    assert np.all(np.abs(np.asarray(moves)[:, 2]) < 1e-9)


def test_a_degraded_map_outside_partial_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file(tmp_path, MAPPED), ["map.missing_fraction=0.1"])
    assert any(
        path == "map.missing_fraction" and "partial map without known_obstacles" in why
        for path, _, why in caught.value.problems
    ), caught.value.problems


def test_the_returns_log_keeps_each_return_with_its_scans_time() -> None:
    # 60 scans at t = 0.5 k s of 1200 returns each, return j of scan k at (k, j, 0): each
    # scan is thinned to every 3rd (1200 / 500 rounded up), the 24,000 kept to every 2nd
    # (24,000 / 20,000 rounded up), so the log holds scan k's returns j = 0, 6, ..., 1194
    # (400 a scan: 3 x 400 is even, each scan starts on an even row), each at 0.5 k s.
    assert (LOGGED_POINTS_PER_SCAN, MAX_LOGGED_POINTS) == (500, 20_000)  # the hand case's
    log = ReturnsLog()
    for k in range(60):
        log.add(0.5 * k, np.column_stack([np.full(1200, k), np.arange(1200), np.zeros(1200)]))
    log.add(30.0, np.zeros((0, 3)))  # a scan without a return logs nothing
    rows = log.rows()
    expected = [(k, j, 0.0, 0.5 * k) for k in range(60) for j in range(0, 1200, 6)]
    np.testing.assert_array_equal(rows, np.array(expected, dtype=float))
    assert ReturnsLog().rows().shape == (0, 4)
