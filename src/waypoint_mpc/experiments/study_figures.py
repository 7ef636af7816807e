"""Figures of the study (docs/scenarios.md), from the runs' records only, each as PNG and SVG.

- ``a1-xy``: sequence A1 in x-y, one panel per run, rows = speeds, columns = radii;
- ``a2-xz``: sequence A2 likewise in x-z;
- ``b-paths-3d``: scenario B in 3-D, one panel per run;
- ``b-commands``: B's commanded accelerations per axis, the runs overlaid, with the limits;
- ``b-command-difference``: the per-axis difference between the two B runs' commands.

Every path is drawn thin and blue outside the obstacles and thick and red inside them
(:func:`split_path`, containment tested on the plant's dense path with each polytope).
Figures are drawn on matplotlib ``Figure`` objects with the Agg canvas (no pyplot state),
so they can be drawn in worker processes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.experiments.study_runs import Family, RunRecord
from waypoint_mpc.reports.figure_files import save_png_and_svg
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

FIGURE_CAPTIONS: dict[str, tuple[str, str]] = {
    "a1-xy": (
        "Family A, sequence A1: x-y projections",
        "One panel per run: rows are the reference speeds v, columns the perception radii β "
        "(β = 0: avoidance off). Grey: the obstacle's projection; dashed: the reference "
        "polyline; stars: the waypoints; blue: the flown path (plant's dense path), red and "
        "thick where it is inside the obstacle. The note in each panel gives the time inside "
        "and the deepest penetration, or the minimum clearance.",
    ),
    "a2-xz": (
        "Family A, sequence A2: x-z projections",
        "As for A1, projected on the x-z plane (the top face of the obstacle is at z = 10 m).",
    ),
    "b-paths-3d": (
        "Scenario B: 3-D paths",
        "The roof-inspection mission with avoidance off (β = 0) and on (β = 1.5 m); the path "
        "is red and thick where it is inside a building.",
    ),
    "b-commands": (
        "Scenario B: commanded accelerations",
        "The three components of the commanded acceleration u (gravity included, so hover is "
        "u = 0) over time for both runs, with the acceleration box's limits (dashed red).",
    ),
    "b-command-difference": (
        "Scenario B: difference between the two runs' commands",
        "u(β = 1.5 m) \N{MINUS SIGN} u(β = 0) per axis. Both runs sample their commands at "
        "the same controller instants t = kT from t = 0 (same T, same start at w1), so they are "
        "compared at those instants (zero-order hold, the command's own interpolation, were "
        "the periods different) up to the end of the shorter run; nothing is compared after "
        "it. The alignment is by time, not by progress along the mission: where one run "
        "runs slightly ahead, a command switch shows as a pair of opposite spikes. RMS and "
        "largest |difference| per axis are noted in each panel.",
    ),
}
"""Title and caption of each figure, by file stem (``REPORT.md`` uses them)."""

OUTSIDE_STYLE: dict[str, Any] = {"color": "tab:blue", "lw": 1.3}
INSIDE_STYLE: dict[str, Any] = {"color": "tab:red", "lw": 3.0}
REFERENCE_STYLE: dict[str, Any] = {"color": "k", "ls": "--", "lw": 0.9}
WAYPOINT_STYLE: dict[str, Any] = {
    "marker": "*",
    "s": 110,
    "color": "gold",
    "edgecolor": "k",
    "linewidths": 0.6,
    "zorder": 5,
}
OBSTACLE_STYLE: dict[str, Any] = {"facecolor": "0.75", "edgecolor": "0.25", "alpha": 0.6}
RUN_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
DPI = 110


# --- the path split ------------------------------------------------------------------------


def inside_mask(points: FloatArray, obstacles: Sequence[Polytope]) -> NDArray[np.bool_]:
    """Which of ``points`` (L, 3) [m] lie inside (or on) any obstacle, (L,)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    mask = np.zeros(len(pts), dtype=bool)
    for o in obstacles:
        mask |= (pts @ o.normals.T - o.offsets).max(axis=1) <= 0.0
    return mask


