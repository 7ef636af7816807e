"""Run analysis on hand-made results whose answers are known in closed form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from waypoint_mpc.evaluation.analysis import NEAR_PATH_M, STALL_MIN_TIME, Verdict, summarize
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.simulation import ExitStatus, SimulationResult
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

PERIOD = 0.1
BOX = AccelerationBox(np.array([-1.0, -1.0, -7.81]), np.array([1.0, 1.0, 10.0]))
ENV = EnvironmentBox(np.array([-5.0, -5.0, -5.0]), np.array([50.0, 50.0, 50.0]))


def _straight_run(
    start: np.ndarray,
    velocity: np.ndarray,
    duration: float,
    accelerations: np.ndarray | None = None,
    waypoint_times: dict[int, float] | None = None,
) -> SimulationResult:
    """Constant-velocity flight, controller samples every PERIOD, path logged at 100 Hz."""
    K = round(duration / PERIOD)
    t = np.arange(K + 1) * PERIOD
    path_t = np.linspace(0.0, duration, round(duration * 100) + 1)
    u = np.zeros((K, 3)) if accelerations is None else accelerations
    zeros = np.zeros(K)
    return SimulationResult(
        plant="test",
        times=t,
        positions=start + np.outer(t, velocity),
        velocities=np.tile(velocity, (K + 1, 1)),
        accelerations=u,
        thrust_vectors=u + np.array([0, 0, 9.81]),
        tilt_commands=zeros,
        targets=np.ones(K, dtype=np.int64),
        softened=np.zeros(K, dtype=bool),
        max_slack=zeros,
        fallback=np.zeros(K, dtype=bool),
        exitflags=np.ones(K, dtype=np.int64),
        iterations=np.ones(K, dtype=np.int64),
        solve_times=np.full(K, 1e-5),
        step_times=np.linspace(1e-5, 2e-5, K),
        n_perceived=np.zeros(K, dtype=np.int64),
        predictions=np.zeros((K, 20, 3)),
        path_times=path_t,
        path_positions=start + np.outer(path_t, velocity),
        path_velocities=np.tile(velocity, (len(path_t), 1)),
        channels={},
        events=(),
        exit_status=ExitStatus.COMPLETED,
        waypoint_times=waypoint_times or {0: 0.0},
    )


def _mission(points: list[list[float]], speed: float = 2.0) -> Mission:
    return Mission(np.array(points, float), speed, 0.5)


def test_a_straight_pass_through_a_box_gives_the_time_inside_and_the_depth() -> None:
    """Along x at 2 m/s through a 2 m wide box, 0.3 m below its top face: 1 s inside, 0.3 m deep."""
    box = Polytope.from_box([4, -1, 0], [6, 1, 1])
    result = _straight_run(np.array([0.0, 0.0, 0.7]), np.array([2.0, 0.0, 0.0]), 5.0)
    s = summarize(result, _mission([[0, 0, 0.7], [10, 0, 0.7]]), [box], ENV, BOX, PERIOD)
    assert s.collided
    assert s.time_inside_s == pytest.approx(1.0, abs=1e-9)
    assert s.max_penetration_m == pytest.approx(0.3, abs=1e-9)
    assert s.min_clearance_m == 0.0


def test_a_pass_between_samples_is_caught_on_the_segments() -> None:
    """A thin wall crossed between two logged samples is still a collision."""
    wall = Polytope.from_box([1.005, -1, -1], [1.008, 1, 1])
    result = _straight_run(np.zeros(3), np.array([1.0, 0.0, 0.0]), 2.0)
    s = summarize(result, _mission([[0, 0, 0], [2, 0, 0]]), [wall], ENV, BOX, PERIOD)
    assert s.collided
    assert s.time_inside_s == pytest.approx(0.003, rel=1e-6)


def test_clearance_of_a_pass_beside_a_tetrahedron_is_its_closed_form_distance() -> None:
    tetra = Polytope.from_vertices([[0, 2, 0], [1, 2, 0], [0, 3, 0], [0, 2, 1]])
    result = _straight_run(np.array([-3.0, 0.5, 0.0]), np.array([1.0, 0.0, 0.0]), 6.0)
    s = summarize(result, _mission([[-3, 0.5, 0], [3, 0.5, 0]]), [tetra], ENV, BOX, PERIOD)
    assert not s.collided
    assert s.min_clearance_m == pytest.approx(1.5, abs=1e-9)  # the edge y = 2, z = 0


def test_only_obstacles_within_the_near_radius_are_reported_in_the_worlds_order() -> None:
    """Along y = 0, z = 0.5 for x in [0, 10]: a shed crossed, a post 3 m aside, a wall 12 m
    aside (beyond NEAR_PATH_M = 10 m), a mast exactly 10 m aside."""
    wall = Polytope.from_box([2, 12, 0], [4, 14, 1], name="wall")
    shed = Polytope.from_box([4, -1, 0], [6, 1, 1], name="shed")
    post = Polytope.from_box([8, 3, 0], [9, 4, 1], name="post")
    mast = Polytope.from_box([1, -11, 0], [2, -10, 1], name="mast")
    result = _straight_run(np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.0, 0.0]), 10.0)
    mission = _mission([[0, 0, 0.5], [10, 0, 0.5]])
    s = summarize(result, mission, [wall, shed, post, mast], ENV, BOX, PERIOD)
    assert NEAR_PATH_M == 10.0
    assert [r.name for r in s.obstacles] == ["shed", "post", "mast"]
    assert (s.obstacles_total, s.obstacles_near_path) == (4, 3)
    assert [r.min_clearance_m for r in s.obstacles] == [0.0, 3.0, 10.0]
    assert s.obstacles[0].time_inside_s == pytest.approx(2.0)
    data = s.to_dict()
    assert (data["obstacles_total"], data["obstacles_near_path"]) == (4, 3)
    assert [o["name"] for o in data["obstacles"]] == ["shed", "post", "mast"]


def test_the_clearance_to_an_obstacle_beyond_the_near_radius_is_still_exact() -> None:
    """Nothing within 10 m: no reports, and the clearance is the nearest one's, 25 m."""
    far = Polytope.from_box([5, 25, 0], [6, 26, 1], name="far")
    farther = Polytope.from_vertices([[5, 40, 0], [6, 40, 0], [5, 41, 0], [5, 40, 1]])
    result = _straight_run(np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.0, 0.0]), 10.0)
    s = summarize(result, _mission([[0, 0, 0.5], [10, 0, 0.5]]), [farther, far], ENV, BOX, PERIOD)
    assert s.obstacles == [] and (s.obstacles_total, s.obstacles_near_path) == (2, 0)
    assert s.min_clearance_m == 25.0
    assert not s.collided and s.time_inside_s == 0.0 and s.max_penetration_m == 0.0


