"""Closed loop: the reference scenarios on both plants, exit statuses, events; the avoidance
modes, the slack of each kind in the log, the overspeed event."""

from __future__ import annotations

import numpy as np
import pytest

from waypoint_mpc.evaluation.analysis import summarize
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import EventKind, ExitStatus, SimulationConfig, simulate, speed_bound
from waypoint_mpc.vehicles.point_mass import PointMassPlant

BUILDINGS = [((2, 1, 0), (4, 11, 10)), ((7, 1, 0), (9, 11, 10)), ((12, 1, 0), (14, 11, 10))]


def _inside_any_building(points: np.ndarray) -> np.ndarray:
    inside = np.zeros(len(points), dtype=bool)
    for lo, hi in BUILDINGS:
        inside |= np.all((points > np.array(lo)) & (points < np.array(hi)), axis=1)
    return inside


def _resampled_parabolas(
    result, disturbance: np.ndarray, period: float, per_step: int = 100
) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The point mass's path rebuilt from the controller samples and the commands alone."""
    tau = np.linspace(0.0, period, per_step, endpoint=False)
    pieces = []
    for k in range(result.n_steps):
        a = result.accelerations[k] + disturbance  # u already includes gravity; F_d / m with m = 1
        pieces.append(
            result.positions[k] + np.outer(tau, result.velocities[k]) + 0.5 * np.outer(tau**2, a)
        )
    return np.vstack(pieces)


def test_roof_inspection_on_the_point_mass_visits_all_15_waypoints_and_no_building() -> None:
    outcome = run_scenario(load_scenario("roof-inspection", ["plant=point-mass"]))
    s, result = outcome.summary, outcome.result
    assert result.exit_status is ExitStatus.COMPLETED
    assert s.waypoints_reached == s.waypoints_total == 15
    times = [t for t in s.waypoint_times_s if t is not None]
    assert times == sorted(times)
    # Independent collision check: the parabolas between samples at 1 kHz.
    path = _resampled_parabolas(result, np.array([0.0, 0.3, 0.0]), 0.1)
    assert not _inside_any_building(path).any()
    assert not s.collided and s.max_penetration_m == 0.0 and s.min_clearance_m > 0.0
    assert not s.command_violation
    assert s.softened_steps == 0 and s.fallback_steps == 0


def test_roof_inspection_without_avoidance_completes_and_reports_what_happened() -> None:
    outcome = run_scenario(
        load_scenario("roof-inspection", ["plant=point-mass", "controller.perception_radius=0"])
    )
    s, result = outcome.summary, outcome.result
    assert result.exit_status in (ExitStatus.COMPLETED, ExitStatus.TIME_LIMIT)
    path = _resampled_parabolas(result, np.array([0.0, 0.3, 0.0]), 0.1)
    entered = _inside_any_building(path)
    assert s.collided == bool(entered.any())
    assert s.time_inside_s == pytest.approx(entered.sum() * 1e-3, abs=0.02)
    assert int(result.n_perceived.max()) == 0  # perception is off: no face was ever imposed


@pytest.mark.slow
def test_roof_inspection_on_the_quadrotor_visits_all_15_waypoints_and_no_building() -> None:
    outcome = run_scenario(load_scenario("roof-inspection", ["plant=quadrotor"]))
    s, result = outcome.summary, outcome.result
    assert result.plant == "quadrotor"
    assert result.exit_status is ExitStatus.COMPLETED
    assert s.waypoints_reached == 15
    assert not _inside_any_building(result.path_positions).any()
    assert not s.collided
    assert not s.command_violation
    assert {"tilt_max_deg", "rotor_speed_max_radps", "rotor_saturation_time_s"} <= set(
        s.plant_extremes
    )
    # The MPC's thrust box keeps the tilt within docs/method.md §8's prism (35 deg) with margin.
    assert s.plant_extremes["tilt_max_deg"] < 35.0


def test_a_vehicle_too_fast_to_stop_softens_the_qp_and_the_events_say_so() -> None:
    outcome = run_scenario(
        load_scenario(
            "thesis-a2", ["plant=point-mass", "mission.speed=5", "controller.perception_radius=0.1"]
        )
    )
    result = outcome.result
    softened = [e for e in result.events if e.kind is EventKind.SOFTENED]
    assert len(softened) == int(result.softened.sum()) >= 1
    assert all(e.value > 0 for e in softened)
    assert outcome.summary.max_slack_m == pytest.approx(max(e.value for e in softened))
    assert outcome.summary.fallback_steps == 0


