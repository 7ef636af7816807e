"""Mission: validation, the reference horizon of docs/method.md §5 [4.24-4.25] and the switching
rule [4.27], against hand-computed references and a rollout that flies the reference; and
the braking reference of the separating and corridor modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import (
    HoldState,
    Mission,
    SpeedLimits,
    TargetState,
    advance_target,
    braking_reference,
    corner_speed,
    first_hold,
    reference_horizon,
    timed_switch,
)

A1 = [[0.0, 0.0, 0.0], [8.0, 1.0, 5.0], [8.0, 5.0, 5.0], [25.0, 5.0, 5.0]]
"""Sequence A1 of SCENARIOS.md."""

LINE = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0], [30.0, 0.0, 0.0]]


# --- validation ------------------------------------------------------------------------


def test_valid_mission_is_stored_as_read_only_floats() -> None:
    mission = Mission(A1, speed=3, detection_radius=1)
    assert mission.n_waypoints == 4
    assert mission.waypoints.dtype == np.float64
    assert (mission.speed, mission.detection_radius) == (3.0, 1.0)
    assert isinstance(mission.speed, float)
    with pytest.raises(ValueError, match="read-only"):
        mission.waypoints[0, 0] = 1.0
    np.testing.assert_allclose(mission.leg_lengths, [math.sqrt(64 + 1 + 25), 4.0, 17.0])


@pytest.mark.parametrize(
    "waypoints",
    [
        [[0.0, 0.0, 0.0]],  # a single waypoint
        [[0.0, 0.0], [1.0, 1.0]],  # 2-D
        [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],  # flat list
        np.zeros((2, 3, 1)),
        [[0.0, 0.0, 0.0], [1.0, 1.0]],  # ragged
    ],
)
def test_mission_refuses_fewer_than_two_3d_waypoints(waypoints: object) -> None:
    with pytest.raises(ConfigError, match=r"at least two 3-D waypoints") as info:
        Mission(waypoints, speed=1.0, detection_radius=1.0)  # type: ignore[arg-type]
    assert info.value.field == "mission.waypoints"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_mission_refuses_non_finite_waypoints_and_names_the_row(bad: float) -> None:
    waypoints = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, bad, 2.0]]
    with pytest.raises(ConfigError, match="finite") as info:
        Mission(waypoints, speed=1.0, detection_radius=1.0)
    assert info.value.field == "mission.waypoints[2]"


def test_mission_refuses_a_consecutive_duplicate_and_names_both_indices() -> None:
    waypoints = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [2.0, 0.0, 0.0]]
    with pytest.raises(ConfigError, match="repeats waypoint 1") as info:
        Mission(waypoints, speed=1.0, detection_radius=1.0)
    assert info.value.field == "mission.waypoints[2]"


def test_mission_accepts_a_repeated_but_not_consecutive_waypoint() -> None:
    loop = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert Mission(loop, speed=1.0, detection_radius=1.0).n_waypoints == 3


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf])
def test_mission_refuses_a_speed_that_is_not_finite_and_positive(speed: float) -> None:
    with pytest.raises(ConfigError, match=r"> 0 \[m/s\]") as info:
        Mission(A1, speed=speed, detection_radius=1.0)
    assert info.value.field == "mission.speed"


@pytest.mark.parametrize("radius", [0.0, -0.5, math.nan, math.inf])
def test_mission_refuses_a_detection_radius_that_is_not_finite_and_positive(radius: float) -> None:
    with pytest.raises(ConfigError, match=r"> 0 \[m\]") as info:
        Mission(A1, speed=1.0, detection_radius=radius)
    assert info.value.field == "mission.detection_radius"


# --- reference horizon -----------------------------------------------------------------


def test_reference_horizon_is_a_straight_line_at_v_t_i() -> None:
    p = np.array([1.0, 2.0, 3.0])
    w = np.array([31.0, -38.0, 3.0])  # 50 m away along (3, -4, 0) / 5
    v, T, N = 4.0, 0.1, 20
    ref = reference_horizon(p, w, v, T, N, hover=False)
    assert ref.shape == (N, 3)
    expected = np.array([p + v * i * T * np.array([0.6, -0.8, 0.0]) for i in range(1, N + 1)])
    np.testing.assert_allclose(ref, expected, rtol=0, atol=1e-12)


def test_reference_horizon_steps_are_v_t_long_and_point_at_the_target() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        p, w = rng.normal(scale=5.0, size=(2, 3))
        v, T = rng.uniform(0.5, 5.0), rng.uniform(0.01, 0.2)
        N = int(rng.integers(1, 30))
        if v * T * N >= np.linalg.norm(w - p):
            continue  # keep only unclipped horizons here
        ref = reference_horizon(p, w, v, T, N, hover=False)
        steps = np.diff(np.vstack([p, ref]), axis=0)
        np.testing.assert_allclose(np.linalg.norm(steps, axis=1), v * T, rtol=1e-12)
        unit = (w - p) / np.linalg.norm(w - p)
        np.testing.assert_allclose(steps / (v * T), np.tile(unit, (N, 1)), atol=1e-12)


def test_reference_horizon_stops_at_the_target_without_overshoot() -> None:
    p = np.zeros(3)
    w = np.array([0.0, 0.0, 1.0])
    ref = reference_horizon(p, w, speed=3.0, period=0.1, horizon=8, hover=False)
    # 0.3, 0.6, 0.9, then clipped at the waypoint [4.25].
    np.testing.assert_allclose(ref[:, 2], [0.3, 0.6, 0.9, 1.0, 1.0, 1.0, 1.0, 1.0], atol=1e-15)
    np.testing.assert_array_equal(ref[:, :2], 0.0)
    assert np.all(np.linalg.norm(ref - p, axis=1) <= np.linalg.norm(w - p))
    np.testing.assert_array_equal(ref[3:], np.tile(w, (5, 1)))


def test_reference_horizon_reaching_the_target_exactly_at_a_sample_lands_on_it() -> None:
    ref = reference_horizon([0, 0, 0], [2.0, 0, 0], speed=1.0, period=0.5, horizon=6, hover=False)
    np.testing.assert_allclose(ref[:, 0], [0.5, 1.0, 1.5, 2.0, 2.0, 2.0])


def test_reference_horizon_hovers_at_the_target_when_asked() -> None:
    w = np.array([25.0, 5.0, 5.0])
    ref = reference_horizon([24.5, 5.2, 5.1], w, speed=3.0, period=0.1, horizon=20, hover=True)
    np.testing.assert_array_equal(ref, np.tile(w, (20, 1)))


def test_reference_horizon_at_the_target_stays_there() -> None:
    w = np.array([1.0, 2.0, 3.0])
    ref = reference_horizon(w, w, speed=3.0, period=0.1, horizon=5, hover=False)
    np.testing.assert_array_equal(ref, np.tile(w, (5, 1)))


# --- switching -------------------------------------------------------------------------


def test_first_target_is_the_second_waypoint() -> None:
    assert TargetState() == TargetState(target=1, finished=False)


@pytest.mark.parametrize("eps", [1e-9, 1e-3])
def test_switching_happens_inside_the_ball_and_not_outside(eps: float) -> None:
    mission = Mission(LINE, speed=3.0, detection_radius=1.0)
    start = TargetState()
    inside = advance_target(start, [9.0 + eps, 0.0, 0.0], mission)  # lambda - eps from w2
    assert inside == TargetState(target=2, finished=False)
    outside = advance_target(start, [9.0 - eps, 0.0, 0.0], mission)  # lambda + eps
    assert outside == start
    # Off the line too: distance sqrt(0.6^2 + 0.8^2) = 1 - eps / 1 + eps.
    assert advance_target(start, [10.6, 0.8 - eps, 0.0], mission).target == 2
    assert advance_target(start, [10.6, 0.8 + eps, 0.0], mission).target == 1


def test_switching_on_the_ball_boundary_counts_as_inside() -> None:
    mission = Mission(LINE, speed=3.0, detection_radius=1.0)
    assert advance_target(TargetState(), [9.0, 0.0, 0.0], mission).target == 2


def test_switching_cascades_through_overlapping_balls() -> None:
    waypoints = [[0.0, 0, 0], [5.0, 0, 0], [5.5, 0, 0], [6.0, 0, 0], [20.0, 0, 0]]
    mission = Mission(waypoints, speed=3.0, detection_radius=1.0)
    # 0.4, 0.1 and 0.6 m from w2, w3, w4: all three passed in one call.
    assert advance_target(TargetState(), [5.4, 0.0, 0.0], mission) == TargetState(4, False)
    # Cascading stops at the first ball that does not hold the position.
    assert advance_target(TargetState(), [4.2, 0.0, 0.0], mission) == TargetState(2, False)


def test_reaching_the_last_waypoint_finishes_and_stays_finished() -> None:
    mission = Mission(LINE, speed=3.0, detection_radius=1.0)
    near_end = TargetState(target=3)
    assert advance_target(near_end, [25.0, 0.0, 0.0], mission) == near_end
    done = advance_target(near_end, [29.5, 0.0, 0.0], mission)
    assert done == TargetState(target=3, finished=True)
    # Finished is final: the last waypoint is never left, wherever the vehicle drifts.
    assert advance_target(done, [0.0, 0.0, 0.0], mission) == done
    assert advance_target(done, [100.0, 0.0, 0.0], mission) == done


def test_cascade_into_the_last_ball_finishes_in_one_call() -> None:
    mission = Mission([[0.0, 0, 0], [5.0, 0, 0], [5.5, 0, 0]], speed=1.0, detection_radius=1.0)
    assert advance_target(TargetState(), [5.2, 0.0, 0.0], mission) == TargetState(2, True)


def test_flying_the_reference_visits_every_waypoint_in_order_and_finishes() -> None:
    """Rollout: the vehicle moves to the first reference point each step (perfect tracking)."""
    mission = Mission(A1, speed=3.0, detection_radius=1.0)
    T, N = 0.1, 20
    position = np.array(A1[0])
    state = TargetState()
    switches: list[tuple[int, float]] = []
    for _ in range(1000):
        new = advance_target(state, position, mission)
        if new != state:
            gap = np.linalg.norm(position - mission.waypoints[state.target])
            switches.append((new.target, float(gap)))
            state = new
        ref = reference_horizon(
            position, mission.waypoints[state.target], mission.speed, T, N, hover=state.finished
        )
        if state.finished:
            np.testing.assert_array_equal(ref, np.tile(mission.waypoints[-1], (N, 1)))
            break
        position = ref[0]
    assert state == TargetState(target=3, finished=True)
    assert [target for target, _ in switches] == [2, 3, 3]
    # The switch fires on the first sample inside the ball: at most v T past its edge.
    for _, gap in switches:
        assert 1.0 - 0.3 - 1e-12 <= gap <= 1.0


# --- braking reference (separating and corridor modes) -----------------------------------

BOX = AccelerationBox(np.array([-1.0, -1.0, -7.81]), np.array([1.0, 1.0, 10.0]))


def test_without_limits_the_braking_reference_is_the_study_reference() -> None:
    p, w = np.array([1.0, 2.0, 3.0]), np.array([6.0, -1.0, 4.0])
    reference, speed = braking_reference(p, w, 3.0, 0.1, 20, False, SpeedLimits())
    np.testing.assert_allclose(reference, reference_horizon(p, w, 3.0, 0.1, 20, False), atol=1e-12)
    assert speed == 3.0
    hover, speed = braking_reference(p, w, 3.0, 0.1, 5, True, SpeedLimits())
    np.testing.assert_array_equal(hover, np.tile(w, (5, 1)))
    assert speed == 0.0


def test_the_reference_decelerates_to_a_stop_short_of_the_stop_point() -> None:
    """Stop point 2 m ahead, 1 m/s^2: each stage's speed is min(v, sqrt(2 a (L - s)))."""
    limits = SpeedLimits(deceleration=1.0, stop_at=2.0)
    p, w = np.zeros(3), np.array([10.0, 0.0, 0.0])
    reference, first = braking_reference(p, w, 3.0, 0.1, 40, False, limits)
    s = reference[:, 0]
    assert first == pytest.approx(2.0)  # sqrt(2 * 1 * 2) < 3
    assert np.all(np.diff(s) >= 0.0) and s.max() <= 2.0  # never past the stop point
    assert s[0] == pytest.approx(0.2)
    steps = np.diff(np.concatenate([[0.0], s])) / 0.1
    expected = np.minimum(3.0, np.sqrt(2.0 * np.maximum(2.0 - np.concatenate([[0.0], s[:-1]]), 0)))
    np.testing.assert_allclose(steps[s < 2.0 - 1e-9], expected[s < 2.0 - 1e-9], atol=1e-12)
    np.testing.assert_allclose(reference[:, 1:], 0.0)


