"""Judging a run: collisions along the path, clearance, speed per leg, command saturation,
softened and fallback steps, controller timing, and the verdict that sums them up. Pure
functions of a result and its scenario.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.evaluation import path_kernels
from waypoint_mpc.evaluation.estimation_report import estimation_figures, tracking_error_rms
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.simulation import EventKind, ExitStatus, SimulationResult
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SATURATION_TOLERANCE = 1e-6
"""[m/s^2] a command this close to a bound counts as saturated."""

VIOLATION_TOLERANCE = 1e-9
"""[m/s^2] a command beyond a bound by more than this is a violation."""


ENVIRONMENT_TOLERANCE = 1e-3
"""[m] a dense-path sample farther than this outside the environment box counts as having
left it (integration round-off aside, any excursion is reported)."""

STALL_RADIUS = 1.0
"""[m] a vehicle that stays within this distance of where it ended, ..."""

STALL_MIN_TIME = 5.0
"""... for at least this long [s] without completing the mission, has stalled there."""

NEAR_PATH_M = 10.0
"""[m] an obstacle the dense path comes this close to (or meets) gets an
:class:`ObstacleReport`; farther ones count only towards ``min_clearance_m``."""

_CHUNK = 16
"""Consecutive dense-path samples that share one query box of the clearance search."""


class Verdict(enum.Enum):
    """How the mission went, worst first when several apply (the headline names them all)."""

    DIVERGED = "diverged"
    ESTIMATOR_DIVERGED = "estimator-diverged"
    LEFT_ENVIRONMENT = "left-environment"
    COLLIDED = "collided"
    WAYPOINTS_MISSED = "waypoints-missed"
    COMPLETE = "complete"


@dataclass(frozen=True, slots=True)
class Stall:
    """Where an unfinished run came to rest: within ``STALL_RADIUS`` of ``position`` [m]
    (3,) from ``since_s`` [s] to the end, ``distance_to_target_m`` from its target."""

    position: tuple[float, float, float]
    since_s: float
    duration_s: float
    target_waypoint: int
    distance_to_target_m: float


@dataclass(frozen=True, slots=True)
class PlanningReport:
    """The route flown, when one was planned: ``planned_waypoints`` [m] (K lists of 3), the
    user's waypoints among them (``user_waypoints``, rows), the clearance [m] it keeps, the
    via-points inserted and the planner's wall time [s]."""

    planned_waypoints: list[list[float]]
    user_waypoints: list[int]
    clearance_m: float | None
    via_points: int
    planning_time_s: float


@dataclass(frozen=True, slots=True)
class LegReport:
    """One leg ``w_j -> w_{j+1}`` (1-based waypoint numbers, as in the study)."""

    leg: int
    start_waypoint: int
    end_waypoint: int
    duration_s: float | None
    path_length_m: float | None
    mean_speed_mps: float | None
    speed_ratio: float | None


@dataclass(frozen=True, slots=True)
class AxisReport:
    """Commanded acceleration on one axis against its limits [m/s^2]."""

    axis: str
    command_min: float
    command_max: float
    limit_min: float
    limit_max: float
    violated: bool
    saturated_time_s: float


@dataclass(frozen=True, slots=True)
class ObstacleReport:
    """One obstacle the path came within :data:`NEAR_PATH_M` of: whether and how long
    [s] it was inside, how deep [m], and its clearance [m] (0 once it collided)."""

    name: str
    collided: bool
    time_inside_s: float
    max_penetration_m: float
    min_clearance_m: float


@dataclass(frozen=True, slots=True)
class WindReport:
    """The air a run flew through and what it did (a run with a ``wind`` section, from the
    dense log, docs/wind.md §7): the mean wind speed at the vehicle [m/s], the mean wind
    and the realised standard deviation per ground axis [m/s], the largest gust (the
    largest departure of the wind from its run mean) [m/s], the largest drag [N], and how
    far the vehicle strayed from the route flown (the straight legs between its
    waypoints): RMS and largest cross-track distance [m]."""

    mean_speed_mps: float
    mean_mps: tuple[float, float, float]
    sigma_mps: tuple[float, float, float]
    largest_gust_mps: float
    max_aero_force_n: float
    cross_track_rms_m: float
    cross_track_max_m: float