def test_time_limit_stops_the_run_with_its_status() -> None:
    scenario = load_scenario("thesis-a1", ["plant=point-mass", "simulation.max_time=2.0"])
    outcome = run_scenario(scenario)
    assert outcome.result.exit_status is ExitStatus.TIME_LIMIT
    assert outcome.result.duration == pytest.approx(2.0)
    assert outcome.summary.waypoints_reached < 4


def test_a_gale_pushes_the_vehicle_out_of_the_environment_and_stops_the_run() -> None:
    scenario = load_scenario("thesis-a1", ["plant=point-mass", "disturbance.force=[-40, 0, 0]"])
    outcome = run_scenario(scenario)
    assert outcome.result.exit_status is ExitStatus.LEFT_ENVIRONMENT
    assert outcome.summary.max_environment_excursion_m > 5.0


def test_a_diverging_plant_stops_the_run_with_plant_diverged() -> None:
    scenario = load_scenario("thesis-a1", ["plant=point-mass"])
    controller = scenario.build_controller()
    plant = PointMassPlant(1.0, scenario.build_disturbance(), speed_guard=1.0)
    result = simulate(controller, plant, SimulationConfig())
    assert result.exit_status is ExitStatus.PLANT_DIVERGED
    assert any(e.kind is EventKind.PLANT and "speed" in e.message for e in result.events)


def test_summary_reached_waypoints_match_the_switching_rule_on_the_path() -> None:
    outcome = run_scenario(load_scenario("thesis-a1", ["plant=point-mass"]))
    mission = outcome.mission
    for j, t in enumerate(outcome.summary.waypoint_times_s[1:], start=1):
        assert t is not None
        k = round(t / 0.1)
        # At the switching sample the vehicle is inside the detection ball.
        assert (
            np.linalg.norm(outcome.result.positions[k] - mission.waypoints[j])
            <= mission.detection_radius + 1e-12
        )


def test_summary_from_the_result_is_reproducible() -> None:
    scenario = load_scenario("thesis-a2", ["plant=point-mass"])
    a = run_scenario(scenario)
    controller = scenario.build_controller()
    b = summarize(
        a.result,
        a.mission,
        a.obstacles,
        controller.config.environment,
        a.acceleration_box,
        0.1,
        scenario.name,
    )
    assert a.summary.to_dict() | {
        "step_us_median": 0,
        "step_us_p99": 0,
        "solve_us_median": 0,
    } == b.to_dict() | {
        "step_us_median": 0,
        "step_us_p99": 0,
        "solve_us_median": 0,
    }


def test_a_quadrotor_blown_past_its_speed_guard_stops_with_plant_diverged() -> None:
    # 900 N on 1 kg (inside the loader's 1000 m/s^2 budget): 50 m/s within 0.06 s.
    scenario = load_scenario("thesis-a1", ["plant=quadrotor", "disturbance.force=[900, 0, 0]"])
    outcome = run_scenario(scenario)
    result = outcome.result
    assert result.exit_status is ExitStatus.PLANT_DIVERGED
    assert result.n_steps == 1  # stopped within the first period, not after garbage
    assert any(e.kind is EventKind.PLANT and "speed" in e.message for e in result.events)
    assert np.all(np.isfinite(result.path_positions))


# --- the avoidance modes in closed loop, slack per kind, overspeed ---------------------------


@pytest.mark.parametrize("mode", ["separating", "corridor"])
def test_roof_inspection_in_the_new_modes_visits_every_waypoint_and_no_building(mode: str) -> None:
    from waypoint_mpc.experiments.bench.avoidance import leg_corridors

    scenario = load_scenario(
        "roof-inspection", ["plant=point-mass", f"controller.avoidance={mode}"]
    )
    mission, obstacles = scenario.build_mission(), scenario.build_obstacles()
    controller = GuidanceController(
        scenario.build_controller_config(),
        mission,
        obstacles,
        corridors=leg_corridors(mission, obstacles),
    )
    result = simulate(controller, scenario.build_plant(), scenario.build_simulation_config())
    assert result.exit_status is ExitStatus.COMPLETED
    assert max(result.targets) == 14
    path = _resampled_parabolas(result, np.array([0.0, 0.3, 0.0]), 0.1)
    assert not _inside_any_building(path).any()
    assert not result.softened.any() and not result.fallback.any()
    assert (result.n_perceived > 0).any() == (mode == "separating")