def test_the_reference_meets_the_ball_of_an_inner_waypoint_at_the_corner_speed() -> None:
    limits = SpeedLimits(deceleration=0.5, waypoint_at=1.0, waypoint_speed=0.8, cap=2.5)
    reference, first = braking_reference(
        np.zeros(3), np.array([1.5, 0, 0]), 4.0, 0.1, 30, False, limits
    )
    assert first == pytest.approx(min(2.5, math.sqrt(0.8**2 + 2 * 0.5 * 1.0)))
    speeds = np.diff(np.concatenate([[0.0], reference[:, 0]])) / 0.1
    assert np.all(speeds <= 2.5 + 1e-12)  # the cap holds on every stage
    crossing = int(np.argmax(reference[:, 0] >= 1.0))  # first stage past the ball's edge
    assert speeds[crossing] == pytest.approx(0.8, abs=0.15)
    assert reference[-1, 0] == pytest.approx(1.5)  # and it still reaches the waypoint


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        # 90 deg turn in the horizontal plane: lose all of v, at 0.6 x 1 m/s^2 within 0.5 m.
        ([[0, 0, 0], [5, 0, 0], [5, 5, 0]], math.sqrt(2 * 0.6 * 1.0 * 0.5)),
        # 45 deg: the next leg keeps (e_in . e_out) e_out = (0.5, 0.5, 0); u = (0.5, -0.5, 0)
        # is lost, |u| = 1/sqrt 2, and the box allows sqrt 2 along -u/|u| = (-1, 1, 0)/sqrt 2.
        ([[0, 0, 0], [5, 0, 0], [10, 5, 0]], math.sqrt(2 * 0.6 * math.sqrt(2.0) * 0.5) / 0.5**0.5),
        # Straight on: no limit.
        ([[0, 0, 0], [5, 0, 0], [9, 0, 0]], math.inf),
        # Reversal: all of v along -x is lost, as for 90 deg.
        ([[0, 0, 0], [5, 0, 0], [1, 0, 0]], math.sqrt(2 * 0.6 * 1.0 * 0.5)),
        # Down onto a roof, then along it: cancelling the descent uses the +z authority, 10.
        ([[0, 0, 5], [0, 0, 1], [4, 0, 1]], math.sqrt(2 * 0.6 * 10.0 * 0.5)),
    ],
)
def test_corner_speed_cancels_the_lost_velocity_within_the_detection_radius(
    points: list[list[float]], expected: float
) -> None:
    assert corner_speed(np.array(points, float), 1, BOX, 0.6, 0.5) == pytest.approx(expected)


