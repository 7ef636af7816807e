"""Corridor: one leg's free region, the type the planner builds and the controller flies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world import Corridor, HalfSpaces

EYE = np.eye(3)
BOX = HalfSpaces(np.vstack([EYE, -EYE]), np.array([10.0, 1.0, 3.0, 0.0, 1.0, 0.0]))
"""[0, 10] x [-1, 1] x [0, 3]."""


def test_a_corridor_answers_with_its_halfspaces() -> None:
    leg = Corridor(BOX, [1.0, 0.0, 1.0], [9.0, 0.0, 1.0], 0.5)
    # (1, 0, 1) is 1 m from x = 0, y = +-1 and z = 0: slack 1; (5, 0.75, 1) is 0.25 from y = 1.
    np.testing.assert_allclose(leg.slack([[1.0, 0.0, 1.0], [5.0, 0.75, 1.0]]), [1.0, 0.25])
    np.testing.assert_array_equal(
        leg.contains_points([[5.0, 0.0, 1.0], [11.0, 0.0, 1.0]]), [True, False]
    )
    assert leg.vertices().shape == (8, 3)
    assert not leg.start.flags.writeable and not leg.end.flags.writeable


@pytest.mark.parametrize(
    ("kwargs", "field", "match"),
    [
        ({"halfspaces": (BOX.A, BOX.b)}, "corridor.halfspaces", "must be a HalfSpaces"),
        ({"start": [1.0, 0.0]}, "corridor.start", r"finite point \(x, y, z\)"),
        ({"end": [math.nan, 0.0, 1.0]}, "corridor.end", "finite point"),
        ({"clearance": -0.1}, "corridor.clearance", "distance >= 0"),
        ({"clearance": math.nan}, "corridor.clearance", "distance >= 0"),
    ],
)
def test_a_malformed_corridor_is_refused_naming_the_field(
    kwargs: dict[str, object], field: str, match: str
) -> None:
    given: dict[str, object] = {
        "halfspaces": BOX, "start": [1.0, 0.0, 1.0], "end": [9.0, 0.0, 1.0], "clearance": 0.5,
    }  # fmt: skip
    given.update(kwargs)
    with pytest.raises(GeometryError, match=match) as info:
        Corridor(**given)  # type: ignore[arg-type]
    assert info.value.field == field


def test_a_corridor_without_interior_has_no_vertices() -> None:
    flat = HalfSpaces(np.vstack([EYE, -EYE]), np.array([10.0, 1.0, 0.0, 0.0, 1.0, 0.0]))
    with pytest.raises(GeometryError, match="no interior"):
        Corridor(flat, [1.0, 0.0, 0.0], [9.0, 0.0, 0.0], 0.0).vertices()
