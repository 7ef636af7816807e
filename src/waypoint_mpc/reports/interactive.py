"""The interactive report of a run: one self-contained HTML page (plotly, inlined).

The page shows the 3-D scene (obstacles, the dense path coloured by speed, waypoints with
their detection balls, the reference polyline), a time slider that moves the vehicle and
its predicted horizon step by step, and the commands and speed over time against their
limits. All JavaScript is inlined, so the file opens offline. Like :mod:`plots`, it takes
results in and never runs inside the simulator. A large world is drawn near the flight
only, as ``run.png`` draws it (:func:`~waypoint_mpc.reports.run_figure.drawn_obstacles`,
within the larger of 10 m and the perception radius), and the title says how many
obstacles the page shows; the scene's range and the camera follow the obstacles drawn.

plotly is an optional dependency (``pip install 'waypoint-mpc[html]'``), imported here
only when a page is written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.reports.moving_figure import moving_frame_trace
from waypoint_mpc.reports.run_figure import (
    DrawnObstacles,
    collided_names,
    draw_margin,
    drawn_obstacles,
)
from waypoint_mpc.simulation import EstimationLog
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

MAX_FRAMES = 180
"""Slider frames at most: the controller steps are subsampled to this (file size)."""

PLOT_DIV_ID = "waypoint-mpc-run"
"""The id of the plotly graph div (the browser test finds the figure by it)."""

CAMERA_EYE = (-1.05, -1.5, 0.85)
"""The preferred initial view: from the south-west (-x, -y), above, in units of the scene
box; :func:`camera_eye` turns it about the vertical when obstacles would hide the path."""

MapFrames = tuple[list[int], Callable[[int], list[Any]]]
"""A mapped run's traces on the slider (map, range returns) and, for each frame (by its
index), their data."""

_OBSTACLE_COLOUR = "#9aa5b1"
_EDGE_COLOUR = "#37474f"
_BALL_COLOUR = "#f9a825"
_VEHICLE_COLOUR = "#d32f2f"
_PREDICTION_COLOUR = "#ff6f00"
_COMMAND_COLOUR = "#1565c0"
_LIMIT_COLOUR = "#c62828"
_CORRIDOR_COLOUR = "#2e7d32"


def require_plotly() -> Any:
    """``plotly.graph_objects``, or a :class:`ConfigError` saying how to install it."""
    try:
        import plotly.graph_objects as go
    except ImportError:
        raise ConfigError(
            "--html",
            True,
            "the interactive page needs plotly: pip install 'waypoint-mpc[html]'",
        ) from None
    return go


def frame_steps(n_steps: int, max_frames: int = MAX_FRAMES) -> NDArray[np.int64]:
    """Controller steps shown on the slider: evenly spaced, first and last included, at most
    ``max_frames`` of them (all of them when there are fewer steps)."""
    if n_steps <= 0:
        return np.zeros(0, dtype=np.int64)
    if n_steps <= max_frames:
        return np.arange(n_steps, dtype=np.int64)
    return np.unique(np.linspace(0, n_steps - 1, max_frames).round().astype(np.int64))


def _triangulated(polytope: Polytope) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices (n, 3) [m] and triangles (m, 3) of a polytope's surface: each convex face
    fanned from its first vertex. Vertices repeat per face so flat shading stays per face."""
    points: list[FloatArray] = []
    triangles: list[tuple[int, int, int]] = []
    for face in polytope.faces():
        base = sum(len(p) for p in points)
        points.append(face)
        triangles.extend((base, base + i, base + i + 1) for i in range(1, len(face) - 1))
    return np.vstack(points), np.array(triangles, dtype=np.int64).reshape(-1, 3)


def _edges(obstacles: Sequence[Polytope]) -> FloatArray:
    """Every face outline as a closed polyline, separated by NaN rows (one line trace)."""
    rows: list[FloatArray] = []
    for o in obstacles:
        for face in o.faces():
            rows.extend([face, face[:1], np.full((1, 3), np.nan)])
    return np.vstack(rows) if rows else np.zeros((0, 3))


def _balls(centres: FloatArray, radius: float) -> tuple[FloatArray, NDArray[np.int64]]:
    """One triangulated sphere of ``radius`` [m] around each centre (q, 3), as one mesh."""
    n_lat, n_lon = 9, 16
    lat = np.linspace(0.0, np.pi, n_lat)
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    unit = np.stack(
        [
            np.outer(np.sin(lat), np.cos(lon)).ravel(),
            np.outer(np.sin(lat), np.sin(lon)).ravel(),
            np.outer(np.cos(lat), np.ones(n_lon)).ravel(),
        ],
        axis=1,
    )
    quads: list[tuple[int, int, int]] = []
    for i in range(n_lat - 1):
        for j in range(n_lon):
            a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
            c, d = a + n_lon, b + n_lon
            quads.extend([(a, b, d), (a, d, c)])
    one = np.array(quads, dtype=np.int64)
    vertices = np.vstack([c + radius * unit for c in centres])
    triangles = np.vstack([one + k * len(unit) for k in range(len(centres))])
    return vertices, triangles