# --- leg speeds and holds (mission.timed_switch) ----------------------------------------------


def _timed(**kwargs: object) -> Mission:
    w = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 0]], float)
    return Mission(w, 2.0, 0.5, **kwargs)  # type: ignore[arg-type]


def test_leg_speeds_and_holds_are_validated_naming_the_entry() -> None:
    assert _timed(leg_speeds=[1.0, None, 3.0]).leg_speeds.tolist() == [1.0, 2.0, 3.0]
    for bad, field in (
        ({"leg_speeds": [1.0, 2.0]}, "mission.leg_speeds"),
        ({"leg_speeds": [1.0, -2.0, 1.0]}, "mission.leg_speeds[1]"),
        ({"leg_speeds": [1.0, math.inf, 1.0]}, "mission.leg_speeds[1]"),
        ({"holds": [0.0, 1.0]}, "mission.holds"),
        ({"holds": [0.0, -1.0, 0.0, 0.0]}, "mission.holds[1]"),
    ):
        with pytest.raises(ConfigError) as info:
            _timed(**bad)
        assert info.value.field == field


def test_a_mission_is_timed_only_with_a_different_speed_or_a_hold() -> None:
    assert not _timed().timed
    assert not _timed(leg_speeds=[2.0, None, 2.0], holds=[0, 0, 0, 0]).timed
    assert _timed(leg_speeds=[2.0, 1.0, 2.0]).timed and _timed(holds=[0, 0, 1, 0]).timed
    m = _timed(leg_speeds=[1.0, 1.5, 3.0])
    assert [m.leg_speed(t) for t in range(4)] == [2.0, 1.0, 1.5, 3.0]
    assert _timed(holds=[0, 0.25, 0, 0]).hold_steps(1, 0.1) == 3  # rounded up to periods
    assert _timed(holds=[0, 0.3, 0, 0]).hold_steps(1, 0.1) == 3  # 0.3 / 0.1 is not 3.0000001