def test_leg_speeds_come_from_the_waypoint_times() -> None:
    result = _straight_run(
        np.zeros(3), np.array([1.5, 0.0, 0.0]), 4.0, waypoint_times={0: 0.0, 1: 2.0, 2: 4.0}
    )
    s = summarize(
        result, _mission([[0, 0, 0], [3, 0, 0], [6, 0, 0]], speed=2.0), [], ENV, BOX, PERIOD
    )
    assert s.waypoints_reached == 3 and s.mission_time_s == 4.0
    assert [leg.mean_speed_mps for leg in s.legs] == pytest.approx([1.5, 1.5])
    assert [leg.speed_ratio for leg in s.legs] == pytest.approx([0.75, 0.75])
    assert s.min_clearance_m is None  # no obstacles
    assert s.obstacles == [] and (s.obstacles_total, s.obstacles_near_path) == (0, 0)
    # 1.5 m/s for 4 s along x: 6 m in all, all of it on completed legs.
    assert s.path_length_m == pytest.approx(6.0)
    assert s.mean_speed_mps == pytest.approx(1.5)
    assert s.mean_speed_ratio == pytest.approx(0.75)


def test_run_mean_speed_counts_only_the_legs_flown_to_completion() -> None:
    # Waypoint 3 is never reached: the 2 s spent past waypoint 2 are not a leg.
    result = _straight_run(
        np.zeros(3), np.array([1.5, 0.0, 0.0]), 4.0, waypoint_times={0: 0.0, 1: 2.0}
    )
    s = summarize(
        result, _mission([[0, 0, 0], [3, 0, 0], [9, 0, 0]], speed=2.0), [], ENV, BOX, PERIOD
    )
    assert s.path_length_m == pytest.approx(6.0)  # the whole path
    assert s.mean_speed_mps == pytest.approx(1.5)  # 3 m over the 2 s of leg 1
    assert s.mean_speed_ratio == pytest.approx(0.75)