def _cross_track(points: FloatArray, waypoints: FloatArray) -> FloatArray:
    """Distance [m] (n,) of each point (n, 3) from the polyline through ``waypoints``."""
    best = np.full(len(points), np.inf)
    for a, b in itertools.pairwise(waypoints):
        d = b - a
        length2 = float(d @ d)
        s = (
            np.clip((points - a) @ d / length2, 0.0, 1.0)
            if length2 > 0.0
            else np.zeros(len(points))
        )
        best = np.minimum(best, np.linalg.norm(points - a - s[:, None] * d, axis=1))
    return best


def wind_report(result: SimulationResult, mission: Mission) -> WindReport | None:
    """:class:`WindReport` of a run with wind, None without."""
    if "wind" not in result.channels or len(result.channels["wind"]) == 0:
        return None
    wind = result.channels["wind"]
    mean = wind.mean(axis=0)
    off = _cross_track(result.path_positions, mission.waypoints)
    return WindReport(
        mean_speed_mps=float(np.linalg.norm(wind, axis=1).mean()),
        mean_mps=(float(mean[0]), float(mean[1]), float(mean[2])),
        sigma_mps=tuple(float(x) for x in wind.std(axis=0)),  # type: ignore[arg-type]
        largest_gust_mps=float(np.linalg.norm(wind - mean, axis=1).max()),
        max_aero_force_n=float(np.linalg.norm(result.channels["aero_force"], axis=1).max()),
        cross_track_rms_m=float(np.sqrt(np.mean(off**2))),
        cross_track_max_m=float(off.max()),
    )


@dataclass(frozen=True, slots=True)
class RunSummary:
    """The figures of one run; :meth:`to_dict` gives the ``summary.json`` content.

    ``obstacles`` reports, in the world's order, the obstacles the path came within
    :data:`NEAR_PATH_M` of (those it met included): ``obstacles_near_path`` of the
    world's ``obstacles_total``. ``collided``, ``time_inside_s``, ``max_penetration_m``
    and ``min_clearance_m`` are over every obstacle (no farther one can be met, and the
    clearance search widens until it finds the nearest)."""

    scenario: str
    plant: str
    exit_status: str
    exit_message: str
    duration_s: float
    waypoints_reached: int
    waypoints_total: int
    waypoint_times_s: list[float | None]
    mission_time_s: float | None
    collided: bool
    time_inside_s: float
    max_penetration_m: float
    min_clearance_m: float | None
    obstacles: list[ObstacleReport]
    obstacles_total: int
    obstacles_near_path: int
    reference_speed_mps: float
    legs: list[LegReport]
    max_speed_mps: float
    path_length_m: float
    mean_speed_mps: float | None
    mean_speed_ratio: float | None
    axes: list[AxisReport]
    command_violation: bool
    max_environment_excursion_m: float
    softened_steps: int
    max_slack_m: float
    max_slack_obstacles_m: float
    max_slack_ground_m: float
    max_slack_walls_m: float
    overspeed_events: int
    fallback_steps: int
    steps: int
    step_us_median: float
    step_us_p99: float
    solve_us_median: float
    qp_iterations_max: int
    plant_extremes: dict[str, float]
    stall: Stall | None
    planning: PlanningReport | None
    verdict: Verdict
    failures: list[Verdict]
    verdict_message: str
    tracking_error_rms_m: float = 0.0
    estimation_error_rms_m: float | None = None
    estimation_error_rms_mps: float | None = None
    nis_mean: float | None = None
    innovations_consistent: bool | None = None
    estimator_us_median: float | None = None
    wind: WindReport | None = None
    """With a ``wind`` section only (``summary.json`` has no ``wind`` key without one)."""
    moving_obstacles: Any = None
    """With ``moving_obstacles`` only: ``evaluation.moving_report.MovingSummary``
    (``summary.json`` has no such key without them)."""
    map: dict[str, Any] | None = None
    """A mapped flight only (``map.mode`` unknown or partial, docs/unknown.md §5): what
    sensing and mapping did (``summary.json`` has no ``map`` key otherwise)."""

    @property
    def passed(self) -> bool:
        """Flown to the end: every waypoint, no collision, inside the box, no divergence."""
        return self.verdict is Verdict.COMPLETE

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["verdict"] = self.verdict.value
        out["failures"] = [f.value for f in self.failures]
        out["passed"] = self.passed
        if out.get("wind", 0) is None:
            del out["wind"]
        if out.get("moving_obstacles", 0) is None:
            del out["moving_obstacles"]
        if out.get("map", 0) is None:
            del out["map"]
        return out