def _boundary_crossing(outside: FloatArray, inside: FloatArray, obstacle: Polytope) -> FloatArray:
    """Where the segment from ``outside`` to ``inside`` (a point of ``obstacle``) enters it.

    Convexity: the segment is inside from the last face plane it crosses on, at
    ``t = max_s sd_s(a) / (sd_s(a) - sd_s(b))`` over the faces ``a`` is outside of.
    """
    sa = obstacle.normals @ outside - obstacle.offsets
    sb = obstacle.normals @ inside - obstacle.offsets
    crossed = sa > 0.0
    t = float(np.max(sa[crossed] / (sa[crossed] - sb[crossed]))) if crossed.any() else 0.0
    return np.asarray(outside + t * (inside - outside), dtype=float)


@dataclass(frozen=True, slots=True)
class PathPieces:
    """A path cut where it enters and leaves obstacles: ``outside`` and ``inside`` pieces,
    each a polyline (n_i, 3) [m]; consecutive pieces share the boundary point between them."""

    outside: tuple[FloatArray, ...]
    inside: tuple[FloatArray, ...]


def split_path(points: FloatArray, obstacles: Sequence[Polytope]) -> PathPieces:
    """Cut ``points`` (L, 3) [m] into runs of samples outside / inside the obstacles.

    A piece ends, and the next begins, at the point where the straight segment between the
    last sample on one side and the first on the other crosses the obstacle's boundary
    (exact for straight segments), so inside pieces start and end on a face. (A segment
    whose two samples are both outside but which clips a corner between them is not cut;
    at the study's 100 Hz dense path that is a few centimetres at most. Collisions in the
    table are judged segment by segment, see ``analysis``.)
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if len(pts) == 0:
        return PathPieces((), ())
    mask = inside_mask(pts, obstacles)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(mask)) + 1])
    ends = np.concatenate([starts[1:], [len(pts)]])
    pieces: list[list[FloatArray]] = [list(pts[s:e]) for s, e in zip(starts, ends, strict=True)]
    for k, s in enumerate(starts[1:], start=1):
        a, b = pts[s - 1], pts[s]
        if mask[s]:  # entering at sample s
            obstacle = next(o for o in obstacles if o.contains(b))
            point = _boundary_crossing(a, b, obstacle)
        else:  # leaving: the crossing seen from outside, backwards
            obstacle = next(o for o in obstacles if o.contains(a))
            point = _boundary_crossing(b, a, obstacle)
        pieces[k - 1].append(point)
        pieces[k].insert(0, point)
    arrays = [np.array(p) for p in pieces]
    inside = tuple(arr for arr, s in zip(arrays, starts, strict=True) if mask[s])
    outside = tuple(arr for arr, s in zip(arrays, starts, strict=True) if not mask[s])
    return PathPieces(outside=outside, inside=inside)


# --- helpers ------------------------------------------------------------------------------


def _new_figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, folder: Path, stem: str) -> list[Path]:
    import matplotlib

    png, svg = folder / f"{stem}.png", folder / f"{stem}.svg"
    # No date and fixed element ids in the SVG, so the same results give the same file;
    # one layout for both files (a layout costs about as much as a drawing).
    with matplotlib.rc_context({"svg.hashsalt": "waypoint-mpc"}):
        save_png_and_svg(fig, png, svg, DPI, metadata={"Date": None})
    return [png, svg]


def _beta_label(beta: float) -> str:
    return "β = 0 (avoidance off)" if beta == 0 else f"β = {beta:g} m"


def _outcome_note(summary: dict[str, Any]) -> tuple[str, str]:
    """A one-line verdict for a panel and its colour."""
    if summary["collided"]:
        inside, depth = summary["time_inside_s"], summary["max_penetration_m"]
        return f"inside {inside:.2f} s, deepest {depth:.2f} m", "tab:red"
    clearance = summary["min_clearance_m"]
    text = "clear" if clearance is None else f"clear, min {clearance:.2f} m"
    if summary["exit_status"] != "completed":
        text += f" ({summary['exit_status']})"
    return text, "darkgreen"


def _projection(obstacle: Polytope, axes: tuple[int, int]) -> FloatArray:
    """The obstacle's projection on a coordinate plane: a convex polygon (n, 2), in order."""
    from scipy.spatial import ConvexHull

    flat = obstacle.vertices[:, list(axes)]
    hull = ConvexHull(flat)
    return np.asarray(flat[hull.vertices], dtype=float)