def test_softened_steps_log_the_slack_of_each_kind() -> None:
    """Sequence A2 at 5 m/s, perception 0.1 m (the study's face rule): the roof face is met
    too late; the obstacle slack is what the softened steps spend, the ground and the walls
    none, and the log and the events say so."""
    scenario = load_scenario(
        "thesis-a2", ["plant=point-mass", "mission.speed=5", "controller.perception_radius=0.1"]
    )
    result = simulate(
        scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
    )
    softened = result.softened
    assert softened.any()
    table = result.table()
    for kind in ("obstacles", "ground", "walls"):
        np.testing.assert_array_equal(table[f"slack_{kind}_m"], result.slack_of(kind))
    assert np.all(result.slack_of("obstacles")[softened] > 0.0)
    assert not result.slack_of("obstacles")[~softened].any()
    assert not result.slack_of("ground").any() and not result.slack_of("walls").any()
    event = next(e for e in result.events if e.kind is EventKind.SOFTENED)
    assert "obstacles" in event.message and "ground 0 m" in event.message


def test_a_speed_beyond_the_bound_is_one_event_per_episode_with_its_peak() -> None:
    """Thrown at 6 m/s on a 2 m/s mission (bound 1.5 v + 0.5 = 3.5 m/s): one overspeed event
    at t = 0, its value the episode's peak speed (the run's), and none once the speed is back
    under the bound."""
    scenario = load_scenario("thesis-a1", ["plant=point-mass", "mission.speed=2"])
    controller = scenario.build_controller()
    result = simulate(
        controller,
        scenario.build_plant(),
        SimulationConfig(max_time=10.0),
        initial_velocity=np.array([0.0, 6.0, 0.0]),
    )
    assert speed_bound(2.0) == 3.5
    (event,) = [e for e in result.events if e.kind is EventKind.OVERSPEED]
    speeds = np.linalg.norm(result.path_velocities, axis=1)
    assert event.time == 0.0 and event.value == pytest.approx(speeds.max()) and event.value >= 6.0
    assert "3.5 m/s" in event.message
    times = [e.time for e in result.events]
    assert times == sorted(times)
    assert speeds[-1] < 3.5


def test_a_run_without_overspeed_records_none() -> None:
    scenario = load_scenario("thesis-a1", ["plant=point-mass"])
    result = simulate(
        scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
    )
    assert not [e for e in result.events if e.kind is EventKind.OVERSPEED]


def test_the_default_time_limit_allows_for_slow_legs_and_holds() -> None:
    """Two legs of 10 m at v = 2: 3 x 20 / 2 + 20 = 50 s; with the first leg at 1 m/s and a
    5 s hold: 3 x (10/1 + 10/2) + 5 + 20 = 70 s."""
    from waypoint_mpc.guidance.constraints import ThrustBox
    from waypoint_mpc.guidance.controller import ControllerConfig
    from waypoint_mpc.guidance.mission import Mission
    from waypoint_mpc.simulation import default_time_limit
    from waypoint_mpc.world.environment import EnvironmentBox

    config = ControllerConfig(
        environment=EnvironmentBox(np.array([-5.0, -5, -5]), np.array([30.0, 30, 30])),
        thrust=ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])),
    )
    w = np.array([[0.0, 0, 1], [10.0, 0, 1], [10.0, 10, 1]])
    plain = GuidanceController(config, Mission(w, 2.0, 0.5))
    assert default_time_limit(plain) == pytest.approx(50.0)
    timed = Mission(w, 2.0, 0.5, leg_speeds=np.array([1.0, 2.0]), holds=np.array([0, 5.0, 0]))
    assert default_time_limit(GuidanceController(config, timed)) == pytest.approx(70.0)