def _clearances(
    obstacles: ObstacleSet, points: FloatArray, radius: float
) -> tuple[IntArray, FloatArray]:
    """The obstacles whose boxes come within ``radius`` [m] of the samples ``points`` (m, 3),
    ascending, and their distances [m] to the samples: exact where at most ``radius``
    (farther ones are ``inf`` or exact). The samples are queried :data:`_CHUNK` at a time."""
    heads = np.arange(0, points.shape[0], _CHUNK)
    lower = np.minimum.reduceat(points, heads, axis=0) - radius
    upper = np.maximum.reduceat(points, heads, axis=0) + radius
    chunks, near = obstacles.grid.near_boxes(lower, upper)
    order = np.argsort(near, kind="stable")  # by obstacle, chunks ascending within
    return path_kernels.near_distances(
        obstacles.normals,
        obstacles.offsets,
        obstacles.face_starts,
        obstacles.is_box,
        obstacles.lower,
        obstacles.upper,
        obstacles.centres,
        points,
        _CHUNK,
        chunks[order],
        near[order],
        radius,
    )


def _contacts(
    result: SimulationResult, obstacles: ObstacleSet, finite: NDArray[np.bool_]
) -> tuple[dict[int, float], FloatArray]:
    """The time inside [s] of each obstacle the path entered, and each obstacle's deepest
    penetration [m] (n,), from the segments between ``finite`` samples only; a segment can
    meet only an obstacle whose box meets the segment's box."""
    pts = result.path_positions
    if pts.shape[0] >= 2:
        a, b = pts[:-1], pts[1:]
        segments = np.flatnonzero(finite[:-1] & finite[1:])
    else:  # one sample: a segment of no length, for its penetration only
        a = b = pts
        segments = np.zeros(1, dtype=np.int64)
    queries, hits = obstacles.grid.near_boxes(
        np.minimum(a[segments], b[segments]), np.maximum(a[segments], b[segments])
    )
    pair_segments = segments[queries]
    overlap, depth = path_kernels.segment_contacts(
        obstacles.normals,
        obstacles.offsets,
        obstacles.face_starts,
        np.ascontiguousarray(a, dtype=float),
        np.ascontiguousarray(b, dtype=float),
        pair_segments,
        hits,
        len(obstacles),
    )
    time_inside: dict[int, float] = {}
    if pts.shape[0] >= 2:
        dt = np.diff(result.path_times)
        for k in np.unique(hits[overlap > 0.0]).tolist():
            # Over every segment, zeros included, so that numpy's pairwise sum groups the
            # terms as it did when every obstacle was clipped against the whole path.
            share = np.zeros(dt.shape[0])
            mine = hits == k
            share[pair_segments[mine]] = overlap[mine]
            time_inside[k] = float(np.sum(share * dt))
    return time_inside, depth