def _legend_handles() -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [
        Line2D([], [], **OUTSIDE_STYLE, label="flown path"),
        Line2D([], [], **INSIDE_STYLE, label="path inside an obstacle"),
        Line2D([], [], **REFERENCE_STYLE, label="reference polyline"),
        Line2D(
            [],
            [],
            marker="*",
            ls="none",
            markersize=12,
            markerfacecolor="gold",
            markeredgecolor="k",
            label="waypoints",
        ),
        Patch(**OBSTACLE_STYLE, label="obstacle"),
    ]


# --- family A ------------------------------------------------------------------------------


def family_grid_figure(
    records: Sequence[RunRecord], axes: tuple[int, int], folder: Path, stem: str
) -> list[Path]:
    """One family's runs as a grid of planar projections on coordinates ``axes``
    (``(0, 1)`` = x-y, ``(0, 2)`` = x-z): rows = speeds, columns = perception radii."""
    from matplotlib.patches import Polygon

    speeds = sorted({r.run.speed for r in records})
    radii = sorted({r.run.perception_radius for r in records})
    by_cell = {(r.run.speed, r.run.perception_radius): r for r in records}
    i, j = axes
    names = "xyz"
    # Zoom on where the vehicle flies (path and waypoints), a margin around it, so the
    # obstacle face it meets is seen up close; the obstacle may extend beyond the panel.
    flown = np.vstack([np.vstack([r.path_positions, r.waypoints]) for r in records])
    lo, hi = flown.min(axis=0), flown.max(axis=0)
    margin = 0.12 * float(max(hi[i] - lo[i], hi[j] - lo[j])) + 0.5
    xlim = (lo[i] - margin, hi[i] + margin)
    ylim = (lo[j] - margin, hi[j] + margin)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    panel_w = 4.2
    fig = _new_figure(panel_w * len(radii) + 0.4, panel_w * aspect * len(speeds) + 1.6)
    grid = fig.subplots(len(speeds), len(radii), sharex=True, sharey=True, squeeze=False)
    for row, v in enumerate(speeds):
        for col, beta in enumerate(radii):
            ax = grid[row][col]
            record = by_cell.get((v, beta))
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal")
            ax.grid(alpha=0.25)
            if row == len(speeds) - 1:
                ax.set_xlabel(f"{names[i]} [m]")
            if col == 0:
                ax.set_ylabel(f"{names[j]} [m]")
            ax.set_title(f"v = {v:g} m/s, {_beta_label(beta)}", fontsize=10)
            if record is None:
                ax.text(0.5, 0.5, "not flown", ha="center", va="center", transform=ax.transAxes)
                continue
            for o in record.obstacles:
                ax.add_patch(Polygon(_projection(o, axes), closed=True, **OBSTACLE_STYLE))
            w = record.waypoints
            ax.plot(w[:, i], w[:, j], **REFERENCE_STYLE)
            pieces = split_path(record.path_positions, record.obstacles)
            for piece in pieces.outside:
                ax.plot(piece[:, i], piece[:, j], **OUTSIDE_STYLE)
            for piece in pieces.inside:
                ax.plot(piece[:, i], piece[:, j], **INSIDE_STYLE, solid_capstyle="butt")
            ax.scatter(w[:, i], w[:, j], **WAYPOINT_STYLE)
            if row == 0 and col == 0:
                for k, p in enumerate(w):
                    ax.annotate(
                        f"w{k + 1}",
                        (p[i], p[j]),
                        textcoords="offset points",
                        xytext=(4, 5),
                        fontsize=8,
                    )
            note, colour = _outcome_note(record.summary)
            ax.text(
                0.02,
                0.97,
                note,
                transform=ax.transAxes,
                ha="left",
                va="top",
                fontsize=8.5,
                color=colour,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5},
            )
    family = records[0].run.family
    fig.suptitle(
        f"Family A, {family.title}: {names[i]}-{names[j]} projection, "
        f"{records[0].summary['plant']} plant",
        fontsize=12,
    )
    fig.legend(handles=_legend_handles(), loc="outside lower center", ncols=5, fontsize=9)
    return _save(fig, folder, stem)


