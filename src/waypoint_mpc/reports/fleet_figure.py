"""``run.png`` of a fleet (docs/fleet.md §5): every vehicle's dense path seen from above,
with its start and goal, the moving obstacles' swept paths and their footprints (and every
vehicle's position) at a few times, and the least distance between any two vehicles over
time against the separation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from waypoint_mpc.evaluation.fleet_runs import FleetOutcome
from waypoint_mpc.reports.animation import PALETTE
from waypoint_mpc.world.motion import MovingObstacle

SNAPSHOTS = 4
"""The times at which run.png draws the moving obstacles' footprints: evenly spaced over
the flight, its start and end included."""

SNAPSHOT_SHADES = ("#cfd8dc", "#90a4ae", "#546e7a", "#263238")
"""The footprints' outline colours, earliest lightest."""


def footprint(obstacle: MovingObstacle, t: float) -> np.ndarray:
    """The obstacle's outline seen from above at the time ``t``: the convex hull of its
    vertices projected on x, y, closed (k + 1, 2) [m], counter-clockwise."""
    from scipy.spatial import ConvexHull

    xy = obstacle.at(t).vertices[:, :2]
    ring = xy[ConvexHull(xy).vertices]
    return np.vstack([ring, ring[:1]])


def snapshot_times(outcome: FleetOutcome, count: int = SNAPSHOTS) -> np.ndarray:
    """``count`` times [s] evenly spaced from 0 to the end of the flight."""
    end = float(outcome.vehicles[0].result.path_times[-1])
    return np.linspace(0.0, end, count)


def separation_over_time(outcome: FleetOutcome) -> tuple[np.ndarray, np.ndarray]:
    """The least distance [m] between any two vehicles at each dense sample of the first
    vehicle's path (the others interpolated there): times (L,) [s], distances (L,)."""
    results = outcome.result.results
    times = results[0].path_times
    stacked = np.stack(
        [
            np.stack([np.interp(times, r.path_times, r.path_positions[:, a]) for a in range(3)], 1)
            for r in results
        ]
    )
    least = np.full(times.shape, np.inf)
    for a in range(len(results) - 1):
        gaps = np.linalg.norm(stacked[a + 1 :] - stacked[a][None], axis=2)
        least = np.minimum(least, gaps.min(axis=0))
    return times, least


def fleet_figure(outcome: FleetOutcome, path: Path) -> Path:
    """Write the fleet's ``run.png`` to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    summary = outcome.summary()["fleet"]
    fig, (top, gap) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.1, 1]})
    for o in outcome.vehicles[0].obstacles:
        lo, hi = o.vertices.min(axis=0), o.vertices.max(axis=0)
        top.add_patch(
            Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], color="#b0bec5", alpha=0.6)
        )
    moving = outcome.scenario.build_moving_obstacles()
    snapshots = snapshot_times(outcome) if moving else np.zeros(0)
    for i, v in enumerate(outcome.vehicles):
        colour = PALETTE[i % len(PALETTE)]
        p = v.result.path_positions
        top.plot(p[:, 0], p[:, 1], color=colour, lw=1.0)
        w = v.mission.waypoints
        top.plot(w[0, 0], w[0, 1], "o", color=colour, ms=4)
        top.plot(w[-1, 0], w[-1, 1], "*", color=colour, ms=7)
        if moving:  # where each vehicle is at the footprints' times
            x = [np.interp(snapshots, v.result.path_times, p[:, a]) for a in range(2)]
            top.scatter(x[0], x[1], c=SNAPSHOT_SHADES[: len(snapshots)], s=10, zorder=3)
    _draw_moving(top, moving, snapshots, outcome.vehicles[0].result.path_times)
    if moving:
        top.legend(loc="upper right", fontsize=7)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title(f"{outcome.scenario.name}: {len(outcome.vehicles)} vehicles (o start, * goal)")
    if len(outcome.vehicles) > 1:
        times, least = separation_over_time(outcome)
        gap.plot(times, least, color="#1565c0", lw=1.2, label="least distance between two vehicles")
        gap.axhline(outcome.result.separation_m, color="#c62828", ls="--", label="separation")
        gap.set_ylim(0.0, max(3.0 * outcome.result.separation_m, 1.0, 1.2 * float(least.min())))
        gap.legend(loc="upper right")
    gap.set_xlabel("t [s]")
    gap.set_ylabel("distance [m]")
    least_m = summary["min_separation_m"]
    gap.set_title(
        f"min separation {least_m if least_m is None else f'{least_m:.3f}'} m, "
        f"{len(summary['collisions'])} collision(s), "
        f"{summary['vehicles_completed']}/{summary['vehicles']} completed"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_moving(
    axes: Any, moving: tuple[MovingObstacle, ...], snapshots: np.ndarray, times: np.ndarray
) -> None:
    """Each moving obstacle's swept path (its reference point over the flight, dashed) and
    its footprint at each snapshot time, shaded from light (early) to dark (late); the
    vehicles' dots at those times carry the same shades."""
    for j, obstacle in enumerate(moving):
        where = obstacle.motion.translation(times)
        axes.plot(
            where[:, 0], where[:, 1], color="#455a64", lw=0.8, ls="--",
            label="moving obstacles' paths" if j == 0 else None,
        )  # fmt: skip
        for k, t in enumerate(snapshots):
            ring = footprint(obstacle, float(t))
            axes.plot(
                ring[:, 0], ring[:, 1], color=SNAPSHOT_SHADES[k % len(SNAPSHOT_SHADES)], lw=1.4,
                label=f"moving obstacles at t = {t:.1f} s" if j == 0 else None,
            )  # fmt: skip