def _path_collisions(
    result: SimulationResult, obstacles: ObstacleSet
) -> tuple[list[ObstacleReport], float | None]:
    """The reports of the obstacles near the path (see :data:`NEAR_PATH_M`) and the least
    clearance [m] from the path to any obstacle (``None`` without obstacles).

    Only the obstacles the spatial index names near the path are visited. The figures are
    those of ``Polytope``'s ``segment_overlap``, ``penetrations`` and ``min_distance`` over
    the whole path (bit for bit for boxes; see ``path_kernels``). Samples that are not
    finite (a diverged plant's last one) and the segments that end at them are left out."""
    finite = np.all(np.isfinite(result.path_positions), axis=1)
    if len(obstacles) == 0 or not finite.any():
        return [], None
    time_inside, depth = _contacts(result, obstacles, finite)
    collided = {k for k, t in time_inside.items() if t > 0.0}
    collided.update(np.flatnonzero(depth > 0.0).tolist())
    samples = np.ascontiguousarray(result.path_positions[finite], dtype=float)
    ids, distance = _clearances(obstacles, samples, NEAR_PATH_M)
    distance = _hull_checked(obstacles, samples, ids, distance)
    clearance = dict(zip(ids.tolist(), distance.tolist(), strict=True))
    near = sorted(collided | {k for k, d in clearance.items() if d <= NEAR_PATH_M})
    reports = [
        ObstacleReport(
            name=obstacles.names[k],
            collided=k in collided,
            time_inside_s=time_inside.get(k, 0.0),
            max_penetration_m=float(depth[k]),
            min_clearance_m=0.0 if k in collided else clearance[k],
        )
        for k in near
    ]
    if reports:
        return reports, min(r.min_clearance_m for r in reports)
    # Nothing within NEAR_PATH_M: widen the search until the nearest obstacle is inside it
    # (an obstacle within r has its box within r, so the best found is then the minimum).
    radius = NEAR_PATH_M
    while True:
        radius *= 2.0
        ids, distance = _clearances(obstacles, samples, radius)
        distance = _hull_checked(obstacles, samples, ids, distance)
        if distance.size and float(distance.min()) <= radius:
            return [], float(distance.min())


HULL_CHECK_TOLERANCE = 1e-9
"""[m] an obstacle whose face distance is below its vertex box's by more than this has
faces that do not describe its vertices' hull (see :func:`_hull_checked`)."""


def _hull_checked(
    obstacles: ObstacleSet, samples: FloatArray, ids: IntArray, distance: FloatArray
) -> FloatArray:
    """``distance`` (of obstacles ``ids`` to ``samples``), with the exact distance to the
    convex hull of its vertices for every obstacle whose faces say less than its vertices'
    bounding box does.

    The distance to any set containing the vertices' hull is at most the distance to that
    hull, and the vertices' bounding box contains the hull: for faces that describe the
    hull, the box's distance is a lower bound of theirs. Faces that fall below it describe
    a larger body: a thin wedge's faces may place its corners up to ``HULL_TOLERANCE``
    (1e-6 m, ``world.polytope``) past them; thinner wedges are refused when built. Those
    obstacles (rare; none of a consistent world, whose figures stay bit for bit) get the
    hull's exact distance, so the reported clearance is exact to the corners."""
    out = distance
    for slot, k in enumerate(ids.tolist()):
        if obstacles.is_box[k] or not math.isfinite(float(distance[slot])):
            continue
        lower, upper = obstacles.lower[k], obstacles.upper[k]
        box = np.linalg.norm(np.maximum(np.maximum(lower - samples, samples - upper), 0.0), axis=1)
        if float(distance[slot]) >= float(box.min()) - HULL_CHECK_TOLERANCE:
            continue
        start, stop = obstacles.vertex_starts[k], obstacles.vertex_starts[k + 1]
        if out is distance:
            out = distance.copy()
        out[slot] = _hull_distance(obstacles.vertices[start:stop], samples, box)
    return out


def _hull_distance(vertices: FloatArray, samples: FloatArray, lower_bound: FloatArray) -> float:
    """The least distance [m] from ``samples`` (m, 3), all outside the convex hull of
    ``vertices``, to that hull: the nearest of its (triangulated) boundary triangles.
    Samples are visited nearest box first (``lower_bound``, (m,)), and the search stops
    once the box alone is farther than the best found."""
    from scipy.spatial import ConvexHull

    triangles = vertices[ConvexHull(vertices).simplices]  # (t, 3 corners, 3)
    best = math.inf
    order = np.argsort(lower_bound, kind="stable")
    for head in range(0, order.shape[0], 256):
        chunk = order[head : head + 256]
        if float(lower_bound[chunk[0]]) >= best:
            break
        points = samples[chunk]
        for a, b, c in triangles:
            best = min(best, float(_point_triangle_distances(points, a, b, c).min()))
    return best


