"""The planner at city scale: its spatial index answers exactly what a scan of every
obstacle answers (candidates, segment tests through the grid, graph nodes), its compiled
paths (the grid segment tests, the search loop, the nodes) match their readable references
bit for bit, general polytopes are inflated only when a query comes near them, and far-away
obstacles change nothing about a route."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

from waypoint_mpc.planning import kernels, plan_route
from waypoint_mpc.planning import scene as scene_module
from waypoint_mpc.planning import search as search_module
from waypoint_mpc.planning.geometry import (
    halfspace_vertices,
    inflation_planes,
    segment_polytope_distance,
)
from waypoint_mpc.planning.planner import BOUND_SLACKS, _Planner
from waypoint_mpc.planning.scene import NODE_OFFSET, Scene
from waypoint_mpc.planning.search import (
    lazy_astar,
    lazy_astar_grid,
    relax_offers,
    relax_offers_reference,
)
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.random_worlds import random_world

PAD = 1e-9  # the scene's padding of inflated boxes (scene._BOX_PAD)


# --- worlds -------------------------------------------------------------------------------


def _prism(centre: np.ndarray, radius: float, top: float, sides: int, yaw: float, name: str):
    """A turned prism tapering upwards (a general polytope, not a box) standing on z = 0."""
    angles = yaw + 2.0 * np.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    base = np.column_stack([centre + radius * ring, np.zeros(sides)])
    roof = np.column_stack([centre + 0.6 * radius * ring, np.full(sides, top)])
    return Polytope.from_vertices(np.vstack([base, roof]), name=name)


def city(blocks: int, hulls: int, seed: int = 0) -> tuple[ObstacleSet, EnvironmentBox]:
    """A city of ``blocks`` x ``blocks`` blocks of 8 box buildings (40 m grid, 10 m
    streets, heights 5-45 m) and ``hulls`` turned prisms standing in the streets, plus two
    obstacles far larger than a grid cell (a long low wall and a wide turned slab)."""
    rng = np.random.default_rng(seed)
    lower, upper = [], []
    for bx in range(blocks):
        for by in range(blocks):
            x0, y0 = 40.0 * bx + 5.0, 40.0 * by + 5.0
            for i in range(4):
                for j in range(2):
                    lo = np.array([x0 + 7.5 * i + 0.5, y0 + 15.0 * j + 0.5, 0.0])
                    lower.append(lo)
                    upper.append([lo[0] + 6.5, lo[1] + 14.0, rng.uniform(5.0, 45.0)])
    boxes = ObstacleSet.from_boxes(np.array(lower), np.array(upper), name_prefix="building")
    general = []
    for h in range(hulls):
        street = 40.0 * rng.integers(0, blocks + 1)
        along = rng.uniform(8.0, 32.0) + 40.0 * rng.integers(0, blocks)
        centre = np.array([street, along] if rng.random() < 0.5 else [along, street])
        general.append(
            _prism(
                centre, rng.uniform(1.0, 3.0), rng.uniform(5.0, 25.0), 5, rng.uniform(0, 3), f"p{h}"
            )
        )
    size = 40.0 * blocks
    wall = Polytope.from_box([-15.0, 0.4 * size, 0.0], [size + 15.0, 0.4 * size + 1.0, 3.0], "wall")
    slab = _prism(np.array([0.5 * size, 0.5 * size]), 0.3 * size, 2.0, 4, 0.3, "slab")
    obstacles = ObstacleSet.concatenate([boxes, ObstacleSet.from_polytopes([*general, wall, slab])])
    environment = EnvironmentBox([-20.0, -20.0, 0.0], [size + 20.0, size + 20.0, 50.0])
    return obstacles, environment


def random_scene_world(seed: int) -> tuple[list[Polytope], EnvironmentBox]:
    """A random world of boxes, turned boxes and hulls, with two obstacles spanning many
    grid cells (a plate across the world and a long turned beam)."""
    mission = random_world(seed, size=(100.0, 100.0, 30.0), n_obstacles=(40, 80))
    obstacles = list(mission.obstacles)
    obstacles.append(Polytope.from_box([5.0, 40.0, 0.0], [95.0, 60.0, 1.5], name="plate"))
    beam = np.array([[10.0, 10.0, 0.0], [90.0, 80.0, 0.0], [10.0, 10.0, 4.0], [90.0, 80.0, 4.0]])
    beam = np.vstack([beam, beam + np.array([2.0, -2.0, 0.0])])
    obstacles.append(Polytope.from_vertices(beam, name="beam"))
    return obstacles, mission.environment


class ScanScene:
    """The obstacles inflated one by one and scanned in full: the reference for the
    indexed :class:`Scene` (its support planes, inflated boxes and candidate sets)."""

    def __init__(self, obstacles: list[Polytope], clearance: float) -> None:
        rows, offsets, lo, hi = [], [], [], []
        for obstacle in obstacles:
            planes = inflation_planes(obstacle, clearance)
            A, h = planes.A, planes.b
            rows.append(A)
            offsets.append(h)
            if obstacle.box_bounds is not None:
                lo.append(obstacle.box_bounds[0] - clearance)
                hi.append(obstacle.box_bounds[1] + clearance)
            else:
                vertices = halfspace_vertices(A, h + clearance, obstacle.vertices.mean(axis=0))
                assert vertices is not None
                lo.append(vertices.min(axis=0))
                hi.append(vertices.max(axis=0))
        counts = np.array([a.shape[0] for a in rows], dtype=np.int64)
        self.rows, self.offsets = rows, offsets
        self.A = np.ascontiguousarray(np.vstack(rows))
        self.support = np.concatenate(offsets)
        self.stop = np.cumsum(counts)
        self.start = self.stop - counts
        self.lo = np.ascontiguousarray(np.array(lo) - PAD)
        self.hi = np.ascontiguousarray(np.array(hi) + PAD)
        self.every = np.arange(len(obstacles), dtype=np.int64)

    def near_box(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        inside = np.all(self.lo <= upper, axis=1) & np.all(self.hi >= lower, axis=1)
        return np.flatnonzero(inside)

    def planes(self, radius: float) -> kernels.ObstaclePlanes:
        return kernels.ObstaclePlanes(
            self.A, self.support + radius, self.start, self.stop, self.lo, self.hi
        )

    def hit(self, a: np.ndarray, b: np.ndarray, radius: float) -> int:
        return int(kernels.segment_hit(a, b, self.planes(radius), self.every))

    def entered(self, a: np.ndarray, b: np.ndarray, radius: float) -> list[int]:
        n = len(self.every)
        intervals, hit = np.empty((n, 2)), np.empty(n, dtype=np.int64)
        count = kernels.segment_hits_all(a, b, self.planes(radius), self.every, intervals, hit)
        return hit[:count].tolist()


def _query_boxes(rng: np.random.Generator, environment: EnvironmentBox, n: int):
    """Query boxes from points to half the world, some reaching outside it."""
    lo, hi = np.asarray(environment.lower), np.asarray(environment.upper)
    span = hi - lo
    for _ in range(n):
        centre = lo - 0.1 * span + 1.2 * span * rng.random(3)
        half = span * 10.0 ** rng.uniform(-4.0, -0.3, 3) * (rng.random() < 0.9)
        yield centre - half, centre + half


# --- the index against the scan -----------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("clearance", [0.4, 1.5])
def test_indexed_scene_finds_the_candidates_a_full_scan_finds(seed: int, clearance: float) -> None:
    obstacles, environment = random_scene_world(seed)
    scene = Scene(obstacles, environment, clearance, 2.0, 3)
    scan = ScanScene(obstacles, clearance)
    rng = np.random.default_rng(seed)
    for lower, upper in _query_boxes(rng, environment, 300):
        found = scene.near_box(lower, upper)
        assert found.tolist() == scan.near_box(lower, upper).tolist()
        for k in found.tolist():  # what a candidate carries is the scan's, bit for bit
            rows = slice(scene.start[k], scene.stop[k])
            assert np.array_equal(scene.A[rows], scan.rows[k])
            assert np.array_equal(scene.support[rows], scan.offsets[k])
            assert np.array_equal(scene.lo[k], scan.lo[k])
            assert np.array_equal(scene.hi[k], scan.hi[k])
    assert scene.everything().tolist() == list(range(len(obstacles)))
    assert np.array_equal(scene.lo, scan.lo) and np.array_equal(scene.hi, scan.hi)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_indexed_segment_tests_agree_with_tests_against_every_obstacle(seed: int) -> None:
    obstacles, environment = random_scene_world(seed)
    c = 1.0
    scene = Scene(obstacles, environment, c, 2.0, 3)
    scan = ScanScene(obstacles, c)
    rng = np.random.default_rng(100 + seed)
    lo, hi = np.asarray(environment.lower), np.asarray(environment.upper)
    entered = 0
    for _ in range(300):
        a = lo + (hi - lo) * rng.random(3)
        b = a + rng.normal(0.0, 15.0, 3)
        near = scene.near_box(np.minimum(a, b), np.maximum(a, b))
        for radius in (c, 0.5 * c):
            assert scene.hit(a, b, near, radius) == scan.hit(a, b, radius)
            every = scan.entered(a, b, radius)
            entered += bool(every)
            exact = all(
                segment_polytope_distance(a, b, obstacles[k]).distance >= radius for k in every
            )
            assert scene.clear_exact(a, b, near, radius) == exact
    assert entered > 50  # the segments do meet obstacles


@pytest.mark.parametrize("seed", [0, 1])
def test_graph_nodes_are_those_of_the_scan_and_the_compiled_path_matches_its_reference(
    seed: int,
) -> None:
    obstacles, environment = random_scene_world(seed)
    c = 1.0
    scene = Scene(obstacles, environment, c, 2.0, 3)
    scan = ScanScene(obstacles, c)
    along_edges = 0
    for k in range(len(obstacles)):
        nodes = scene.nodes_of(k)
        polytope = scene.node_polytope(k)
        assert (nodes is None) == (polytope is None)
        if nodes is None or polytope is None:
            continue
        vertices, edge_ends, lengths = polytope
        # Edge lengths as np.linalg.norm gives them (the compiled path takes them in).
        assert lengths.tolist() == [
            float(np.linalg.norm(vertices[j] - vertices[i])) for i, j in edge_ends
        ]
        neighbours = scan.near_box(vertices.min(axis=0), vertices.max(axis=0))
        neighbours = neighbours[neighbours != k]
        points, edges = scene.edge_nodes_reference(vertices, edge_ends, neighbours)
        on_edges = nodes.edge >= 0
        assert np.array_equal(nodes.points[on_edges], points)
        assert np.array_equal(nodes.edge[on_edges], edges)
        along_edges += int(on_edges.sum())
        # Every node keeps outside every other inflated obstacle (by NODE_OFFSET).
        others = np.delete(scan.every, k)
        inside = kernels.points_inside(np.ascontiguousarray(nodes.points), scan.planes(c), others)
        assert not inside.any()
    assert along_edges > 1000
    assert NODE_OFFSET > 0.0


def test_relaxing_offers_compiled_matches_numpy_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    points = rng.uniform(-500.0, 500.0, (5000, 3)) * 10.0 ** rng.uniform(-3, 0, (5000, 1))
    h = np.linalg.norm(points - points[1], axis=1)
    closed = rng.random(5000) < 0.2
    state = {
        "cand": np.where(rng.random(5000) < 0.5, rng.uniform(0.0, 900.0, 5000), np.inf),
        "parent": rng.integers(-1, 5000, 5000),
        "verified": rng.random(5000) < 0.5,
        "key": rng.uniform(0.0, 2000.0, 5000),
    }
    mine = {name: value.copy() for name, value in state.items()}
    for v, g_v in ((3, 0.0), (17, 12.345678), (4000, 333.3)):
        relax_offers_reference(points, v, g_v, h, closed, **state)
        relax_offers(points, v, g_v, h, closed, **mine)
        for name in state:
            assert np.array_equal(state[name], mine[name]), name


# --- segment tests through the grid -------------------------------------------------------


def _segments(
    rng: np.random.Generator, scene: Scene, n: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Segments of every kind the grid traversal must get right, ``n`` of each: random,
    vertical, parallel to x and to y, along cell borders and through cell corners, outside
    the grid's extent and crossing into it, points (a == b), and long ones across the world
    (through its largest obstacles)."""
    x0, y0, cx, cy, nx, ny = scene._index.params
    lo = np.array([x0 - 3.0 * cx, y0 - 3.0 * cy, -5.0])
    hi = np.array([x0 + (nx + 3.0) * cx, y0 + (ny + 3.0) * cy, 55.0])

    def anywhere() -> np.ndarray:
        return lo + (hi - lo) * rng.random(3)

    def border_x() -> float:
        return float(x0 + rng.integers(0, int(nx) + 1) * cx)

    def border_y() -> float:
        return float(y0 + rng.integers(0, int(ny) + 1) * cy)

    out: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(n):
        a = anywhere()
        out.append((a, a + rng.normal(0.0, 30.0, 3)))  # random
        out.append((a, np.array([a[0], a[1], rng.uniform(-5.0, 55.0)])))  # vertical
        b = anywhere()
        out.append((a, np.array([b[0], a[1], b[2]])))  # along x
        out.append((a, np.array([a[0], b[1], b[2]])))  # along y
        x = border_x()
        out.append((np.array([x, a[1], a[2]]), np.array([x, b[1], b[2]])))  # on a border
        y = border_y()
        out.append((np.array([a[0], y, a[2]]), np.array([b[0], y, b[2]])))
        out.append((np.array([x, y, a[2]]), np.array([x, y, b[2]])))  # a vertical on a corner
        k = int(rng.integers(1, 6))  # diagonally through cell corners
        out.append((np.array([x, y, a[2]]), np.array([x + k * cx, y + k * cy, b[2]])))
        out.append((np.array([x0 - 2.0 * cx, a[1], a[2]]), np.array([x0 - cx, b[1], b[2]])))
        out.append((np.array([a[0], y0 + (ny + 1.0) * cy, a[2]]), b))  # outside to anywhere
        out.append((a, a.copy()))  # a point
        out.append((np.array([lo[0], a[1], 2.0]), np.array([hi[0], b[1], 1.0])))  # the width
    return out


