"""The figure of a run, ``run.png``, from results only (plotting never runs inside the
simulator): the verdict in the title, the 3-D path with obstacles, numbered waypoints,
collisions and the place where the vehicle stalled, and the commands against their limits.

A world of more than :data:`DRAW_ALL_AT_MOST` obstacles (a city) is drawn near the flight
only: :func:`drawn_obstacles` keeps those whose bounding box comes within a margin of the
flown path or the route (found by the world's spatial index, so the cost follows the
obstacles drawn, not the world), always with the ones the path met, and the figure says how
many it shows. The interactive page (:mod:`~waypoint_mpc.reports.interactive`) draws the
same subset."""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.evaluation.analysis import RunSummary
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.reports.figure_files import save_png
from waypoint_mpc.reports.moving_figure import draw_moving_obstacles
from waypoint_mpc.simulation import SimulationResult
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.motion import MovingObstacle
from waypoint_mpc.world.obstacle_set import as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DRAW_ALL_AT_MOST = 200
"""A world of at most this many obstacles is drawn whole, as it always was; a larger one is
drawn near the flight only (see :func:`drawn_obstacles`)."""

DRAW_MARGIN_M = 10.0
"""[m] in a larger world, the obstacles drawn are those within this distance (or the
controller's perception radius, if larger) of the flown path or the route."""


@dataclass(frozen=True, slots=True)
class DrawnObstacles:
    """The obstacles a run's figures draw.

    Attributes:
        indices: the obstacles drawn, ascending (indices into the world's obstacles).
        total: how many obstacles the world has.
        margin_m: [m] the distance from the path within which obstacles are drawn.
    """

    indices: IntArray
    total: int
    margin_m: float

    @property
    def every(self) -> bool:
        """Every obstacle is drawn (a small world, or all of it near the path)."""
        return int(self.indices.shape[0]) == self.total

    def caption(self) -> str | None:
        """What the figure shows, when it leaves obstacles out; None when it draws all."""
        if self.every:
            return None
        return (
            f"showing {self.indices.shape[0]:,} of {self.total:,} obstacles "
            f"within {self.margin_m:g} m of the path"
        )

    def pick(self, obstacles: Sequence[Polytope]) -> list[Polytope]:
        """The drawn obstacles of ``obstacles`` (the world they were chosen from)."""
        return [obstacles[int(k)] for k in self.indices]


def _path_boxes(paths: Iterable[FloatArray], step: float) -> tuple[FloatArray, FloatArray]:
    """Boxes (m, 3) [m] that together cover the polylines ``paths`` (each (n, 3)), each
    box about ``step`` [m] of path long (long segments are cut into pieces first)."""
    lows: list[FloatArray] = []
    highs: list[FloatArray] = []
    for path in paths:
        pts = np.asarray(path, dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] == 0:
            continue
        if pts.shape[0] == 1:
            lows.append(pts)
            highs.append(pts)
            continue
        a, b = pts[:-1], pts[1:]
        lengths = np.linalg.norm(b - a, axis=1)
        pieces = np.maximum(np.ceil(lengths / step), 1.0).astype(np.int64)
        segment = np.repeat(np.arange(a.shape[0]), pieces)
        first = np.repeat(np.cumsum(pieces) - pieces, pieces)
        t0 = (np.arange(segment.shape[0]) - first) / pieces[segment]
        t1 = t0 + 1.0 / pieces[segment]
        d = (b - a)[segment]
        p0 = a[segment] + t0[:, None] * d
        p1 = a[segment] + t1[:, None] * d
        lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
        along = np.cumsum(lengths[segment] / pieces[segment])
        chunk = np.floor((along - along[0]) / step).astype(np.int64)
        heads = np.flatnonzero(np.concatenate([[True], chunk[1:] != chunk[:-1]]))
        lows.append(np.minimum.reduceat(lo, heads, axis=0))
        highs.append(np.maximum.reduceat(hi, heads, axis=0))
    if not lows:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.vstack(lows), np.vstack(highs)


def drawn_obstacles(
    obstacles: Sequence[Polytope],
    paths: Iterable[FloatArray],
    margin: float = DRAW_MARGIN_M,
    always: Iterable[str] = (),
) -> DrawnObstacles:
    """The obstacles to draw: all of a world of at most :data:`DRAW_ALL_AT_MOST`; of a
    larger one, those whose bounding box comes within ``margin`` [m] of the polylines
    ``paths`` (the flown path, the route; each (n, 3) [m]) and those named in ``always``
    (the ones the path met). The world's spatial index answers the query, so its cost
    follows the obstacles near the path."""
    total = len(obstacles)
    if total <= DRAW_ALL_AT_MOST:
        return DrawnObstacles(np.arange(total, dtype=np.int64), total, float(margin))
    stacked = as_obstacle_set(obstacles)
    lo, hi = _path_boxes(paths, max(0.5 * margin, 1.0))
    queries, near = stacked.grid.near_boxes(lo - margin, hi + margin)
    gap = np.maximum(
        np.maximum(stacked.lower[near] - hi[queries], lo[queries] - stacked.upper[near]), 0.0
    )
    chosen = near[np.linalg.norm(gap, axis=1) <= margin]
    names = set(always)
    if names:
        named = [k for k, name in enumerate(stacked.names) if name in names]
        chosen = np.concatenate([chosen, np.array(named, dtype=np.int64)])
    return DrawnObstacles(np.unique(chosen).astype(np.int64), total, float(margin))


