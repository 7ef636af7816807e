"""Drawing moving obstacles (docs/moving.md): their swept paths and poses in ``run.png``,
and their pose at a time as one line trace for ``run.html``'s time slider.

:func:`pose_edges` is the reusable piece for any animation over time (moving obstacles,
other vehicles): the edges of convex shapes at their translations, as one polyline with
NaN breaks, the form a single plotly ``Scatter3d`` or matplotlib ``plot`` takes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.world.motion import MovingObstacle
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

MOVING_COLOUR = "tab:purple"
"""The moving obstacles' colour in ``run.png`` (``#9467bd`` in ``run.html``)."""


def shape_edges(shape: Polytope) -> FloatArray:
    """The edges of ``shape`` (its faces' outlines) as one polyline (m, 3) with NaN rows
    between faces."""
    rows: list[FloatArray] = []
    for face in shape.faces():
        rows.append(np.vstack([face, face[:1]]))
        rows.append(np.full((1, 3), np.nan))
    return np.vstack(rows) if rows else np.zeros((0, 3))


def pose_edges(shapes: Sequence[Polytope], translations: FloatArray) -> FloatArray:
    """Every shape's edges translated by its row of ``translations`` (n, 3), as one
    polyline with NaN breaks (:func:`shape_edges`)."""
    parts = [shape_edges(s) + t for s, t in zip(shapes, translations, strict=True)]
    return np.vstack(parts) if parts else np.zeros((0, 3))


def draw_moving_obstacles(
    ax3d: Any, moving: Sequence[MovingObstacle], times: FloatArray, positions: FloatArray
) -> None:
    """On a matplotlib 3-D axis: each obstacle's reference point's path over ``times``
    (dotted), its pose at the start (faint) and at its closest approach to the vehicle's
    path ``positions`` (solid, the vehicle's position then marked)."""
    for k, obstacle in enumerate(moving):
        track = obstacle.motion.translation(times)
        label = "moving obstacle (start, closest approach)" if k == 0 else None
        ax3d.plot(*track.T, color=MOVING_COLOUR, lw=0.8, ls=":", label=label)
        start = shape_edges(obstacle.shape) + track[0]
        ax3d.plot(*start.T, color=MOVING_COLOUR, lw=0.5, alpha=0.35)
        nearest = int(np.argmin(obstacle.distances(times, positions)))
        closest = shape_edges(obstacle.shape) + track[nearest]
        ax3d.plot(*closest.T, color=MOVING_COLOUR, lw=1.0)
        ax3d.scatter(*positions[nearest], color=MOVING_COLOUR, s=12, depthshade=False)


def moving_frame_trace(go: Any, moving: Sequence[MovingObstacle], t: float) -> Any:
    """The plotly trace of every moving obstacle's pose at ``t`` (one ``Scatter3d``)."""
    translations = np.array([o.translation(t) for o in moving]).reshape(-1, 3)
    edges = pose_edges([o.shape for o in moving], translations)
    return go.Scatter3d(
        x=edges[:, 0], y=edges[:, 1], z=edges[:, 2], mode="lines",
        line={"color": "#9467bd", "width": 4},
    )  # fmt: skip