# --- scenario B ----------------------------------------------------------------------------


def _by_radius(records: Sequence[RunRecord]) -> list[RunRecord]:
    return sorted(records, key=lambda r: r.run.perception_radius)


def roof_paths_figure(records: Sequence[RunRecord], folder: Path, stem: str) -> list[Path]:
    """Scenario B in 3-D, one panel per run (by perception radius)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    runs = _by_radius(records)
    fig = _new_figure(7.5 * len(runs), 7.0)
    for k, record in enumerate(runs):
        ax = fig.add_subplot(1, len(runs), k + 1, projection="3d")
        # Draw in the order given, paths over the (translucent) buildings: mplot3d's depth
        # sorting would otherwise hide the roof passes, the part that matters, behind them.
        ax.computed_zorder = False
        for o in record.obstacles:
            ax.add_collection3d(
                Poly3DCollection(
                    o.faces(),
                    facecolor="0.72",
                    edgecolor="0.25",
                    alpha=0.35,
                    linewidths=0.6,
                    zorder=1,
                )
            )
        w = record.waypoints
        ax.plot(*w.T, **REFERENCE_STYLE, zorder=2)
        pieces = split_path(record.path_positions, record.obstacles)
        for piece in pieces.outside:
            ax.plot(*piece.T, **OUTSIDE_STYLE, zorder=3)
        for piece in pieces.inside:
            ax.plot(*piece.T, **INSIDE_STYLE, zorder=4)
        ax.scatter(*w.T, depthshade=False, **WAYPOINT_STYLE)
        everything = np.vstack([record.path_positions, w, *[o.vertices for o in record.obstacles]])
        lo, hi = everything.min(axis=0), everything.max(axis=0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1.0)))
        ax.view_init(elev=24, azim=-62)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        note, colour = _outcome_note(record.summary)
        ax.set_title(f"{_beta_label(record.run.perception_radius)}\n{note}", color=colour)
    fig.suptitle(
        f"Scenario B (roof inspection), v = {runs[0].run.speed:g} m/s, "
        f"{runs[0].summary['plant']} plant",
        fontsize=12,
    )
    fig.legend(handles=_legend_handles(), loc="outside lower center", ncols=5, fontsize=9)
    return _save(fig, folder, stem)


def roof_commands_figure(records: Sequence[RunRecord], folder: Path, stem: str) -> list[Path]:
    """B's commanded acceleration per axis over time, the runs overlaid, with the limits."""
    runs = _by_radius(records)
    fig = _new_figure(12.0, 8.0)
    axs = fig.subplots(3, 1, sharex=True)
    lower, upper = runs[0].acceleration_lower, runs[0].acceleration_upper
    for a, ax in enumerate(axs):
        for k, record in enumerate(runs):
            # Earlier runs wider and lighter underneath, so coinciding commands stay visible.
            ax.step(
                record.command_times,
                record.accelerations[:, a],
                where="post",
                color=RUN_COLOURS[k % len(RUN_COLOURS)],
                lw=2.6 if k < len(runs) - 1 else 1.0,
                alpha=0.55 if k < len(runs) - 1 else 1.0,
                label=_beta_label(record.run.perception_radius),
            )
        ax.axhline(lower[a], color="tab:red", ls="--", lw=1.0, label="limits (acceleration box)")
        ax.axhline(upper[a], color="tab:red", ls="--", lw=1.0)
        span = upper[a] - lower[a]
        ax.set_ylim(lower[a] - 0.08 * span, upper[a] + 0.08 * span)
        ax.set_ylabel(f"u_{'xyz'[a]} [m/s²]")
        ax.grid(alpha=0.3)
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=9)
    axs[-1].set_xlabel("time [s]")
    fig.suptitle(
        "Scenario B: commanded acceleration (gravity included; hover is u = 0), "
        f"{runs[0].summary['plant']} plant",
        fontsize=12,
    )
    return _save(fig, folder, stem)