def test_timed_switch_without_holds_is_the_switching_rule() -> None:
    m = _timed(leg_speeds=[1.0, 1.5, 3.0])
    for p in ([0, 0, 0], [3.8, 0, 0], [4, 3.7, 0], [0.1, 4, 0], [2, 2, 0]):
        state = advance_target(TargetState(), p, m)
        timed = timed_switch(TargetState(), HoldState(), p, m, 0, 0.1)
        assert timed.state == state and not timed.holding
        assert timed.speed == m.leg_speed(state.target)


def test_a_hold_keeps_the_target_for_its_time_then_switches() -> None:
    m = _timed(holds=[0, 0, 0.3, 0])
    state, hold = TargetState(), HoldState()
    at_w2 = [4.0, 3.8, 0.0]  # inside w_3's ball (index 2), which holds 0.3 s
    t = timed_switch(state, hold, [3.9, 0, 0], m, 0, 0.1)  # passes w_2 (index 1)
    assert t.state == TargetState(2) and t.stop == 2 and not t.holding
    steps = []
    for k in range(1, 6):
        t = timed_switch(t.state, t.hold, at_w2, m, k, 0.1)
        steps.append((t.state.target, t.holding))
    # Reached at step 1, held at steps 1, 2, 3 (0.3 s), switched on at step 4, never again.
    assert steps == [(2, True), (2, True), (2, True), (3, False), (3, False)]
    assert t.hold == HoldState(-1, 0, 2)


