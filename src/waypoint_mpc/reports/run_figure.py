"""The figure of a run, ``run.png``, from results only (plotting never runs inside the
simulator): the verdict in the title, the 3-D path with obstacles, numbered waypoints,
collisions and the place where the vehicle stalled, and the commands against their limits."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.evaluation.analysis import RunSummary
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.planning.geometry import halfspace_vertices
from waypoint_mpc.simulation import SimulationResult
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


def _inside_mask(result: SimulationResult, obstacles: Sequence[Polytope]) -> np.ndarray:
    pts = result.path_positions
    mask = np.zeros(len(pts), dtype=bool)
    for o in obstacles:
        mask |= (pts @ o.normals.T - o.offsets).max(axis=1) <= 0.0
    return mask


def _draw_corridor(ax3d: Any, A: FloatArray, b: FloatArray) -> None:
    """One corridor ``A x <= b`` as a faint convex solid (skipped if it has no interior)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from scipy.spatial import ConvexHull

    vertices = halfspace_vertices(np.asarray(A), np.asarray(b))
    if vertices is None or len(vertices) < 4:
        return
    hull = ConvexHull(vertices)
    ax3d.add_collection3d(
        Poly3DCollection(
            vertices[hull.simplices], facecolor="tab:green", edgecolor="none", alpha=0.04
        )
    )


def _entries(inside: np.ndarray) -> np.ndarray:
    """Indices where the path goes from outside to inside (the first sample included)."""
    return np.flatnonzero(inside & ~np.concatenate([[False], inside[:-1]]))


@functools.cache
def _font_charmap() -> frozenset[int]:
    """The code points the figure's font (matplotlib's default sans-serif, DejaVu Sans
    unless configured otherwise) has glyphs for."""
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    path = font_manager.findfont(font_manager.FontProperties(), fallback_to_default=True)
    return frozenset(FT2Font(path).get_charmap())


def drawable(text: str) -> str:
    """``text`` as the figure can draw it: a character its font lacks (CJK, emoji, ...)
    becomes ``?``, rather than a blank box and a "Glyph missing" warning, and ``$`` is
    escaped so that a name is never read as mathtext."""
    charmap = _font_charmap()
    out = [c if ord(c) in charmap or c in "\n\t" else "?" for c in text]
    return "".join(out).replace("$", r"\$")


def _waypoint_label(index: int, total: int) -> str:
    if index == 0:
        return "1 start"
    return f"{total} end" if index == total - 1 else str(index + 1)


def run_figure(
    result: SimulationResult,
    mission: Mission,
    obstacles: Sequence[Polytope],
    acceleration_box: AccelerationBox,
    title: str,
    path: Path,
    summary: RunSummary | None = None,
    corridors: Sequence[tuple[FloatArray, FloatArray]] = (),
) -> Path:
    """Write :func:`build_run_figure` as a PNG to ``path``."""
    fig = build_run_figure(result, mission, obstacles, acceleration_box, title, summary, corridors)
    fig.savefig(path, dpi=110)
    return path