def _point_triangle_distances(
    points: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray
) -> FloatArray:
    """Distances [m] of ``points`` (m, 3) to the triangle ``a b c`` (closed): the nearest
    point by the triangle's Voronoi regions (Ericson, Real-Time Collision Detection §5.1.5)."""
    ab, ac = b - a, c - a
    ap = points - a
    d1, d2 = ap @ ab, ap @ ac
    bp = points - b
    d3, d4 = bp @ ab, bp @ ac
    cp = points - c
    d5, d6 = cp @ ab, cp @ ac
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # The face region first; the edge and corner regions overwrite it, in the reverse
        # of Ericson's order (a region tested earlier there wins here).
        total = va + vb + vc
        v = np.where(total != 0.0, vb / total, 0.0)
        w = np.where(total != 0.0, vc / total, 0.0)
        closest = a + v[:, None] * ab + w[:, None] * ac
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        on_bc = (va <= 0.0) & (d4 - d3 >= 0.0) & (d5 - d6 >= 0.0)
        closest = np.where(on_bc[:, None], b + t_bc[:, None] * (c - b), closest)
        t_ac = d2 / (d2 - d6)
        on_ac = (vb <= 0.0) & (d2 >= 0.0) & (d6 <= 0.0)
        closest = np.where(on_ac[:, None], a + t_ac[:, None] * ac, closest)
        closest = np.where(((d6 >= 0.0) & (d5 <= d6))[:, None], c, closest)
        t_ab = d1 / (d1 - d3)
        on_ab = (vc <= 0.0) & (d1 >= 0.0) & (d3 <= 0.0)
        closest = np.where(on_ab[:, None], a + t_ab[:, None] * ab, closest)
    closest = np.where(((d3 >= 0.0) & (d4 <= d3))[:, None], b, closest)
    closest = np.where(((d1 <= 0.0) & (d2 <= 0.0))[:, None], a, closest)
    return np.asarray(np.linalg.norm(points - closest, axis=1), dtype=float)


def _legs(result: SimulationResult, times: Sequence[float | None], speed: float) -> list[LegReport]:
    """One report per leg between consecutive waypoints reached at ``times`` [s]."""
    out = []
    t_path, p_path = result.path_times, result.path_positions
    seg_len = np.linalg.norm(np.diff(p_path, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(seg_len)])
    for j in range(len(times) - 1):
        t0, t1 = times[j], times[j + 1]
        if t0 is None or t1 is None or t1 <= t0:
            out.append(LegReport(j + 1, j + 1, j + 2, None, None, None, None))
            continue
        s0, s1 = np.interp([t0, t1], t_path, cumulative)
        length = float(s1 - s0)
        leg_speed = length / (t1 - t0)
        out.append(LegReport(j + 1, j + 1, j + 2, t1 - t0, length, leg_speed, leg_speed / speed))
    return out


def _axes(result: SimulationResult, box: AccelerationBox, period: float) -> list[AxisReport]:
    """Per axis: the commands' range, the limits, violations and time saturated. Under the
    tilt pyramid a lateral command is judged against its own sample's bound ``k (u_z + g)``
    (docs/method.md §8.2); ``limit_min``, ``limit_max`` give the bounding box."""
    out = []
    u = result.accelerations
    lows, highs = box.sample_limits(u) if box.pyramid else (None, None)
    for i, axis in enumerate("xyz"):
        lo, hi = float(box.lower[i]), float(box.upper[i])
        col = u[:, i] if len(u) else np.zeros(1)
        low = lo if lows is None or not len(u) else lows[:, i]
        high = hi if highs is None or not len(u) else highs[:, i]
        saturated = (col <= low + SATURATION_TOLERANCE) | (col >= high - SATURATION_TOLERANCE)
        out.append(
            AxisReport(
                axis=axis,
                command_min=float(col.min()),
                command_max=float(col.max()),
                limit_min=lo,
                limit_max=hi,
                violated=bool(
                    np.any(col < low - VIOLATION_TOLERANCE)
                    or np.any(col > high + VIOLATION_TOLERANCE)
                ),
                saturated_time_s=float(np.count_nonzero(saturated[: len(u)]) * period),
            )
        )
    return out


def _plant_extremes(result: SimulationResult) -> dict[str, float]:
    out: dict[str, float] = {}
    ch = result.channels
    if "tilt" in ch:
        out["tilt_max_deg"] = float(np.degrees(ch["tilt"].max()))
    if "rotor_speeds" in ch:
        out["rotor_speed_min_radps"] = float(ch["rotor_speeds"].min())
        out["rotor_speed_max_radps"] = float(ch["rotor_speeds"].max())
    if "rotor_saturated" in ch:
        dt = np.diff(result.path_times)
        out["rotor_saturation_time_s"] = float(
            np.sum(np.asarray(ch["rotor_saturated"], dtype=float) * dt)
        )
    return out