def test_saturation_time_and_violations_per_axis() -> None:
    K = 20
    u = np.zeros((K, 3))
    u[:5, 0] = 1.0  # 0.5 s at the x upper bound
    u[5:8, 1] = -1.0  # 0.3 s at the y lower bound
    u[10, 2] = 10.5  # beyond the z upper bound
    result = _straight_run(np.zeros(3), np.array([1.0, 0.0, 0.0]), K * PERIOD, accelerations=u)
    s = summarize(result, _mission([[0, 0, 0], [2, 0, 0]]), [], ENV, BOX, PERIOD)
    x, y, z = s.axes
    assert x.saturated_time_s == pytest.approx(0.5) and not x.violated
    assert y.saturated_time_s == pytest.approx(0.3) and y.command_min == -1.0
    assert z.violated and z.command_max == 10.5
    assert s.command_violation


def test_unreached_waypoints_leave_legs_and_mission_time_empty() -> None:
    result = _straight_run(np.zeros(3), np.array([1.0, 0.0, 0.0]), 1.0, waypoint_times={0: 0.0})
    s = summarize(result, _mission([[0, 0, 0], [5, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.waypoints_reached == 1 and s.mission_time_s is None
    assert s.legs[0].mean_speed_mps is None
    assert s.mean_speed_mps is None and s.mean_speed_ratio is None


def test_step_time_percentiles_are_in_microseconds() -> None:
    result = _straight_run(np.zeros(3), np.array([1.0, 0.0, 0.0]), 2.0)
    s = summarize(result, _mission([[0, 0, 0], [2, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.step_us_median == pytest.approx(15.0)
    assert s.step_us_p99 == pytest.approx(np.percentile(np.linspace(10, 20, 20), 99))


# --- the verdict ---------------------------------------------------------------------------


def _stalling_run(rest: np.ndarray, fly_time: float, rest_time: float) -> SimulationResult:
    """Fly along x at 1 m/s for ``fly_time``, then sit at ``rest`` for ``rest_time``."""
    flying = _straight_run(np.zeros(3), np.array([1.0, 0.0, 0.0]), fly_time + rest_time)
    path = np.array(flying.path_positions)
    path[flying.path_times >= fly_time] = rest
    return dataclasses.replace(flying, path_positions=path, exit_status=ExitStatus.TIME_LIMIT)


def test_a_clean_complete_run_is_complete_and_passes() -> None:
    result = _straight_run(
        np.zeros(3), np.array([1.0, 0.0, 0.0]), 3.0, waypoint_times={0: 0.0, 1: 3.0}
    )
    s = summarize(result, _mission([[0, 0, 0], [3, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.verdict is Verdict.COMPLETE and s.passed and s.failures == []
    assert s.verdict_message == "complete: 2 of 2 waypoints, no collision"
    assert s.stall is None
    assert s.to_dict()["verdict"] == "complete" and s.to_dict()["passed"] is True


def test_a_time_limit_after_every_waypoint_says_the_vehicle_never_settled() -> None:
    """Every waypoint reached, then the time limit (a noisy estimate keeps the vehicle
    above the settle speed): the verdict is complete, and the exit message says why the
    run went on rather than "before the mission was complete"; short of a waypoint, the
    time limit keeps its own message."""
    done = _straight_run(
        np.zeros(3), np.array([1.0, 0.0, 0.0]), 3.0, waypoint_times={0: 0.0, 1: 2.5}
    )
    late = dataclasses.replace(done, exit_status=ExitStatus.TIME_LIMIT)
    s = summarize(late, _mission([[0, 0, 0], [2.5, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.verdict is Verdict.COMPLETE and s.exit_status == "time-limit"
    assert s.exit_message.startswith(
        "time limit reached; every waypoint was reached (the last at 2.5 s), but the "
        "vehicle never settled there"
    )
    short = dataclasses.replace(late, waypoint_times={0: 0.0})
    s = summarize(short, _mission([[0, 0, 0], [5, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.exit_message == ExitStatus.TIME_LIMIT.message
    s = summarize(done, _mission([[0, 0, 0], [2.5, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.exit_message == ExitStatus.COMPLETED.message


def test_a_collision_is_the_verdict_with_its_time_inside_and_depth() -> None:
    box = Polytope.from_box([4, -1, 0], [6, 1, 1], name="shed")
    result = _straight_run(
        np.array([0.0, 0.0, 0.7]), np.array([2.0, 0.0, 0.0]), 5.0, waypoint_times={0: 0.0, 1: 5.0}
    )
    s = summarize(result, _mission([[0, 0, 0.7], [10, 0, 0.7]]), [box], ENV, BOX, PERIOD)
    assert s.verdict is Verdict.COLLIDED and not s.passed
    assert s.verdict_message == "collided with shed: 1.00 s inside, 0.30 m deep"


def test_leaving_the_environment_is_reported_with_the_largest_excursion() -> None:
    """Along x from 45 m at 1 m/s for 7 s: 2 m beyond the 50 m wall at the end."""
    result = _straight_run(np.array([45.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 7.0)
    s = summarize(result, _mission([[45, 0, 0], [49, 0, 0]]), [], ENV, BOX, PERIOD)
    assert s.failures == [Verdict.LEFT_ENVIRONMENT, Verdict.WAYPOINTS_MISSED]
    assert s.verdict is Verdict.LEFT_ENVIRONMENT
    assert s.verdict_message.startswith("left the environment (by up to 2.00 m); 1 of 2")


def test_a_vehicle_resting_short_of_its_target_has_stalled_there() -> None:
    """4 s of flight to x = 4, then 30 s at rest 6 m short of waypoint 2 at x = 10."""
    rest = np.array([4.0, 0.0, 0.0])
    s = summarize(
        _stalling_run(rest, 4.0, 30.0), _mission([[0, 0, 0], [10, 0, 0]]), [], ENV, BOX, PERIOD
    )
    assert s.verdict is Verdict.WAYPOINTS_MISSED
    assert s.stall is not None
    assert s.stall.position == (4.0, 0.0, 0.0)
    assert s.stall.target_waypoint == 2
    assert s.stall.distance_to_target_m == pytest.approx(6.0)
    # Within STALL_RADIUS (1 m) of the rest point from x = 3 on, i.e. from t = 3 s.
    assert s.stall.since_s == pytest.approx(3.0 + 0.01, abs=0.011)
    assert s.stall.duration_s == pytest.approx(34.0 - s.stall.since_s)
    assert s.verdict_message == "1 of 2 waypoints, stalled 6.0 m from waypoint 2 for 31 s"


def test_a_short_rest_is_no_stall() -> None:
    rest = np.array([4.0, 0.0, 0.0])
    s = summarize(
        _stalling_run(rest, 4.0, STALL_MIN_TIME - 2.0),
        _mission([[0, 0, 0], [10, 0, 0]]),
        [],
        ENV,
        BOX,
        PERIOD,
    )
    assert s.stall is None and s.verdict is Verdict.WAYPOINTS_MISSED


def test_divergence_comes_first_among_several_failures() -> None:
    box = Polytope.from_box([4, -1, 0], [6, 1, 1], name="shed")
    result = dataclasses.replace(
        _straight_run(np.array([0.0, 0.0, 0.7]), np.array([2.0, 0.0, 0.0]), 5.0),
        exit_status=ExitStatus.PLANT_DIVERGED,
    )
    s = summarize(result, _mission([[0, 0, 0.7], [20, 0, 0.7]]), [box], ENV, BOX, PERIOD)
    assert s.failures == [Verdict.DIVERGED, Verdict.COLLIDED, Verdict.WAYPOINTS_MISSED]
    assert s.verdict_message.split("; ")[0] == "diverged"


def test_slack_is_reported_per_kind_and_overspeed_events_are_counted() -> None:
    from waypoint_mpc.simulation import Event, EventKind

    run = _straight_run(
        np.zeros(3), np.array([1.0, 0.0, 0.0]), 1.0, waypoint_times={0: 0.0, 1: 1.0}
    )
    k = run.n_steps
    slacks = {
        "slack_obstacles": np.linspace(0.0, 0.3, k),
        "slack_ground": np.zeros(k),
        "slack_walls": np.full(k, 0.05),
    }
    events = (Event(0.5, EventKind.OVERSPEED, "too fast", 4.2),)
    s = summarize(
        dataclasses.replace(run, events=events, **slacks),
        _mission([[0, 0, 0], [1, 0, 0]]),
        [],
        ENV,
        BOX,
        PERIOD,
    )
    assert s.max_slack_obstacles_m == pytest.approx(0.3)
    assert s.max_slack_ground_m == 0.0
    assert s.max_slack_walls_m == pytest.approx(0.05)
    assert s.overspeed_events == 1