def test_switching_never_runs_past_a_hold_waypoint() -> None:
    w = np.array([[0, 0, 0], [1, 0, 0], [1.1, 0, 0], [1.2, 0, 0], [5, 0, 0]], float)
    m = Mission(w, 1.0, 0.5, holds=np.array([0, 0, 2.0, 0, 0]))
    # Inside three balls at once: the plain rule passes all three; with the hold, it stops.
    assert advance_target(TargetState(), [1.1, 0, 0], m) == TargetState(4)
    t = timed_switch(TargetState(), HoldState(), [1.1, 0, 0], m, 0, 0.1)
    assert t.state == TargetState(2) and t.holding and t.hold.release == 20


def test_a_hold_at_the_start_waits_before_the_first_leg() -> None:
    m = _timed(holds=[0.2, 0, 0, 0])
    state, hold = first_hold(m, 0.1)
    assert state == TargetState(0) and hold == HoldState(0, 2, 0)
    held = [timed_switch(state, hold, [0, 0, 0], m, k, 0.1) for k in range(3)]
    assert [(h.state.target, h.holding) for h in held] == [(0, True), (0, True), (1, False)]


def test_a_hold_at_the_last_waypoint_just_finishes() -> None:
    m = _timed(holds=[0, 0, 0, 5.0])
    t = timed_switch(TargetState(3), HoldState(), [0, 4, 0], m, 7, 0.1)
    assert t.state == TargetState(3, finished=True) and not t.holding