def _largest(values: FloatArray) -> float:
    return float(values.max()) if len(values) else 0.0


def _stall(
    result: SimulationResult, waypoints: FloatArray, times: Sequence[float | None]
) -> Stall | None:
    """Where the vehicle came to rest, if it did so for ``STALL_MIN_TIME`` short of the
    end; ``waypoints`` (q, 3) and the times [s] they were reached (``None``: not reached)."""
    pts, path_times = result.path_positions, result.path_times
    reached = sum(t is not None for t in times)
    if len(pts) < 2 or reached >= len(waypoints):
        return None
    away = np.linalg.norm(pts - pts[-1], axis=1) > STALL_RADIUS
    moving = np.flatnonzero(away)
    since = float(path_times[moving[-1] + 1]) if len(moving) else float(path_times[0])
    duration = float(path_times[-1]) - since
    if duration < STALL_MIN_TIME:
        return None
    target = reached  # waypoints are reached in order
    end = pts[-1]
    return Stall(
        position=(float(end[0]), float(end[1]), float(end[2])),
        since_s=since,
        duration_s=duration,
        target_waypoint=target + 1,
        distance_to_target_m=float(np.linalg.norm(waypoints[target] - end)),
    )


def _exit_message(result: SimulationResult, reached_all: bool, last: float | None) -> str:
    """Why the simulation stopped, in words; a time limit after every waypoint was reached
    says so (with noisy estimates the vehicle may never settle: the verdict still counts
    the mission complete, and the old wording, "before the mission was complete", read as
    a contradiction of it)."""
    if result.exit_status is ExitStatus.TIME_LIMIT and reached_all and last is not None:
        return (
            f"time limit reached; every waypoint was reached (the last at {last:.1f} s), but "
            "the vehicle never settled there (inside its detection ball, slower than "
            "simulation.settle_speed, for simulation.settle_time)"
        )
    return result.exit_status.message


def _verdict(
    result: SimulationResult,
    reached: int,
    total: int,
    reports: Sequence[ObstacleReport],
    excursion: float,
    stall: Stall | None,
) -> tuple[list[Verdict], str]:
    """The failures of a run, worst first, and a one-line headline naming each of them."""
    failures: list[tuple[Verdict, str]] = []
    if result.exit_status is ExitStatus.PLANT_DIVERGED:
        failures.append((Verdict.DIVERGED, "diverged"))
    if result.exit_status is ExitStatus.ESTIMATOR_DIVERGED:
        failures.append((Verdict.ESTIMATOR_DIVERGED, "the state estimator diverged"))
    if excursion > ENVIRONMENT_TOLERANCE:
        failures.append(
            (Verdict.LEFT_ENVIRONMENT, f"left the environment (by up to {excursion:.2f} m)")
        )
    hit = [r for r in reports if r.collided]
    if hit:
        inside = sum(r.time_inside_s for r in hit)
        depth = max(r.max_penetration_m for r in hit)
        names = ", ".join(r.name for r in hit[:3]) + (", ..." if len(hit) > 3 else "")
        failures.append(
            (Verdict.COLLIDED, f"collided with {names}: {inside:.2f} s inside, {depth:.2f} m deep")
        )
    if reached < total:
        text = f"{reached} of {total} waypoints"
        if stall is not None:
            text += (
                f", stalled {stall.distance_to_target_m:.1f} m from waypoint "
                f"{stall.target_waypoint} for {stall.duration_s:.0f} s"
            )
        failures.append((Verdict.WAYPOINTS_MISSED, text))
    if not failures:
        return [], f"complete: {total} of {total} waypoints, no collision"
    return [v for v, _ in failures], "; ".join(text for _, text in failures)