def collided_names(summary: RunSummary | None) -> list[str]:
    """The names of the obstacles the run's path met (none without a summary)."""
    if summary is None:
        return []
    return [report.name for report in summary.obstacles if report.collided]


def draw_margin(perception_radius: float) -> float:
    """[m] :data:`DRAW_MARGIN_M`, or the perception radius [m] if larger."""
    radius = float(perception_radius)
    return max(DRAW_MARGIN_M, radius) if math.isfinite(radius) else DRAW_MARGIN_M


def _inside_mask(result: SimulationResult, obstacles: Sequence[Polytope]) -> np.ndarray:
    pts = result.path_positions
    mask = np.zeros(len(pts), dtype=bool)
    for o in obstacles:
        mask |= (pts @ o.normals.T - o.offsets).max(axis=1) <= 0.0
    return mask


def _draw_corridor(ax3d: Any, corridor: HalfSpaces) -> None:
    """One corridor ``A x <= b`` as a faint convex solid (skipped if it has no interior)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from scipy.spatial import ConvexHull

    vertices = corridor.vertices()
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
    corridors: Sequence[HalfSpaces] = (),
    perception_radius: float = 0.0,
    moving: Sequence[MovingObstacle] = (),
) -> Path:
    """Write :func:`build_run_png` as a PNG to ``path``, drawn on this thread's reused
    figure of that height (the file a new figure writes)."""
    fig = build_run_png(
        result,
        mission,
        obstacles,
        acceleration_box,
        title,
        summary,
        corridors,
        perception_radius,
        moving,
        reuse=True,
    )
    return save_png(fig, path, dpi=110)


def _draw_path(ax3d: Any, result: SimulationResult, obstacles: Sequence[Polytope]) -> None:
    """The obstacles as faint solids, and the path: red inside an obstacle, with a cross
    where it enters one."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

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


def _draw_route(
    ax3d: Any,
    route: FloatArray,
    summary: RunSummary | None,
    corridors: Sequence[HalfSpaces],
) -> FloatArray:
    """The route: a planned one dashed with its via-points, the user's legs dotted and the
    ``corridors`` as faint solids; else the reference polyline. The user's waypoints (m, 3),
    numbered."""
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
        for corridor in corridors:
            _draw_corridor(ax3d, corridor)
    else:
        ax3d.plot(*w.T, "k--", lw=0.8, label="reference polyline")
    for i, point in enumerate(w):
        ax3d.text(*point, f" {_waypoint_label(i, len(w))}", fontsize=8, zorder=7)
    return w


def _draw_waypoint_marks(ax3d: Any, w: FloatArray, summary: RunSummary | None) -> None:
    """Start, end, a stalled vehicle's resting place and the waypoints, marked."""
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