def command_difference(first: RunRecord, second: RunRecord) -> tuple[FloatArray, FloatArray]:
    """``second``'s commands minus ``first``'s on a common time grid: times (n,) [s] and
    differences (n, 3) [m/s^2].

    The grid is the finer of the two controller periods from t = 0 up to the end of the
    shorter run; each command is taken as held since its instant (zero-order hold, how the
    plant receives it). With equal periods, as in the study, the grid is exactly the
    instants both runs share and no value is interpolated.
    """

    def period(r: RunRecord) -> float:
        return float(np.min(np.diff(r.command_times))) if len(r.command_times) > 1 else 1.0

    dt = min(period(first), period(second))
    end = min(first.command_times[-1], second.command_times[-1])
    grid = np.round(np.arange(0.0, end + dt / 2, dt, dtype=float), 12).astype(np.float64)

    def held(r: RunRecord) -> FloatArray:
        index = np.searchsorted(r.command_times, grid + 1e-9, side="right") - 1
        return np.asarray(r.accelerations[np.clip(index, 0, None)], dtype=float)

    return grid, held(second) - held(first)


def roof_difference_figure(records: Sequence[RunRecord], folder: Path, stem: str) -> list[Path]:
    """The per-axis difference between the two B runs' commands (largest β minus smallest)."""
    runs = _by_radius(records)
    first, second = runs[0], runs[-1]
    t, diff = command_difference(first, second)
    span = first.acceleration_upper - first.acceleration_lower
    fig = _new_figure(12.0, 8.0)
    axs = fig.subplots(3, 1, sharex=True)
    for a, ax in enumerate(axs):
        ax.step(t, diff[:, a], where="post", color="tab:purple", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"Δu_{'xyz'[a]} [m/s²]")
        # Scaled to the difference itself (it is small next to the box); the note gives the
        # box's range for scale.
        limit = max(1.2 * float(np.max(np.abs(diff[:, a]), initial=0.0)), 1e-3)
        ax.set_ylim(-limit, limit)
        ax.grid(alpha=0.3)
        rms = float(np.sqrt(np.mean(diff[:, a] ** 2)))
        peak = float(np.max(np.abs(diff[:, a])))
        ax.text(
            0.01,
            0.95,
            f"RMS {rms:.3f} m/s², max |Δ| {peak:.3f} m/s²"
            f" (axis range of the box {span[a]:.2f} m/s²)",
            transform=ax.transAxes,
            va="top",
            fontsize=9,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8},
        )
    axs[-1].set_xlabel("time [s] (common controller instants, up to the end of the shorter run)")
    fig.suptitle(
        f"Scenario B: u({_beta_label(second.run.perception_radius)}) \N{MINUS SIGN} "
        f"u({_beta_label(first.run.perception_radius)}), {first.summary['plant']} plant",
        fontsize=12,
    )
    return _save(fig, folder, stem)


# --- all of them ---------------------------------------------------------------------------


def figure_tasks(
    records: Sequence[RunRecord], folder: Path
) -> list[tuple[str, Callable[..., list[Path]], tuple[Any, ...]]]:
    """The figures the given runs allow, as ``(stem, function, args)`` tasks (each writes
    ``folder/stem.png`` and ``.svg`` and returns their paths)."""

    def of(family: Family) -> list[RunRecord]:
        return [r for r in records if r.run.family is family]

    tasks: list[tuple[str, Callable[..., list[Path]], tuple[Any, ...]]] = []
    if of(Family.A1):
        tasks.append(("a1-xy", family_grid_figure, (of(Family.A1), (0, 1), folder, "a1-xy")))
    if of(Family.A2):
        tasks.append(("a2-xz", family_grid_figure, (of(Family.A2), (0, 2), folder, "a2-xz")))
    b = of(Family.B)
    if b:
        tasks.append(("b-paths-3d", roof_paths_figure, (b, folder, "b-paths-3d")))
        tasks.append(("b-commands", roof_commands_figure, (b, folder, "b-commands")))
    if len(b) >= 2:
        tasks.append(
            ("b-command-difference", roof_difference_figure, (b, folder, "b-command-difference"))
        )
    return tasks