def build_run_figure(
    result: SimulationResult,
    mission: Mission,
    obstacles: Sequence[Polytope],
    acceleration_box: AccelerationBox,
    title: str,
    summary: RunSummary | None = None,
    corridors: Sequence[tuple[FloatArray, FloatArray]] = (),
) -> Any:
    """The run's matplotlib ``Figure``: the 3-D path with obstacles and numbered waypoints
    (start and end marked), and the commands per axis against their limits. The path is
    drawn red where it is inside an obstacle, with a cross where it enters one; with
    ``summary``, the title states the verdict and a stalled vehicle's resting place is
    marked. A planned route (``summary.planning``) is drawn dashed with its via-points,
    the user's own legs dotted, and ``corridors`` (``A x <= b`` per route leg) as faint
    solids. Built without pyplot, so nothing global is left open."""
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=(14, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.25, 1.0])
    ax3d = fig.add_subplot(grid[:, 0], projection="3d")
    for o in obstacles:
        ax3d.add_collection3d(
            Poly3DCollection(
                o.faces(), facecolor="tab:gray", edgecolor="k", alpha=0.25, linewidths=0.5
            )
        )
    pts = result.path_positions
    inside = _inside_mask(result, obstacles)
    ax3d.plot(*pts.T, color="tab:blue", lw=1.4, label="path")
    if inside.any():
        ax3d.plot(
            *np.where(inside[:, None], pts, np.nan).T,
            color="tab:red",
            lw=2.5,
            label="inside an obstacle",
        )
        entries = pts[_entries(inside)]
        ax3d.scatter(
            *entries.T,
            marker="X",
            s=70,
            color="tab:red",
            edgecolor="k",
            depthshade=False,
            label="collision",
            zorder=6,
        )
    route = mission.waypoints
    planned = summary is not None and summary.planning is not None
    rows = summary.planning.user_waypoints if planned else list(range(len(route)))  # type: ignore[union-attr]
    w = route[rows]
    if planned:
        ax3d.plot(*w.T, color="0.5", ls=":", lw=0.8, label="user's legs")
        ax3d.plot(*route.T, "k--", lw=0.9, label="planned route")
        via = np.delete(route, rows, axis=0)
        if len(via):
            ax3d.scatter(
                *via.T, marker="D", s=18, color="0.3", depthshade=False, label="via-points"
            )
        for A, b in corridors:
            _draw_corridor(ax3d, A, b)
    else:
        ax3d.plot(*w.T, "k--", lw=0.8, label="reference polyline")
    for i, point in enumerate(w):
        ax3d.text(*point, f" {_waypoint_label(i, len(w))}", fontsize=8, zorder=7)
    ax3d.scatter(
        *w[0],
        marker="o",
        s=60,
        color="tab:green",
        edgecolor="k",
        depthshade=False,
        label="start",
        zorder=6,
    )
    ax3d.scatter(
        *w[-1],
        marker="s",
        s=60,
        color="tab:purple",
        edgecolor="k",
        depthshade=False,
        label="end",
        zorder=6,
    )
    if summary is not None and summary.stall is not None:
        stall = summary.stall
        ax3d.scatter(
            *stall.position,
            marker="o",
            s=160,
            facecolor="none",
            edgecolor="tab:red",
            linewidths=2.0,
            depthshade=False,
            zorder=7,
            label=f"stalled {stall.duration_s:.0f} s",
        )
    ax3d.scatter(
        *w.T,
        marker="*",
        s=90,
        color="gold",
        edgecolor="k",
        depthshade=False,
        label="waypoints",
        zorder=5,
    )
    everything = np.vstack([pts, route, *[o.vertices for o in obstacles]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1.0)
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(max(centre[2] - half, lo[2] - 0.5), centre[2] + half)
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")
    ax3d.legend(loc="upper left", fontsize=8)
    ax3d.set_title(drawable(title))
    if summary is not None:
        fig.suptitle(
            drawable(("" if summary.passed else "FAILED: ") + summary.verdict_message),
            color="tab:green" if summary.passed else "tab:red",
            fontsize=13,
            fontweight="bold",
        )

    t = result.times[:-1]
    for i, axis in enumerate("xyz"):
        ax = fig.add_subplot(grid[i, 1])
        ax.step(
            t, result.accelerations[:, i], where="post", color="tab:blue", lw=1.0, label=f"u_{axis}"
        )
        ax.axhline(acceleration_box.lower[i], color="tab:red", ls="--", lw=0.8, label="limits")
        ax.axhline(acceleration_box.upper[i], color="tab:red", ls="--", lw=0.8)
        ax.set_ylabel(f"u_{axis} [m/s²]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
            ax.set_title("commanded acceleration (gravity included)")
    ax.set_xlabel("time [s]")
    return fig
