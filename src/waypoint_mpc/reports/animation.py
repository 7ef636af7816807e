"""An animated 3-D page of things moving over time: vehicles, moving obstacles (one
self-contained HTML page, plotly inlined; docs/fleet.md §5).

:func:`animated_tracks_figure` takes any number of :class:`Track` (a name, sample times and
positions, a colour) and the static obstacles, and draws every track's whole path as a thin
line, each track's marker at the slider's time (and the outline of its shape there, for a
track with a ``shape``: a moving obstacle), and a slider with play and pause over evenly
spaced times (at most ``max_frames``). Positions between samples are interpolated
linearly, and held before a track's first sample and after its last. It is the fleet's
``run.html`` and is meant for any other report of several moving things.

plotly is an optional dependency (the ``html`` extra), imported when a page is built.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.reports.interactive import PLOT_DIV_ID, require_plotly
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

MAX_FRAMES = 150
"""Slider frames at most (file size grows with frames x tracks)."""

PALETTE = (
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
    "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f",
)  # fmt: skip
"""Track colours, in turn."""


@dataclass(frozen=True, slots=True, eq=False)
class Track:
    """Something that moves: ``times`` (L,) [s] increasing, ``positions`` (L, 3) [m];
    ``colour`` a CSS colour (``None``: the palette's next); ``size`` the marker size [px];
    ``shape`` a convex shape about the position, outlined at the slider's time (``None``:
    the marker alone)."""

    name: str
    times: FloatArray
    positions: FloatArray
    colour: str | None = None
    size: float = 6.0
    shape: Polytope | None = None


def positions_at(track: Track, times: FloatArray) -> FloatArray:
    """``track``'s positions (len(times), 3) [m] at ``times``, linear between samples and
    held beyond its ends."""
    return np.stack(
        [np.interp(times, track.times, track.positions[:, axis]) for axis in range(3)], axis=1
    )


def _obstacle_lines(obstacles: Sequence[Polytope]) -> FloatArray:
    """Every face outline of ``obstacles`` as one polyline, faces separated by NaN rows."""
    pieces = []
    for o in obstacles:
        for face in o.faces():
            pieces.append(np.vstack([face, face[:1], np.full((1, 3), np.nan)]))
    return np.vstack(pieces) if pieces else np.zeros((0, 3))


def animated_tracks_figure(
    tracks: Sequence[Track],
    obstacles: Sequence[Polytope] = (),
    title: str = "",
    max_frames: int = MAX_FRAMES,
) -> Any:
    """The animated figure (module docstring)."""
    go = require_plotly()
    colours = [t.colour or PALETTE[i % len(PALETTE)] for i, t in enumerate(tracks)]
    end = max((float(t.times[-1]) for t in tracks), default=0.0)
    times = np.linspace(0.0, end, max(2, min(max_frames, int(end * 10) + 1)))
    fig = go.Figure()
    lines = _obstacle_lines(obstacles)
    if lines.size:
        fig.add_trace(
            go.Scatter3d(
                x=lines[:, 0], y=lines[:, 1], z=lines[:, 2], mode="lines",
                line={"color": "#607d8b", "width": 2}, name="obstacles", hoverinfo="skip",
            )
        )  # fmt: skip
    for track, colour in zip(tracks, colours, strict=True):
        p = track.positions
        fig.add_trace(
            go.Scatter3d(
                x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", line={"color": colour, "width": 2},
                name=track.name, legendgroup=track.name, opacity=0.5, hoverinfo="skip",
            )
        )  # fmt: skip
    n_static = len(fig.data)
    where = (
        np.stack([positions_at(t, times) for t in tracks], axis=1)
        if tracks
        else np.zeros((len(times), 0, 3))
    )
    names = [t.name for t in tracks]
    sizes = [t.size for t in tracks]

    def markers(i: int) -> Any:
        here = where[i]
        return go.Scatter3d(
            x=here[:, 0], y=here[:, 1], z=here[:, 2], mode="markers", text=names,
            marker={"color": colours, "size": sizes, "line": {"color": "black", "width": 1}},
            hovertemplate="%{text}<extra>" + f"t = {times[i]:.1f} s" + "</extra>",
            name="now", showlegend=False,
        )  # fmt: skip

    shaped = [(k, _obstacle_lines([t.shape])) for k, t in enumerate(tracks) if t.shape]

    def outlines(i: int) -> Any:
        lines = np.vstack([o + where[i, k] for k, o in shaped])
        return go.Scatter3d(
            x=lines[:, 0], y=lines[:, 1], z=lines[:, 2], mode="lines",
            line={"color": "#37474f", "width": 3}, name="moving shapes", hoverinfo="skip",
        )  # fmt: skip

    def frame(i: int) -> list[Any]:
        return [markers(i), outlines(i)] if shaped else [markers(i)]

    for trace in frame(0):
        fig.add_trace(trace)
    animated = list(range(n_static, len(fig.data)))
    fig.frames = [go.Frame(name=f"{i}", data=frame(i), traces=animated) for i in range(len(times))]
    steps = [
        {
            "method": "animate",
            "label": f"{t:.1f}",
            "args": [[f"{i}"], {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}],
        }
        for i, t in enumerate(times)
    ]
    play = {"frame": {"duration": 80, "redraw": True}, "fromcurrent": True}
    fig.update_layout(
        title={"text": title},
        scene={
            "aspectmode": "data",
            "xaxis_title": "x [m]",
            "yaxis_title": "y [m]",
            "zaxis_title": "z [m]",
        },
        sliders=[{"steps": steps, "currentvalue": {"prefix": "t [s] = "}, "pad": {"t": 30}}],
        updatemenus=[
            {
                "type": "buttons",
                "showactive": False,
                "buttons": [
                    {"label": "play", "method": "animate", "args": [None, play]},
                    {
                        "label": "pause",
                        "method": "animate",
                        "args": [[None], {"mode": "immediate"}],
                    },
                ],
            }
        ],
    )
    return fig


def write_animated_html(fig: Any, path: Path) -> Path:
    """Write ``fig`` as one offline HTML page (plotly.js inlined) and return ``path``."""
    path = Path(path)
    fig.write_html(
        path, include_plotlyjs=True, include_mathjax=False, full_html=True, div_id=PLOT_DIV_ID,
        auto_play=False, config={"responsive": True, "displaylogo": False},
    )  # fmt: skip
    return path