def summarize(
    result: SimulationResult,
    mission: Mission,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox,
    acceleration_box: AccelerationBox,
    period: float,
    scenario: str = "scenario",
    user_index: Sequence[int] | NDArray[np.int64] | None = None,
    planning: PlanningReport | None = None,
) -> RunSummary:
    """All the figures of a run (see :class:`RunSummary`). Collisions are checked along the
    plant's dense path, segment by segment (exact for the straight pieces between its samples),
    against the obstacles near it only (``obstacles`` may be an ``ObstacleSet`` or any
    sequence of polytopes; its grid finds them).

    ``mission`` is what was flown; when it is a planned route, ``user_index`` gives the row
    of each of the user's waypoints in it, and waypoints, legs and the verdict count the
    user's waypoints only (via-points are the planner's business). ``planning`` describes
    the route."""
    world = as_obstacle_set(obstacles)
    reports, min_clearance = _path_collisions(result, world)
    rows = list(range(mission.n_waypoints)) if user_index is None else [int(i) for i in user_index]
    user_waypoints = mission.waypoints[rows]
    times: list[float | None] = [result.waypoint_times.get(j) for j in rows]
    reached = sum(t is not None for t in times)
    last = times[-1]
    pts = result.path_positions
    excursion = np.maximum(np.maximum(environment.lower - pts, pts - environment.upper), 0.0)
    max_excursion = float(np.linalg.norm(excursion, axis=1).max())
    stall = _stall(result, user_waypoints, times)
    failures, headline = _verdict(result, reached, len(rows), reports, max_excursion, stall)
    axes = _axes(result, acceleration_box, period)
    step_us = result.step_times * 1e6 if result.n_steps else np.zeros(1)
    legs = _legs(result, times, mission.speed)
    # Run-level mean speed: over the legs flown to completion (the path length over their
    # duration; path length / mission time once every waypoint is reached), so a run that
    # stops short is not credited with its hover time.
    done = [leg for leg in legs if leg.duration_s is not None and leg.path_length_m is not None]
    flown_time = sum(leg.duration_s for leg in done if leg.duration_s is not None)
    mean_speed = (
        sum(leg.path_length_m for leg in done if leg.path_length_m is not None) / flown_time
        if flown_time > 0
        else None
    )
    return RunSummary(
        scenario=scenario,
        plant=result.plant,
        exit_status=result.exit_status.value,
        exit_message=_exit_message(result, reached == len(rows), last),
        duration_s=result.duration,
        waypoints_reached=reached,
        waypoints_total=len(rows),
        waypoint_times_s=times,
        mission_time_s=last,
        collided=any(r.collided for r in reports),
        time_inside_s=float(sum(r.time_inside_s for r in reports)),
        max_penetration_m=max((r.max_penetration_m for r in reports), default=0.0),
        min_clearance_m=min_clearance,
        obstacles=reports,
        obstacles_total=len(world),
        obstacles_near_path=len(reports),
        reference_speed_mps=mission.speed,
        legs=legs,
        max_speed_mps=float(np.linalg.norm(result.path_velocities, axis=1).max()),
        path_length_m=float(np.linalg.norm(np.diff(result.path_positions, axis=0), axis=1).sum()),
        mean_speed_mps=mean_speed,
        mean_speed_ratio=None if mean_speed is None else mean_speed / mission.speed,
        axes=axes,
        command_violation=any(a.violated for a in axes),
        max_environment_excursion_m=max_excursion,
        softened_steps=int(result.softened.sum()),
        max_slack_m=float(result.max_slack.max()) if result.n_steps else 0.0,
        max_slack_obstacles_m=_largest(result.slack_of("obstacles")),
        max_slack_ground_m=_largest(result.slack_of("ground")),
        max_slack_walls_m=_largest(result.slack_of("walls")),
        overspeed_events=sum(e.kind is EventKind.OVERSPEED for e in result.events),
        fallback_steps=int(result.fallback.sum()),
        steps=result.n_steps,
        step_us_median=float(np.median(step_us)),
        step_us_p99=float(np.percentile(step_us, 99)),
        solve_us_median=float(np.median(result.solve_times * 1e6)) if result.n_steps else 0.0,
        qp_iterations_max=int(result.iterations.max()) if result.n_steps else 0,
        plant_extremes=_plant_extremes(result),
        stall=stall,
        planning=planning,
        verdict=failures[0] if failures else Verdict.COMPLETE,
        failures=failures,
        verdict_message=headline,
        tracking_error_rms_m=tracking_error_rms(result, mission),
        **asdict(estimation_figures(result)),
        wind=wind_report(result, mission),
    )
