"""``run.png`` of a fleet (docs/fleet.md §5): every vehicle's dense path seen from above,
with its start and goal, and the least distance between any two vehicles over time
against the separation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from waypoint_mpc.evaluation.fleet_runs import FleetOutcome
from waypoint_mpc.reports.animation import PALETTE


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
    for i, v in enumerate(outcome.vehicles):
        colour = PALETTE[i % len(PALETTE)]
        p = v.result.path_positions
        top.plot(p[:, 0], p[:, 1], color=colour, lw=1.0)
        w = v.mission.waypoints
        top.plot(w[0, 0], w[0, 1], "o", color=colour, ms=4)
        top.plot(w[-1, 0], w[-1, 1], "*", color=colour, ms=7)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title(f"{outcome.scenario.name}: {len(outcome.vehicles)} vehicles (o start, * goal)")
    if len(outcome.vehicles) > 1:
        times, least = separation_over_time(outcome)
        gap.plot(times, least, color="#1565c0", lw=1.2, label="least distance between two vehicles")
        gap.axhline(outcome.result.separation_m, color="#c62828", ls="--", label="separation")
        gap.set_ylim(0.0, max(3.0 * outcome.result.separation_m, 1.0))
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