def _touches(a: np.ndarray, b: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Does the closed segment's x-y projection meet the closed rectangle ``lower, upper``
    (x-y)? Exact, in rationals (Liang-Barsky)."""
    t0, t1 = Fraction(0), Fraction(1)
    for axis in range(2):
        p, q = Fraction(float(a[axis])), Fraction(float(b[axis]))
        low, high = Fraction(float(lower[axis])), Fraction(float(upper[axis]))
        if p == q:
            if not low <= p <= high:
                return False
            continue
        s0, s1 = sorted(((low - p) / (q - p), (high - p) / (q - p)))
        t0, t1 = max(t0, s0), min(t1, s1)
    return t0 <= t1


def _box_meets(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which boxes (n, 3) the segment's box meets, as the kernels' rejection test decides."""
    return ~np.any((np.maximum(a, b) <= lo) | (np.minimum(a, b) >= hi), axis=1)


def _grid_scene(which: str) -> Scene:
    if which == "city":
        obstacles, environment = city(6, 60)
    else:
        obstacles, environment = random_scene_world(1)
    scene = Scene(obstacles, environment, 1.0, 2.0, 3)
    scene.everything()  # every obstacle prepared: any may be a candidate
    return scene


@pytest.mark.parametrize("which", ["city", "random"])
def test_the_grid_traversal_finds_every_candidate_whose_cells_the_segment_touches(
    which: str,
) -> None:
    """The traversal's obstacles contain every member whose grid box the closed segment's
    projection touches (exactly, in rationals) and whose box its box meets, and nothing
    else; a vertical segment inside a cell visits only that cell."""
    scene = _grid_scene(which)
    grid = scene._index
    n = len(scene.obstacles)
    rng = np.random.default_rng(3)
    out = np.empty(n, dtype=np.int64)
    cx, cy = grid.params[2], grid.params[3]
    touched_total = one_cell = 0
    for a, b in _segments(rng, scene, 25):
        member = rng.random(n) < rng.choice([0.3, 1.0])
        grid_arrays = kernels.GridArrays(grid.params, grid.starts, grid.items, grid.stamps)
        count = kernels.segment_cells(a, b, scene.planes(1.0), member, grid_arrays, out)
        found = out[:count].tolist()
        assert len(set(found)) == count  # each obstacle once
        meets = member & _box_meets(a, b, scene.lo, scene.hi)
        assert set(found) <= set(np.flatnonzero(meets).tolist())
        touched = {
            k for k in np.flatnonzero(meets).tolist()
            if _touches(a, b, grid.lower[k], grid.upper[k])
        }  # fmt: skip
        assert touched <= set(found), (a, b, touched - set(found))
        touched_total += len(touched)
        u, v = (a[0] - grid.params[0]) / cx, (a[1] - grid.params[1]) / cy
        inside = 0 <= u < grid.params[4] and 0 <= v < grid.params[5]
        in_a_cell = inside and min(u % 1, 1 - u % 1, v % 1, 1 - v % 1) > 1e-3
        if a[0] == b[0] and a[1] == b[1] and in_a_cell:  # vertical, away from the borders
            c = int(u) * int(grid.params[5]) + int(v)
            listed = grid.items[grid.starts[c] : grid.starts[c + 1]]
            assert set(found) == {k for k in listed.tolist() if meets[k]}
            one_cell += 1
    assert touched_total > 300 and one_cell > 20  # the segments do cross obstacles' cells


@pytest.mark.parametrize("which", ["city", "random"])
def test_the_grid_segment_tests_answer_what_the_full_scans_answer(which: str) -> None:
    """Through the grid, each test gives the full scan's answer over the same (ascending)
    candidates, bit for bit: the first hit, every hit with its interval and in order, the
    first visible target, the points inside; for small and large candidate sets (the grid
    falls back to the scan where a segment crosses more cells than there are candidates)."""
    scene = _grid_scene(which)
    n = len(scene.obstacles)
    rng = np.random.default_rng(5)
    hits = 0
    segments = _segments(rng, scene, 20)
    for index, (a, b) in enumerate(segments):
        fraction = [0.02, 0.3, 1.0][index % 3]
        candidates = np.flatnonzero(rng.random(n) < fraction).astype(np.int64)
        member = scene.membership(candidates)
        for radius in (scene.clearance, 0.5 * scene.clearance):
            scan = (scene.planes(radius), candidates)
            arrays = scene.segment_arrays(candidates, member, radius)
            first = kernels.segment_hit(a, b, *scan)
            assert kernels.grid_segment_hit(a, b, arrays) == first
            assert kernels.grid_segment_blocked(a, b, arrays) == (first >= 0)
            hits += first >= 0
            m = candidates.shape[0]
            ref_iv, ref_hit = np.empty((m, 2)), np.empty(m, dtype=np.int64)
            iv, hit = np.empty((m, 2)), np.empty(m, dtype=np.int64)
            count = kernels.segment_hits_all(a, b, *scan, ref_iv, ref_hit)
            assert kernels.grid_segment_hits_all(a, b, arrays, iv, hit) == count
            assert np.array_equal(hit[:count], ref_hit[:count])
            assert np.array_equal(iv[:count], ref_iv[:count])
        targets = np.array([q for _, q in segments[index : index + 12]])
        rows = rng.permutation(targets.shape[0]).astype(np.int64)
        arrays = scene.segment_arrays(candidates, member, scene.clearance)
        planes_c = scene.planes(scene.clearance)
        expected = kernels.first_free(a, np.ascontiguousarray(targets[rows]), planes_c, candidates)
        assert kernels.grid_first_free(a, targets, rows, arrays) == expected
        points = np.array([p for p, _ in segments[index : index + 12]] + [a, b])
        inside = kernels.points_inside(points, planes_c, candidates)
        assert np.array_equal(kernels.grid_points_inside(points, arrays), inside)
    assert hits > 40


# --- the compiled search ------------------------------------------------------------------


def _leg_graphs():
    """Leg graphs of the planner, with and without a relaxed waypoint (a special node), in a
    city, and in a closed room (no path)."""
    obstacles, environment = city(6, 60, seed=4)
    roof = obstacles.upper[10]
    inspect = np.array([0.5 * (obstacles.lower[10, 0] + roof[0]), obstacles.lower[10, 1] + 1.0])
    waypoints = np.array(
        [[2.0, 3.0, 25.0], [120.0, 100.0, 12.0], [*inspect, roof[2] + 0.1], [60.0, 230.0, 40.0]]
    )
    scene = Scene(obstacles, environment, 1.1, 2.2, 3)
    planner = _Planner(waypoints, scene, "w")
    assert planner.relax[2] is not None  # the inspection point is relaxed
    for i, slack in ((0, BOUND_SLACKS[0]), (1, BOUND_SLACKS[0]), (2, BOUND_SLACKS[1])):
        straight = float(np.linalg.norm(waypoints[i + 1] - waypoints[i]))
        yield planner._leg_graph(i, max((1 + slack) * straight, straight + 4.4))
    slabs = []
    for axis in range(3):
        for side in (6.0, 13.0):
            lo, hi = np.full(3, 6.0), np.full(3, 14.0)
            lo[axis], hi[axis] = side, side + 1.0
            slabs.append(Polytope.from_box(lo, hi, name=f"slab{axis}{int(side)}"))
    room = Scene(slabs, EnvironmentBox([0.0, 0.0, 0.0], [20.0, 20.0, 20.0]), 0.3, 2.0, 3)
    inside = _Planner(np.array([[10.0, 10.0, 10.0], [2.0, 2.0, 5.0]]), room, "w")
    yield inside._leg_graph(0, math.inf)


def test_the_compiled_search_finds_what_the_reference_search_finds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """lazy_astar_grid (compiled loop, heap, memo of the special edges) and lazy_astar (the
    readable loop) give the same path, cost and closing order on the planner's graphs, in
    both directions; so does the compiled one with a heap barely larger than the graph,
    rebuilt again and again."""
    special = 0
    unreachable = 0
    for graph in _leg_graphs():
        special += graph.special_nodes().shape[0]
        for source, target in ((0, 1), (1, 0)):
            theirs = lazy_astar(graph.points, source, target, graph)
            with monkeypatch.context() as patch:
                patch.setattr(search_module, "_heap_capacity", lambda n: n + 1)
                small = lazy_astar_grid(graph.points, source, target, graph)
            for mine in (lazy_astar_grid(graph.points, source, target, graph), small):
                assert (mine.path is None) == (theirs.path is None)
                if mine.path is not None and theirs.path is not None:
                    assert np.array_equal(mine.path, theirs.path)
                assert mine.cost == theirs.cost
                assert mine.closed == theirs.closed
                assert np.array_equal(mine.reached, theirs.reached)
            unreachable += theirs.path is None
    assert special >= 2 and unreachable == 2


# --- laziness -----------------------------------------------------------------------------


def test_general_polytopes_are_inflated_only_when_a_query_comes_near(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    obstacles, environment = city(6, 60)
    calls: list[str] = []
    original = scene_module.inflation_planes

    def counting(obstacle: Polytope, radius: float) -> tuple[np.ndarray, np.ndarray]:
        calls.append(obstacle.name)
        return original(obstacle, radius)

    monkeypatch.setattr(scene_module, "inflation_planes", counting)
    scene = Scene(obstacles, environment, 1.0, 2.0, 3)
    assert calls == []  # boxes in closed form, hulls bounded without being inflated
    first_hull = int(np.flatnonzero(~obstacles.is_box)[0])
    centre = obstacles.centres[first_hull]
    found = scene.near_box(centre - 0.5, centre + 0.5)
    assert first_hull in found.tolist()
    assert obstacles.names[first_hull] in calls
    assert len(calls) <= 5  # that hull and perhaps a neighbour, not the city's 62


def test_a_plain_list_and_its_obstacle_set_plan_the_same_route() -> None:
    obstacles, environment = city(5, 40, seed=3)
    waypoints = np.array([[0.0, 0.0, 20.0], [160.0, 120.0, 22.0], [200.0, 40.0, 18.0]])
    stacked = plan_route(waypoints, obstacles, environment, 1.1)
    listed = plan_route(waypoints, list(obstacles), environment, 1.1)
    assert np.array_equal(stacked.waypoints, listed.waypoints)
    assert np.array_equal(stacked.leg_distance_m, listed.leg_distance_m)


# --- far obstacles ------------------------------------------------------------------------


def _ellipsoid_box(a: np.ndarray, b: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray]:
    centre, focal = 0.5 * (a + b), float(np.linalg.norm(b - a))
    semi_major = 0.5 * bound
    semi_minor = math.sqrt(max(semi_major**2 - 0.25 * focal**2, 0.0))
    u = (b - a) / focal
    half = np.sqrt(semi_major**2 * u**2 + semi_minor**2 * (1.0 - u**2))
    return centre - half, centre + half


def test_a_city_route_is_the_route_with_far_away_obstacles_removed() -> None:
    """Obstacles outside every leg's first search region (grown by 30 m) are removed: the
    route, its corridors and its figures stay the same bit for bit."""
    obstacles, environment = city(12, 150, seed=5)
    c = 1.1
    waypoints = np.array(
        [[40.0, 40.0, 30.0], [200.0, 160.0, 30.0], [320.0, 120.0, 34.0], [400.0, 240.0, 26.0]]
    )
    route = plan_route(waypoints, obstacles, environment, c)
    assert all(leg.searches == 1 for leg in route.legs) and not all(
        leg.direct for leg in route.legs
    )
    keep = np.zeros(len(obstacles), dtype=bool)
    for a, b in itertools.pairwise(waypoints):
        straight = float(np.linalg.norm(b - a))
        lo, hi = _ellipsoid_box(a, b, max((1.0 + BOUND_SLACKS[0]) * straight, straight + 4 * c))
        lo, hi = lo - 30.0, hi + 30.0
        keep |= np.all(obstacles.lower <= hi, axis=1) & np.all(obstacles.upper >= lo, axis=1)
    kept = [obstacles[k] for k in np.flatnonzero(keep)]
    assert len(kept) < 0.6 * len(obstacles)  # most of the city is far away
    near_only = plan_route(waypoints, kept, environment, c)
    assert np.array_equal(route.waypoints, near_only.waypoints)
    assert route.length_m == near_only.length_m
    assert [leg.graph_nodes for leg in route.legs] == [leg.graph_nodes for leg in near_only.legs]
    assert np.array_equal(route.leg_distance_m, near_only.leg_distance_m)
    assert np.array_equal(route.waypoint_clearance_m, near_only.waypoint_clearance_m)
    for mine, theirs in zip(route.corridors, near_only.corridors, strict=True):
        assert np.array_equal(mine.halfspaces.A, theirs.halfspaces.A)
        assert np.array_equal(mine.halfspaces.b, theirs.halfspaces.b)


def test_inflation_bounds_contain_the_inflated_boxes_of_thin_and_sharp_hulls() -> None:
    rng = np.random.default_rng(11)
    hulls = [
        Polytope.from_vertices(rng.normal(size=(12, 3)) * rng.uniform(0.05, 20.0, 3), f"h{i}")
        for i in range(80)
    ]
    stacked = ObstacleSet.from_polytopes(hulls)
    for c in (0.2, 1.0, 5.0):
        lo, hi, usable = scene_module._inflation_bound(stacked, np.arange(len(hulls)), c)
        scan = ScanScene(hulls, c)
        assert usable.sum() > 60
        assert np.all(lo[usable] <= scan.lo[usable]) and np.all(hi[usable] >= scan.hi[usable])
