"""Figures of a run, from results only (plotting never runs inside the simulator)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.simulation import SimulationResult
from waypoint_mpc.world.polytope import Polytope


def _inside_mask(result: SimulationResult, obstacles: Sequence[Polytope]) -> np.ndarray:
    pts = result.path_positions
    mask = np.zeros(len(pts), dtype=bool)
    for o in obstacles:
        mask |= (pts @ o.normals.T - o.offsets).max(axis=1) <= 0.0
    return mask


def run_figure(
    result: SimulationResult,
    mission: Mission,
    obstacles: Sequence[Polytope],
    acceleration_box: AccelerationBox,
    title: str,
    path: Path,
) -> Path:
    """Write one PNG: the 3-D path with obstacles and waypoints, and the commands per axis
    against their limits. The path is drawn red where it is inside an obstacle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(14, 7.5), constrained_layout=True)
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
    w = mission.waypoints
    ax3d.plot(*w.T, "k--", lw=0.8, label="reference polyline")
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
    everything = np.vstack([pts, w, *[o.vertices for o in obstacles]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float((hi - lo).max()) / 2.0, 1.0)
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(max(centre[2] - half, lo[2] - 0.5), centre[2] + half)
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")
    ax3d.legend(loc="upper left", fontsize=8)
    ax3d.set_title(title)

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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
