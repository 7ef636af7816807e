"""The opening nodes' edge samples (planning.openings) through the compiled kernel: the same
points, bit for bit, as the readable reference, on every pair polytope of a random world of
boxes, turned boxes and hulls and of a world of touching boxes (a map's merged voxels)."""

from __future__ import annotations

import numpy as np

from test_city_scale_planning import random_scene_world
from waypoint_mpc.planning.openings import pair_polytope
from waypoint_mpc.planning.scene import Scene
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope


def _pairs_match(scene: Scene, n: int) -> tuple[int, int]:
    """Compare both paths on the pair polytopes of the first ``n`` obstacles and their
    neighbours (as opening_nodes pairs them); returns (pairs, box pairs) compared."""
    pairs = box_pairs = 0
    for j in range(n):
        near = scene.near_box(scene.obstacles.lower[j] - 3.0, scene.obstacles.upper[j] + 3.0)
        for k in near[near > j].tolist():
            pair = pair_polytope(scene, j, k)
            if pair is None:
                continue
            vertices, edge_ends = pair
            neighbours = scene.near_box(vertices.min(axis=0), vertices.max(axis=0))
            boxes = bool(scene.obstacles.is_box[j] and scene.obstacles.is_box[k])
            fast = scene.edge_nodes(vertices, edge_ends, neighbours, axis_aligned=boxes)
            slow = scene.edge_nodes_reference(vertices, edge_ends, neighbours)
            assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
            pairs += 1
            box_pairs += boxes
    return pairs, box_pairs


def test_random_worlds_pair_polytopes_sample_alike() -> None:
    obstacles, environment = random_scene_world(0)
    scene = Scene(obstacles, environment, 1.0, 2.0, 3)
    pairs, box_pairs = _pairs_match(scene, 25)
    assert pairs > 20 and 0 < box_pairs < pairs  # boxes and hulls both met


def test_a_maps_touching_boxes_sample_alike() -> None:
    # A wall of 0.5 m voxels merged block by block: boxes that touch, as the map hands them.
    h = 0.5
    lows = [np.array([6.0, -15.0 + 8 * h * i, 0.0]) for i in range(6)]
    boxes = [Polytope.from_box(lo, lo + np.array([3 * h, 8 * h, 16 * h])) for lo in lows]
    boxes.append(Polytope.from_box([12.0, -9.0, 0.0], [13.5, 15.0, 8.0]))
    environment = EnvironmentBox(np.array([-3.0, -15.0, 0.0]), np.array([39.0, 15.0, 8.0]))
    scene = Scene(boxes, environment, 1.2, 2.4, 3)
    pairs, box_pairs = _pairs_match(scene, len(boxes))
    assert pairs == box_pairs >= 5