def _verdict(outcome: RunOutcome) -> tuple[str, bool]:
    """The run's verdict (as ``run.png`` and the CLI state it) and the mission time."""
    s = outcome.summary
    timing = (
        f"mission time {s.mission_time_s:.1f} s"
        if s.mission_time_s is not None
        else f"mission not finished ({s.exit_status})"
    )
    headline = s.verdict_message if s.passed else f"FAILED: {s.verdict_message}"
    return f"{headline} · {timing}", s.passed


def _scene_range(
    path: FloatArray, mission: Mission, obstacles: Sequence[Polytope]
) -> tuple[FloatArray, FloatArray]:
    everything = np.vstack([path, mission.waypoints, *[o.vertices for o in obstacles]])
    pad = mission.detection_radius + 0.5
    return everything.min(axis=0) - pad, everything.max(axis=0) + pad


def camera_eye(
    path: FloatArray, mission: Mission, obstacles: Sequence[Polytope]
) -> tuple[float, float, float]:
    """The initial camera eye (scene units): :data:`CAMERA_EYE` turned about the vertical,
    in steps of 45 degrees, to the view where the obstacles hide the fewest path samples
    and waypoints (the first such view from the preferred one wins ties)."""
    lower, upper = _scene_range(path, mission, obstacles)
    centre, size = (lower + upper) / 2.0, float((upper - lower).max())
    stride = max(1, len(path) // 400)
    # Waypoints count as much as the whole path: each one must be seen.
    targets = np.vstack([path[::stride], mission.waypoints])
    weights = np.concatenate(
        [np.full(len(path[::stride]), 1.0 / len(path[::stride])), np.ones(len(mission.waypoints))]
    )
    base = np.array(CAMERA_EYE)
    views: list[tuple[float, tuple[float, float, float]]] = []
    for turn in np.deg2rad(np.arange(0, 360, 45)):
        c, s = np.cos(turn), np.sin(turn)
        eye = (c * base[0] - s * base[1], s * base[0] + c * base[1], base[2])
        # The eye in metres (aspectmode "data": scene units scale with the longest side).
        origin = np.broadcast_to(centre + np.array(eye) * size, targets.shape)
        hidden = np.zeros(len(targets), dtype=bool)
        for o in obstacles:
            hidden |= o.segment_overlap(origin, targets) > 0.0
        views.append((float(weights[hidden].sum()), (float(eye[0]), float(eye[1]), float(eye[2]))))
    # min() keeps the first of equal scores: the preferred view unless another hides less.
    return min(views, key=lambda view: view[0])[1]


def _add_route_extras(fig: Any, go: Any, outcome: RunOutcome, user: FloatArray) -> None:
    """The user's own legs (dotted), the via-points and the corridors of a planned route."""
    route = outcome.mission.waypoints
    via = np.delete(route, outcome.plan.user_index, axis=0)
    fig.add_trace(
        go.Scatter3d(
            x=user[:, 0],
            y=user[:, 1],
            z=user[:, 2],
            mode="lines",
            line={"color": "grey", "width": 2, "dash": "dot"},
            name="user's legs",
            hoverinfo="skip",
        ),
        row=1,
        col=1,
    )
    if len(via):
        fig.add_trace(
            go.Scatter3d(
                x=via[:, 0],
                y=via[:, 1],
                z=via[:, 2],
                mode="markers",
                marker={"size": 3, "color": "#455a64", "symbol": "diamond"},
                name="via-points",
                hovertemplate="via-point<br>(%{x:.2f}, %{y:.2f}, %{z:.2f}) m<extra></extra>",
            ),
            row=1,
            col=1,
        )
    for n, corridor in enumerate(outcome.plan.corridors):
        vertices = corridor.vertices()
        if vertices is None or len(vertices) < 4:
            continue
        fig.add_trace(
            go.Mesh3d(
                x=vertices[:, 0],
                y=vertices[:, 1],
                z=vertices[:, 2],
                alphahull=0,  # the convex hull of the corridor's vertices
                color=_CORRIDOR_COLOUR,
                opacity=0.08,
                name="corridors",
                legendgroup="corridors",
                showlegend=n == 0,
                hoverinfo="skip",
            ),
            row=1,
            col=1,
        )


def drawn_for(outcome: RunOutcome) -> DrawnObstacles:
    """The obstacles the page draws (those :mod:`run_figure` draws for the same run)."""
    return drawn_obstacles(
        outcome.obstacles,
        (outcome.result.path_positions, outcome.mission.waypoints),
        draw_margin(outcome.scenario.controller.perception_radius),
        collided_names(outcome.summary),
    )


def _new_figure(wind: bool = False) -> Any:
    """The page's grid: the 3-D scene on the left, four time panels on the right (five
    with the wind at the vehicle)."""
    from plotly.subplots import make_subplots

    rows = 5 if wind else 4
    return make_subplots(
        rows=rows,
        cols=2,
        column_widths=[0.6, 0.4],
        specs=[[{"type": "scene", "rowspan": rows}, {"type": "xy"}]]
        + [[None, {"type": "xy"}] for _ in range(rows - 1)],
        shared_xaxes=True,
        horizontal_spacing=0.1,
        vertical_spacing=0.05,
        subplot_titles=(
            "",
            "commanded acceleration u (gravity included)",
            "",
            "",
            "speed",
            *(("wind at the vehicle",) if wind else ()),
        ),
    )


_WIND_ROW = 5


def _add_wind_panel(fig: Any, go: Any, outcome: RunOutcome) -> tuple[float, float]:
    """The wind at the vehicle per axis [m/s] (a run with a ``wind`` section); returns
    the panel's y range."""
    result = outcome.result
    wind = result.channels["wind"]
    for i, (axis, colour) in enumerate(zip("xyz", ("#1565c0", "#ef6c00", "#2e7d32"), strict=True)):
        fig.add_trace(
            go.Scatter(
                x=result.path_times[1:],
                y=wind[:, i],
                mode="lines",
                line={"color": colour, "width": 1},
                name=f"wind w_{axis}",
                hovertemplate=f"w_{axis} = %{{y:.2f}} m/s<extra></extra>",
            ),
            row=_WIND_ROW,
            col=2,
        )
    lo, hi = float(wind.min(initial=0.0)), float(wind.max(initial=0.0))
    pad = 0.08 * (hi - lo or 1.0)
    fig.update_yaxes(title_text="wind [m/s]", range=[lo - pad, hi + pad], row=_WIND_ROW, col=2)
    fig.update_xaxes(title_text="time [s]", row=_WIND_ROW, col=2)
    return lo - pad, hi + pad


def _add_obstacles(fig: Any, go: Any, obstacles: Sequence[Polytope], caption: str | None) -> None:
    """Each obstacle drawn as a shaded mesh, and their edges as one trace."""
    for o in obstacles:
        v, tri = _triangulated(o)
        fig.add_trace(
            go.Mesh3d(
                x=v[:, 0],
                y=v[:, 1],
                z=v[:, 2],
                i=tri[:, 0],
                j=tri[:, 1],
                k=tri[:, 2],
                color=_OBSTACLE_COLOUR,
                opacity=0.85,
                flatshading=True,
                lighting={"ambient": 0.55, "diffuse": 0.7, "specular": 0.05, "fresnel": 0.0},
                lightposition={"x": -1e4, "y": -2e4, "z": 3e4},
                name=f"obstacle: {o.name}",
                legendgroup="obstacles",
                showlegend=False,
                hovertemplate=f"{o.name}<extra></extra>",
            ),
            row=1,
            col=1,
        )
    edges = _edges(obstacles)
    fig.add_trace(
        go.Scatter3d(
            x=edges[:, 0],
            y=edges[:, 1],
            z=edges[:, 2],
            mode="lines",
            line={"color": _EDGE_COLOUR, "width": 2},
            name="obstacles" if caption is None else f"obstacles ({caption})",
            legendgroup="obstacles",
            hoverinfo="skip",
        ),
        row=1,
        col=1,
    )


def _add_route(fig: Any, go: Any, outcome: RunOutcome) -> None:
    """The waypoints' detection balls, the route (planned, or the reference polyline) with
    a planned route's extras, and the numbered waypoints."""
    mission = outcome.mission
    ball_v, ball_t = _balls(mission.waypoints, mission.detection_radius)
    fig.add_trace(
        go.Mesh3d(
            x=ball_v[:, 0],
            y=ball_v[:, 1],
            z=ball_v[:, 2],
            i=ball_t[:, 0],
            j=ball_t[:, 1],
            k=ball_t[:, 2],
            color=_BALL_COLOUR,
            opacity=0.18,
            name=f"detection balls (λ = {mission.detection_radius:g} m)",
            showlegend=True,
            hoverinfo="skip",
        ),
        row=1,
        col=1,
    )
    route = mission.waypoints
    planned = outcome.plan.planned
    w = route[outcome.plan.user_index]
    fig.add_trace(
        go.Scatter3d(
            x=route[:, 0],
            y=route[:, 1],
            z=route[:, 2],
            mode="lines",
            line={"color": "black", "width": 3, "dash": "dash"},
            name="planned route" if planned else "reference polyline",
            hoverinfo="skip",
        ),
        row=1,
        col=1,
    )
    if planned:
        _add_route_extras(fig, go, outcome, w)
    fig.add_trace(
        go.Scatter3d(
            x=w[:, 0],
            y=w[:, 1],
            z=w[:, 2],
            mode="markers+text",
            marker={
                "size": 5,
                "color": _BALL_COLOUR,
                "symbol": "diamond",
                "line": {"color": "black", "width": 1},
            },
            text=[str(i + 1) for i in range(len(w))],
            textposition="top center",
            textfont={"size": 13, "color": "black"},
            name="waypoints",
            hovertemplate="waypoint %{text}<br>(%{x:.2f}, %{y:.2f}, %{z:.2f}) m<extra></extra>",
        ),
        row=1,
        col=1,
    )


def _add_path(fig: Any, go: Any, outcome: RunOutcome, speed_path: FloatArray) -> None:
    """The dense path coloured by speed, and its legend proxy."""
    result, mission = outcome.result, outcome.mission
    p = result.path_positions
    fig.add_trace(
        go.Scatter3d(
            x=p[:, 0],
            y=p[:, 1],
            z=p[:, 2],
            mode="lines",
            line={
                "color": speed_path,
                "colorscale": "Viridis",
                "cmin": 0.0,
                "cmax": max(float(speed_path.max()), mission.speed),
                "width": 6,
                "showscale": True,
                "colorbar": {
                    "title": {"text": "speed [m/s]", "side": "right"},
                    "x": 0.56,
                    "len": 0.55,
                    "y": 0.45,
                    "thickness": 14,
                },
            },
            name="path (colour = speed)",
            legendgroup="path",
            # A colour-array line has no single legend colour (plotly.js warns): the legend
            # entry is the proxy trace below.
            showlegend=False,
            customdata=np.stack([result.path_times, speed_path], axis=1),
            hovertemplate=(
                "t = %{customdata[0]:.2f} s<br>|v| = %{customdata[1]:.2f} m/s"
                "<br>(%{x:.2f}, %{y:.2f}, %{z:.2f}) m<extra></extra>"
            ),
        ),
        row=1,
        col=1,
    )

    fig.add_trace(
        go.Scatter3d(
            x=[None],
            y=[None],
            z=[None],
            mode="lines",
            line={"color": "#21918c", "width": 6},
            name="path (colour = speed)",
            legendgroup="path",
            hoverinfo="skip",
        ),
        row=1,
        col=1,
    )


def _add_estimate(fig: Any, go: Any, times: FloatArray, e: EstimationLog) -> None:
    """A sensed run's estimate (what the controller was given at each sample ``times``
    [s], docs/method.md §13) beside the true path in the 3-D scene."""
    times = times[: len(e.positions)]
    fig.add_trace(
        go.Scatter3d(
            x=e.positions[:, 0],
            y=e.positions[:, 1],
            z=e.positions[:, 2],
            mode="lines",
            line={"color": "#ff7f0e", "width": 3, "dash": "dash"},
            name=f"estimate ({e.estimator})",
            customdata=times,
            hovertemplate=(
                "t = %{customdata:.2f} s<br>estimate (%{x:.2f}, %{y:.2f}, %{z:.2f}) m"
                "<extra></extra>"
            ),
        ),
        row=1,
        col=1,
    )


MAX_SENSED_POINTS = 5000
"""A mapped run's page draws at most this many range returns (thinned evenly)."""

MAX_MAP_VOXELS = 5000
"""A mapped run's page draws at most this many of the map's voxels (thinned evenly)."""

MAP_BUCKETS = 24
"""A mapped run's map voxels, and apart from them its range returns, are each drawn as at
most this many traces of about equal size (time buckets), shown or hidden by the slider's
frames; the rows of the frame's own bucket sensed or mapped by its time travel in the frame
(one trace): each frame carries a flag per bucket and at most one bucket's rows, not the
whole map or every return per frame."""

_MAP_NAME = "map (occupied voxels, by time mapped)"
_RETURNS_NAME = "range returns"


@dataclass(frozen=True, slots=True)
class MapOnSlider:
    """Rows drawn over time on the slider (docs/unknown.md §5): the map's voxels, or the
    range returns.

    Attributes:
        shown: the rows drawn, ``[x, y, z, t]`` (m, 4), in time order.
        first_frame: for each row of ``shown``, the first frame whose time is not before
            the row's time (``len(frame_times)`` for one after the last).
        bucket_ends: the last frame of each bucket (increasing); bucket ``b`` holds the
            rows whose first frame lies in ``(bucket_ends[b-1], bucket_ends[b]]``.
        last_frame: the index of the last frame.
    """

    shown: FloatArray
    first_frame: NDArray[np.int64]
    bucket_ends: NDArray[np.int64]
    last_frame: int

    def bucket_of_frame(self, frame: int) -> int:
        """The bucket ``frame`` shows in part: the first that ends after it (the number of
        buckets when every one ends by it)."""
        return int(np.searchsorted(self.bucket_ends, frame, side="right"))

    def bucket_voxels(self, bucket: int) -> NDArray[np.bool_]:
        """Which rows of ``shown`` lie in ``bucket``."""
        lo = self.bucket_ends[bucket - 1] if bucket > 0 else -1
        return (self.first_frame > lo) & (self.first_frame <= self.bucket_ends[bucket])

    def known_at(self, frame: int) -> NDArray[np.bool_]:
        """Which rows of ``shown`` are sensed or mapped by ``frame``'s time."""
        return self.first_frame <= frame


def map_on_slider(
    rows: FloatArray,
    frame_times: FloatArray,
    buckets: int = MAP_BUCKETS,
    max_shown: int = MAX_MAP_VOXELS,
) -> MapOnSlider:
    """Split ``[x, y, z, t]`` rows (the map's voxels, or the range returns), thinned evenly
    to ``max_shown``, into time buckets of about equal size whose ends are frames, so that
    a frame shows exactly the rows of time not after its own: the buckets ending before it
    whole, and of its own bucket those by then."""
    order = np.argsort(rows[:, 3], kind="stable")
    by_time = rows[order]
    shown = by_time[:: max(1, -(-len(by_time) // max_shown))]
    # 1 us of slack: a voxel or return is logged at the time of the step that sensed it.
    first = np.searchsorted(frame_times, shown[:, 3] - 1e-6, side="left").astype(np.int64)
    drawn = first[first < len(frame_times)]
    if not drawn.size:
        return MapOnSlider(shown, first, np.zeros(0, dtype=np.int64), len(frame_times) - 1)
    # Cut at the frames where the running count crosses each equal share.
    cuts = np.quantile(drawn, np.linspace(0.0, 1.0, buckets + 1)[1:], method="higher")
    ends = np.unique(np.concatenate([cuts.astype(np.int64), [int(drawn.max())]]))
    return MapOnSlider(shown, first, ends, len(frame_times) - 1)


def _map_trace(go: Any, voxels: FloatArray, t_range: tuple[float, float], **style: Any) -> Any:
    """The voxels as squares coloured by the time mapped, on one shared colour scale."""
    return go.Scatter3d(
        x=voxels[:, 0],
        y=voxels[:, 1],
        z=voxels[:, 2],
        mode="markers",
        marker={
            "size": 2.5,
            "symbol": "square",
            "color": voxels[:, 3],
            "colorscale": "Viridis",
            "cmin": t_range[0],
            "cmax": t_range[1],
            "opacity": 0.5,
        },
        customdata=voxels[:, 3],
        hovertemplate=(
            "voxel (%{x:.2f}, %{y:.2f}, %{z:.2f}) m<br>mapped at t = %{customdata:.1f} s"
            "<extra></extra>"
        ),
        legendgroup="map",
        **style,
    )


def _returns_trace(go: Any, returns: FloatArray, **style: Any) -> Any:
    """Range returns (docs/unknown.md §5) as small dots, each with its scan's time."""
    return go.Scatter3d(
        x=returns[:, 0],
        y=returns[:, 1],
        z=returns[:, 2],
        mode="markers",
        marker={"size": 1.5, "color": "#d62728", "opacity": 0.6},
        customdata=returns[:, 3],
        hovertemplate=(
            "return (%{x:.2f}, %{y:.2f}, %{z:.2f}) m<br>sensed at t = %{customdata:.1f} s"
            "<extra></extra>"
        ),
        legendgroup="returns",
        **style,
    )


def _add_over_time(
    fig: Any, slider: MapOnSlider, trace_of: Callable[[FloatArray, bool], Any]
) -> list[int]:
    """``slider``'s rows in the 3-D scene, one trace per time bucket (``trace_of(rows,
    first)``, ``first`` for the first bucket's, which carries the legend's entry) and one
    for the frame's own bucket. Returns the traces' indices, the buckets' in order and the
    frame's own last."""
    shown = slider.shown
    first = len(fig.data)
    for b in range(len(slider.bucket_ends)):
        fig.add_trace(trace_of(shown[slider.bucket_voxels(b)], b == 0), row=1, col=1)
    # The frame's own bucket. Until the slider moves the page shows every row: every
    # bucket, and here the rows after the last frame (if any).
    late = shown[slider.first_frame > slider.last_frame]
    fig.add_trace(trace_of(late, False), row=1, col=1)
    return list(range(first, len(fig.data)))


def _frame_over_time(go: Any, slider: MapOnSlider, frame: int, coloured: bool) -> list[Any]:
    """A frame's data for ``slider``'s traces: each bucket shown when it ends by the frame,
    and the frame's own bucket's rows by its time (``coloured``: the marker's colour is
    the row's time, as the map's)."""
    n = len(slider.bucket_ends)
    flags = [go.Scatter3d(visible=bool(slider.bucket_ends[b] <= frame)) for b in range(n)]
    own = slider.bucket_of_frame(frame)
    part = slider.shown[:0]
    if own < n:
        part = slider.shown[slider.known_at(frame) & slider.bucket_voxels(own)]
    own_rows = go.Scatter3d(
        x=part[:, 0],
        y=part[:, 1],
        z=part[:, 2],
        customdata=part[:, 3],
        **({"marker": {"color": part[:, 3]}} if coloured else {}),
    )
    return [*flags, own_rows]


def _add_map_over_time(fig: Any, go: Any, voxels: FloatArray, frame_times: FloatArray) -> MapFrames:
    """A mapped run's map as it grew (docs/unknown.md §5): each occupied voxel's centre,
    coloured by the time it became occupied (a colour bar in seconds), on the slider."""
    slider = map_on_slider(voxels, frame_times)
    shown = slider.shown
    t_range = (float(shown[:, 3].min()), float(max(shown[:, 3].max(), shown[:, 3].min() + 1e-9)))

    def trace_of(rows: FloatArray, first: bool) -> Any:
        trace = _map_trace(go, rows, t_range, showlegend=first)
        if first:  # the first bucket stays from its end on: it carries the legend's entry
            trace.name = _MAP_NAME
            trace.marker.colorbar = {"title": {"text": "mapped at t [s]"}, "len": 0.5, "x": 1.02}
        return trace

    traces = _add_over_time(fig, slider, trace_of)
    return traces, lambda j: _frame_over_time(go, slider, j, coloured=True)


def _add_returns_over_time(
    fig: Any, go: Any, returns: FloatArray, frame_times: FloatArray
) -> MapFrames:
    """A mapped run's range returns (``[x, y, z, t]``, docs/unknown.md §5) on the slider:
    each frame shows those sensed by its time (at most :data:`MAX_SENSED_POINTS`)."""
    slider = map_on_slider(returns, frame_times, max_shown=MAX_SENSED_POINTS)

    def trace_of(rows: FloatArray, first: bool) -> Any:
        return _returns_trace(go, rows, name=_RETURNS_NAME, showlegend=first)

    traces = _add_over_time(fig, slider, trace_of)
    return traces, lambda j: _frame_over_time(go, slider, j, coloured=False)


def _add_sensing_over_time(
    fig: Any, go: Any, outcome: RunOutcome, frame_times: FloatArray
) -> MapFrames | None:
    """A mapped run's range returns and map on the slider (``None`` for a run without)."""
    result = outcome.result
    layers: list[MapFrames] = []
    points = result.sensed_points
    if points is not None and len(points):
        # A result without the returns' times (built by hand) shows them all from the start.
        times = result.sensed_times if result.sensed_times is not None else np.zeros(len(points))
        returns = np.column_stack([points, times])
        layers.append(_add_returns_over_time(fig, go, returns, frame_times))
    if result.mapped_voxels is not None and len(result.mapped_voxels):
        layers.append(_add_map_over_time(fig, go, result.mapped_voxels, frame_times))
    if not layers:
        return None
    return (
        [i for traces, _ in layers for i in traces],
        lambda j: [trace for _, frame_of in layers for trace in frame_of(j)],
    )


def _add_panels(fig: Any, go: Any, outcome: RunOutcome, speed_path: FloatArray) -> None:
    """The 2-D panels: each command against its limits, the speed against the reference."""
    result, mission = outcome.result, outcome.mission
    box = outcome.acceleration_box
    t = result.times[:-1]
    u = result.accelerations
    for i, axis in enumerate("xyz"):
        row = i + 1
        fig.add_trace(
            go.Scatter(
                x=t,
                y=u[:, i],
                mode="lines",
                line={"color": _COMMAND_COLOUR, "width": 1.5, "shape": "hv"},
                name="commanded u",
                legendgroup="u",
                showlegend=i == 0,
                hovertemplate=f"u_{axis} = %{{y:.3f}} m/s²<extra></extra>",
            ),
            row=row,
            col=2,
        )
        moving = box.pyramid and i < 2 and len(t)  # the tilt pyramid's bound moves with u_z
        lows, highs = box.sample_limits(u)
        for bound, label, samples in (
            (box.lower[i], "lower", lows),
            (box.upper[i], "upper", highs),
        ):
            xs = t if moving else [float(result.times[0]), float(result.times[-1])]
            ys = samples[:, i] if moving else [float(bound), float(bound)]
            hover = f"{label} limit u_{axis} = " + ("%{y:.3f}" if moving else f"{bound:g}")
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="lines",
                    line={
                        "color": _LIMIT_COLOUR,
                        "width": 1,
                        "dash": "dash",
                        **({"shape": "hv"} if moving else {}),
                    },
                    name="limits",
                    legendgroup="limits",
                    showlegend=i == 0 and label == "lower",
                    hovertemplate=hover + " m/s²<extra></extra>",
                ),
                row=row,
                col=2,
            )
        fig.update_yaxes(title_text=f"u_{axis} [m/s²]", row=row, col=2)
    fig.add_trace(
        go.Scatter(
            x=result.path_times,
            y=speed_path,
            mode="lines",
            line={"color": "#2e7d32", "width": 1.5},
            name="speed |v|",
            hovertemplate="|v| = %{y:.2f} m/s<extra></extra>",
        ),
        row=4,
        col=2,
    )
    fig.add_trace(
        go.Scatter(
            x=[float(result.times[0]), float(result.times[-1])],
            y=[mission.speed, mission.speed],
            mode="lines",
            line={"color": "black", "width": 1, "dash": "dash"},
            name=f"reference speed {mission.speed:g} m/s",
            hoverinfo="skip",
        ),
        row=4,
        col=2,
    )
    fig.update_yaxes(title_text="|v| [m/s]", rangemode="tozero", row=4, col=2)
    fig.update_xaxes(title_text="time [s]", row=4, col=2)


def _panel_ranges(
    fig: Any, outcome: RunOutcome, speed_path: FloatArray
) -> list[tuple[float, float]]:
    """Each time panel's fixed y range (the time cursor spans it), set on the figure."""
    result, mission = outcome.result, outcome.mission
    box = outcome.acceleration_box
    u = result.accelerations
    y_ranges = []
    for i in range(3):
        lo = min(float(box.lower[i]), float(u[:, i].min(initial=0.0)))
        hi = max(float(box.upper[i]), float(u[:, i].max(initial=0.0)))
        pad = 0.08 * (hi - lo or 1.0)
        y_ranges.append((lo - pad, hi + pad))
        fig.update_yaxes(range=[lo - pad, hi + pad], row=i + 1, col=2)
    v_hi = 1.1 * max(float(speed_path.max()), mission.speed)
    y_ranges.append((0.0, v_hi))
    fig.update_yaxes(range=[0.0, v_hi], row=4, col=2)
    return y_ranges


def _add_animation(
    fig: Any,
    go: Any,
    outcome: RunOutcome,
    y_ranges: list[tuple[float, float]],
    steps: Any,
    map_frames: MapFrames | None = None,
) -> None:
    """The moving traces (the vehicle, its predicted horizon, a time cursor per panel) and
    one frame per step of ``steps``; the moving obstacles at each frame's time too, and a
    mapped run's returns and map as known then (``map_frames``: their traces and each frame's
    data)."""
    result = outcome.result
    moving_obstacles = outcome.scenario.build_moving_obstacles()

    def moving(k: int) -> list[Any]:
        here = result.positions[k]
        horizon = np.vstack([here, result.predictions[k]])
        tk = float(result.times[k])
        return [
            go.Scatter3d(
                x=horizon[:, 0],
                y=horizon[:, 1],
                z=horizon[:, 2],
                mode="lines+markers",
                line={"color": _PREDICTION_COLOUR, "width": 7},
                marker={"size": 3, "color": _PREDICTION_COLOUR},
            ),
            go.Scatter3d(
                x=[here[0]],
                y=[here[1]],
                z=[here[2]],
                mode="markers",
                marker={
                    "size": 7,
                    "color": _VEHICLE_COLOUR,
                    "line": {"color": "black", "width": 1},
                },
                text=[f"t = {tk:.1f} s"],
            ),
            *[go.Scatter(x=[tk, tk], y=list(span), mode="lines") for span in y_ranges],
            *([moving_frame_trace(go, moving_obstacles, tk)] if moving_obstacles else []),
        ]

    first = int(steps[0]) if len(steps) else 0
    n_static = len(fig.data)
    initial = moving(first) if result.n_steps else []
    styles: list[dict[str, Any]] = [
        {"name": "predicted horizon", "hoverinfo": "skip"},
        {"name": "vehicle", "hovertemplate": "%{text}<extra>vehicle</extra>"},
    ] + [
        {
            "name": "time",
            "line": {"color": "#757575", "width": 1},
            "legendgroup": "cursor",
            "showlegend": False,
            "hoverinfo": "skip",
        }
    ] * len(y_ranges)
    cells = [(1, 1), (1, 1)] + [(row, 2) for row in range(1, len(y_ranges) + 1)]
    if moving_obstacles:  # their pose at the slider's time (reports.moving_figure)
        styles.append({"name": "moving obstacles", "hoverinfo": "skip"})
        cells.append((1, 1))
    for trace, style, (row, col) in zip(initial, styles, cells, strict=True):
        trace.update(**style)
        fig.add_trace(trace, row=row, col=col)
    animated = list(range(n_static, n_static + len(initial)))
    # Frames carry data only for the moving traces; every other trace stays as drawn.
    if map_frames is not None:  # and the returns and map known at the frame's time
        animated = [*animated, *map_frames[0]]
    fig.frames = [
        go.Frame(
            name=f"{int(k)}",
            data=[*moving(int(k)), *(map_frames[1](j) if map_frames is not None else [])],
            traces=animated,
        )
        for j, k in enumerate(steps)
    ]


def _title(outcome: RunOutcome, caption: str | None) -> dict[str, Any]:
    """The page's title: the run, its verdict in colour, and how it was flown."""
    result, mission = outcome.result, outcome.mission
    verdict, ok = _verdict(outcome)
    colour = "#2e7d32" if ok else "#c62828"
    return {
        "text": (
            f"<b>{outcome.scenario.name}</b> on {result.plant}: "
            f"<span style='color:{colour}'><b>{verdict}</b></span>"
            f"<br><sup>{outcome.summary.exit_message}; "
            f"reference speed {mission.speed:g} m/s, "
            f"{result.n_steps} controller steps of "
            f"{result.times[1] - result.times[0] if result.n_steps else 0:g} s"
            f"{'' if caption is None else '; ' + caption}</sup>"
        ),
        "x": 0.01,
        "xanchor": "left",
        "font": {"size": 20},
    }


def _scene(p: FloatArray, mission: Mission, obstacles: Sequence[Polytope]) -> dict[str, Any]:
    """The 3-D scene's axes (the range of what is drawn) and camera."""
    lower, upper = _scene_range(p, mission, obstacles)
    return {
        "aspectmode": "data",
        "xaxis": {"title": {"text": "x [m]"}, "range": [lower[0], upper[0]]},
        "yaxis": {"title": {"text": "y [m]"}, "range": [lower[1], upper[1]]},
        "zaxis": {"title": {"text": "z [m]"}, "range": [lower[2], upper[2]]},
        "camera": {
            "eye": dict(zip("xyz", camera_eye(p, mission, obstacles), strict=True)),
            "center": {"x": 0.0, "y": 0.0, "z": -0.08},
            "up": {"x": 0, "y": 0, "z": 1},
        },
    }


def _controls(outcome: RunOutcome, steps: Any) -> tuple[list[Any], list[Any]]:
    """The play/pause buttons and the time slider (one slider step per frame)."""
    result = outcome.result
    redraw = {"frame": {"duration": 0, "redraw": True}, "mode": "immediate"}
    slider_steps = [
        {
            "args": [[f"{int(k)}"], {**redraw, "transition": {"duration": 0}}],
            "label": f"{result.times[int(k)]:.1f}",
            "method": "animate",
        }
        for k in steps
    ]
    menus = [
        {
            "type": "buttons",
            "direction": "left",
            "x": 0.0,
            "y": 0.02,
            "xanchor": "left",
            "yanchor": "bottom",
            "pad": {"r": 10, "t": 10},
            "showactive": False,
            "buttons": [
                {
                    "label": "▶ play",
                    "method": "animate",
                    "args": [
                        None,
                        {
                            "frame": {"duration": 60, "redraw": True},
                            "fromcurrent": True,
                            "transition": {"duration": 0},
                        },
                    ],
                },
                {
                    "label": "❚❚ pause",
                    "method": "animate",
                    "args": [[None], {**redraw, "transition": {"duration": 0}}],
                },
            ],
        }
    ]
    sliders = [
        {
            "active": 0,
            "x": 0.12,
            "y": 0.02,
            "len": 0.45,
            "xanchor": "left",
            "yanchor": "bottom",
            "pad": {"t": 10, "b": 0},
            "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"size": 14}},
            "steps": slider_steps,
        }
    ]
    return menus, sliders


def build_interactive_figure(outcome: RunOutcome, max_frames: int = MAX_FRAMES) -> Any:
    """The plotly figure of a run: the 3-D scene with a time slider, and the commands.

    Returns a ``plotly.graph_objects.Figure``. Raises :class:`ConfigError` when plotly is
    not installed.
    """
    go = require_plotly()
    result = outcome.result
    drawn = drawn_for(outcome)
    obstacles = outcome.obstacles if drawn.every else drawn.pick(outcome.obstacles)
    caption = drawn.caption()
    speed_path = np.linalg.norm(result.path_velocities, axis=1)
    wind = "wind" in result.channels
    fig = _new_figure(wind)
    _add_obstacles(fig, go, obstacles, caption)
    _add_route(fig, go, outcome)
    _add_path(fig, go, outcome, speed_path)
    if result.estimation is not None:
        _add_estimate(fig, go, result.times, result.estimation)
    steps = frame_steps(result.n_steps, max_frames)
    map_frames = _add_sensing_over_time(fig, go, outcome, result.times[steps])
    _add_panels(fig, go, outcome, speed_path)
    ranges = _panel_ranges(fig, outcome, speed_path)
    if wind:
        ranges.append(_add_wind_panel(fig, go, outcome))
    _add_animation(fig, go, outcome, ranges, steps, map_frames)
    menus, sliders = _controls(outcome, steps)
    fig.update_layout(
        title=_title(outcome, caption),
        height=1100 if wind else 900,
        margin={"l": 10, "r": 20, "t": 90, "b": 80},
        template="plotly_white",
        hovermode="closest",
        legend={
            "orientation": "h",
            "x": 0.0,
            "y": -0.07,
            "xanchor": "left",
            "yanchor": "top",
            "font": {"size": 12},
        },
        scene=_scene(result.path_positions, outcome.mission, obstacles),
        updatemenus=menus,
        sliders=sliders,
    )
    # The 3-D scene keeps the left 55 % (the colour bar follows), above the slider.
    fig.update_scenes(domain={"x": [0.0, 0.55], "y": [0.12, 1.0]})
    return fig


def write_run_html(outcome: RunOutcome, path: Path) -> Path:
    """Write the interactive page of ``outcome`` to ``path`` (one HTML file, plotly.js
    inlined: it opens offline) and return ``path``.

    Raises :class:`ConfigError` when plotly is not installed (the ``html`` extra).
    """
    fig = build_interactive_figure(outcome)
    path = Path(path)
    fig.write_html(
        path,
        include_plotlyjs=True,
        include_mathjax=False,
        full_html=True,
        div_id=PLOT_DIV_ID,
        auto_play=False,
        config={"responsive": True, "displaylogo": False, "scrollZoom": True},
    )
    return path