def _fit_scene(
    ax3d: Any, pts: FloatArray, route: FloatArray, obstacles: Sequence[Polytope]
) -> None:
    """Equal axes around everything drawn (the ground kept in view), labelled in metres."""
    everything = np.vstack([pts, route, *[o.vertices for o in obstacles]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1.0)
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(max(centre[2] - half, lo[2] - 0.5), centre[2] + half)
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")


def _add_legend(ax3d: Any, caption: str | None) -> None:
    """The scene's legend, with a line for the obstacles shown when not all are."""
    from matplotlib.patches import Patch

    handles, labels = ax3d.get_legend_handles_labels()
    if caption is not None:  # the obstacles' own legend line says which are shown
        handles.append(
            Patch(facecolor="tab:gray", edgecolor="k", alpha=0.25, linewidth=0.5, label=caption)
        )
        labels.append(caption)
    ax3d.legend(handles, labels, loc="upper left", fontsize=8)


# The figure's fixed layout [in] (a layout engine costs more than the drawing, and these
# panels never change shape): the scene on the left, the time panels stacked on the right,
# each panel the height the constrained layout used to give the three command panels.
_WIDTH_IN = 14.0
_MARGIN_IN = 0.46  # below the lowest panel (its time axis' label) and the figure's edge
_TOP_IN = 0.52  # above the highest panel: its title and the verdict
_PANEL_IN = 1.96
_GAP_IN = 0.32  # between two command panels (tick labels only)
_TITLED_GAP_IN = 0.78  # above a panel with a title, under one with a time axis label


def _layout(rows: int) -> tuple[float, tuple[float, float, float, float], list[Any]]:
    """The figure's height [in], the scene's rectangle and those of the ``rows`` time
    panels, as fractions of the figure (``Figure.add_axes``), top panel first."""
    gaps = [_GAP_IN, _GAP_IN] + [_TITLED_GAP_IN] * (rows - 3)
    height = _MARGIN_IN + _TOP_IN + rows * _PANEL_IN + sum(gaps[: rows - 1])
    panels = []
    top = height - _TOP_IN
    for i in range(rows):
        bottom = top - _PANEL_IN
        panels.append((8.12 / _WIDTH_IN, bottom / height, 5.84 / _WIDTH_IN, _PANEL_IN / height))
        top = bottom - (gaps[i] if i < rows - 1 else 0.0)
    scene = (
        0.43 / _WIDTH_IN,
        _MARGIN_IN / height,
        6.51 / _WIDTH_IN,
        1 - (_MARGIN_IN + _TOP_IN) / height,
    )
    return height, scene, panels


def _draw_commands(
    axes: Sequence[Any], result: SimulationResult, acceleration_box: AccelerationBox
) -> None:
    """The commanded acceleration per axis against its limits, over time."""
    t = result.times[:-1]
    lows, highs = acceleration_box.sample_limits(result.accelerations)
    for i, axis in enumerate("xyz"):
        ax = axes[i]
        ax.step(
            t, result.accelerations[:, i], where="post", color="tab:blue", lw=1.0, label=f"u_{axis}"
        )
        if acceleration_box.pyramid and i < 2 and len(t):
            # The tilt pyramid's bound moves with u_z (docs/method.md §8.2).
            ax.step(t, lows[:, i], where="post", color="tab:red", ls="--", lw=0.8, label="limits")
            ax.step(t, highs[:, i], where="post", color="tab:red", ls="--", lw=0.8)
        else:
            ax.axhline(acceleration_box.lower[i], color="tab:red", ls="--", lw=0.8, label="limits")
            ax.axhline(acceleration_box.upper[i], color="tab:red", ls="--", lw=0.8)
        ax.set_ylabel(f"u_{axis} [m/s²]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
            ax.set_title("commanded acceleration (gravity included)")
    ax.set_xlabel("time [s]")


def _panel_rows(result: SimulationResult) -> int:
    """Time panels: the three commands, then the estimate's and the wind's when there are."""
    return 3 + int(result.estimation is not None) + int("wind" in result.channels)


def _new_figure(rows: int) -> Any:
    """An empty ``run.png`` figure of ``rows`` time panels: the scene's 3-D axes first,
    then the panels top to bottom (``fig.axes`` in that order, the order they are drawn)."""
    from matplotlib.figure import Figure

    height, scene, panels = _layout(rows)
    fig = Figure(figsize=(_WIDTH_IN, height))
    fig.add_axes(scene, projection="3d")
    for rect in panels:
        fig.add_axes(rect)
    return fig


_FIGURES = threading.local()
"""This thread's ``run.png`` figures by panel count (:func:`_reused_figure`)."""


def _reused_figure(rows: int) -> Any:
    """This thread's figure of ``rows`` panels, emptied of what the last run drew in it.

    Making a figure's axes and their ticks costs about as much as drawing it, and every
    ``run.png`` of one height has the same axes at the same places: so each thread keeps
    one figure per height and takes out every artist a run added (lines, collections,
    texts, legends, titles), keeping the axes and their ticks. The axes are put back as a
    new one starts: data limits empty, autoscaling on, so the 2-D panels' limits come from
    the new run's data as on a new figure (the scene's limits are always set explicitly).
    tests/test_run_figure.py checks that a figure drawn after another run writes the
    pixels a new figure writes."""
    figures: dict[int, Any] = _FIGURES.__dict__.setdefault("by_rows", {})
    fig = figures.get(rows)
    if fig is None:
        fig = figures[rows] = _new_figure(rows)
        return fig
    from matplotlib.transforms import Bbox

    for ax in fig.axes:
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts, *ax.images]:
            artist.remove()
        if ax.legend_ is not None:
            ax.legend_.remove()
        for title in (ax.title, ax._left_title, ax._right_title):
            title.set_text("")
        for axis in ax._axis_map.values():
            axis.label.set_text("")
        ax.dataLim.set_points(Bbox.null().get_points())
        ax.ignore_existing_data_limits = True
        ax.set_autoscale_on(True)
    if fig._suptitle is not None:
        fig._suptitle.remove()
        fig._suptitle = None
    return fig


def build_run_png(
    result: SimulationResult,
    mission: Mission,
    obstacles: Sequence[Polytope],
    acceleration_box: AccelerationBox,
    title: str,
    summary: RunSummary | None = None,
    corridors: Sequence[HalfSpaces] = (),
    perception_radius: float = 0.0,
    moving: Sequence[MovingObstacle] = (),
    *,
    reuse: bool = False,
) -> Any:
    """The run's matplotlib ``Figure``: the 3-D path with obstacles and numbered waypoints
    (start and end marked), and the commands per axis against their limits. The path is
    drawn red where it is inside an obstacle, with a cross where it enters one; with
    ``summary``, the title states the verdict and a stalled vehicle's resting place is
    marked. A planned route (``summary.planning``) is drawn dashed with its via-points,
    the user's own legs dotted, and ``corridors`` (``A x <= b`` per route leg) as faint
    solids. A large world is drawn near the flight only (:func:`drawn_obstacles`, within
    :func:`draw_margin` of ``perception_radius`` [m]), and a legend line says how many
    obstacles it shows. Built without pyplot, so nothing global is left open.
    A run with wind adds a panel of the wind at the vehicle; ``moving`` obstacles are drawn
    with their swept paths (``reports.moving_figure``). With ``reuse``, drawn on this
    thread's figure of that height (:func:`_reused_figure`), which the next such call
    empties: write it before then.
    """
    rows = _panel_rows(result)
    fig = _reused_figure(rows) if reuse else _new_figure(rows)
    drawn = drawn_obstacles(
        obstacles,
        (result.path_positions, mission.waypoints),
        draw_margin(perception_radius),
        collided_names(summary),
    )
    if not drawn.every:
        obstacles = drawn.pick(obstacles)
    sensed = result.estimation is not None  # a panel: the estimate against the truth
    wind = "wind" in result.channels  # a panel: the wind at the vehicle
    height = fig.get_figheight()
    ax3d, *panels = fig.axes
    _draw_path(ax3d, result, obstacles)
    if moving:
        draw_moving_obstacles(ax3d, moving, result.path_times, result.path_positions)
    if sensed:
        _draw_estimated_path(ax3d, result)
    w = _draw_route(ax3d, mission.waypoints, summary, corridors)
    _draw_waypoint_marks(ax3d, w, summary)
    _fit_scene(ax3d, result.path_positions, mission.waypoints, obstacles)
    _add_legend(ax3d, drawn.caption())
    ax3d.set_title(drawable(title))
    if summary is not None:
        fig.suptitle(
            drawable(("" if summary.passed else "FAILED: ") + summary.verdict_message),
            color="tab:green" if summary.passed else "tab:red",
            fontsize=13,
            fontweight="bold",
            y=1.0 - 0.08 / height,  # [in] from the top, whatever the height
        )

    _draw_commands(panels, result, acceleration_box)
    if sensed:
        _draw_estimation_error(panels[3], result)
    if wind:
        _draw_wind(panels[3 + int(sensed)], result)
    return fig


# --- the estimate against the truth (sensed runs, docs/method.md §13) -----------------------


def _draw_estimated_path(ax3d: Any, result: SimulationResult) -> None:
    """The positions the controller was given, dotted over the true path."""
    e = result.estimation
    assert e is not None
    ax3d.plot(*e.positions.T, color="tab:orange", lw=1.0, ls=":", label="estimate")


def _draw_estimation_error(ax: Any, result: SimulationResult) -> None:
    """Distance from the truth of the estimate the controller was given and of the last
    GNSS fix delivered, over time."""
    e = result.estimation
    assert e is not None
    K = result.n_steps
    t, truth = result.times[:K], result.positions[:K]
    ax.plot(
        t,
        np.linalg.norm(e.gnss_positions - truth, axis=1),
        color="tab:gray",
        lw=0.6,
        label="last GNSS fix",
    )
    ax.plot(
        t,
        np.linalg.norm(e.positions - truth, axis=1),
        color="tab:orange",
        lw=1.2,
        label=f"estimate ({e.estimator})",
    )
    ax.set_ylabel("error [m]")
    ax.set_xlabel("time [s]")
    ax.set_title("position against the truth")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


def _draw_wind(ax: Any, result: SimulationResult) -> None:
    """The wind at the vehicle per axis over time (a run with a ``wind`` section)."""
    t = result.path_times[1:]
    wind = result.channels["wind"]
    for i, (axis, colour) in enumerate(
        zip("xyz", ("tab:blue", "tab:orange", "tab:green"), strict=True)
    ):
        ax.plot(t, wind[:, i], color=colour, lw=0.8, label=f"w_{axis}")
    ax.set_ylabel("wind [m/s]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncols=3)
    ax.set_title("wind at the vehicle (ground frame)")
