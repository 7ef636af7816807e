"""Sensors, latency, the estimator in the loop and offset-free MPC (docs/method.md §13):
the ``sensors`` section and its bad input, the sensors' own statistics, the command FIFO,
the exact path left as it was, the offset a noisy estimate leaves without a disturbance
model and its removal with one, the wall case without being told the wind, and the
estimator's own verdict."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.estimation_report import (
    NIS_DEGREES,
    estimation_figures,
    nis_bounds,
)
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.scenarios.loading import apply_override, scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import (
    EstimatorKind,
    ExitStatus,
    SensingConfig,
    SimulationConfig,
    estimator_settings_for,
    simulate,
)
from waypoint_mpc.vehicles.base import FlightSegment
from waypoint_mpc.vehicles.point_mass import PointMassState
from waypoint_mpc.vehicles.sensors import GnssModel, ImuModel, SensorSimulator, SensorSuite

WAYPOINT = [10.0, 10.0, 5.0]
HOVER: dict[str, Any] = {
    "name": "hover-in-wind",
    "plant": "point-mass",
    "mission": {"speed": 1.0, "waypoints": [WAYPOINT, [10.0, 10.0, 5.0001]]},
    "environment": {"min": [0, 0, 0], "max": [20, 20, 20]},
    "disturbance": {"force": [0.5, 0.0, 0.0]},
    "planning": {"enabled": False},
    "simulation": {"max_time": 40, "settle_time": 1000},
    # The study's Table A box (1 m/s^2 sideways): the spiky-estimate case below saturates it.
    "controller": {"thrust": {"min": [-1, -1, 2], "max": [1, 1, 19.81]}},
}


def scenario(base: dict[str, Any], *overrides: str) -> Scenario:
    data = base
    for assignment in overrides:
        data = apply_override(data, assignment)
    return Scenario.model_validate(data)


def test_the_px4_preset_is_ekf2s_defaults_as_densities_at_its_100_hz_step() -> None:
    suite = scenario(HOVER, "sensors.preset=px4-defaults").sensors.build()
    assert suite is not None
    g, imu = suite.gnss, suite.imu
    # EKF2_GPS_P_NOISE, EKF2_GPS_V_NOISE, EKF2_GPS_DELAY
    assert (g.position_noise_m, g.velocity_noise_mps, g.delay_s) == (0.5, 0.3, 0.11)
    # EKF2_ACC_NOISE 0.35, EKF2_GYR_NOISE 0.015, EKF2_ACC_B_NOISE 0.003, EKF2_GYR_B_NOISE
    # 0.001, each times sqrt(0.01 s); at 100 Hz a sample's noise is EKF2_ACC_NOISE again.
    assert imu.accelerometer_noise_density == pytest.approx(0.035)
    assert imu.gyro_noise_density == pytest.approx(0.0015)
    assert imu.accelerometer_bias_random_walk == pytest.approx(0.0003)
    assert imu.gyro_bias_random_walk == pytest.approx(0.0001)
    assert imu.accelerometer_sigma_mps2 == pytest.approx(0.35)
    over = scenario(HOVER, "sensors.preset=px4-defaults", "sensors.gnss.delay_s=0.2")
    assert over.sensors.build().gnss.delay_s == 0.2  # type: ignore[union-attr]
    assert scenario(HOVER).sensors.build() is None  # ideal: no sensors


def test_the_sensors_read_the_flight_with_the_noise_they_are_given() -> None:
    """A point mass accelerating at 1 m/s^2 along x for 20 s: the IMU's samples scatter
    about the specific force with the density's sigma, the fixes about the path with
    theirs (4000 IMU and 100 fix samples: the sample sigmas are within 3 % and 15 %)."""
    suite = SensorSuite(
        GnssModel(position_noise_m=0.5, velocity_noise_mps=0.3, rate_hz=5.0, delay_s=0.0),
        ImuModel(
            accelerometer_noise_density=0.035,
            accelerometer_bias_random_walk=0.0,
            rate_hz=100.0,
        ),
        seed=3,
    )
    sensors = SensorSimulator(suite, gravity=9.81)
    forces, fixes, truth = [], [], []
    for k in range(200):
        t0 = 0.1 * k
        times = np.linspace(0.01, 0.1, 10)
        v = np.array([1.0 * t0, 0.0, 0.0]) + np.outer(times, [1.0, 0.0, 0.0])
        p = np.outer(0.5 * (t0 + times) ** 2, [1.0, 0.0, 0.0])
        segment = FlightSegment(PointMassState(p[-1], v[-1]), times, p, v)
        r = sensors.read(t0, np.array([t0, 0.0, 0.0]), segment)
        forces.append(r.specific_forces)
        fixes.append(
            r.fix_positions - p[np.isin(np.round(times + t0, 9), np.round(r.fix_times, 9))]
        )
        truth.append(r.fix_times)
    f = np.vstack(forces) - np.array([1.0, 0.0, 9.81])
    assert np.std(f) == pytest.approx(0.35, rel=0.03)
    e = np.vstack(fixes)
    assert len(e) == 100 and np.std(e) == pytest.approx(0.5, rel=0.15)


def test_the_receiver_delivers_each_fix_once_its_delay_after_its_stamp() -> None:
    """GNSS at 5 Hz late by 110 ms, read over 0.1 s segments: by hand, the fix stamped at
    0.2 j s arrives at 0.2 j + 0.11 s, so it is delivered by the segment ending at the
    first multiple of 0.1 s after that (0.2 j + 0.2 s), with the values it measured."""
    suite = SensorSuite(GnssModel(delay_s=0.11), ImuModel(), seed=2)
    sensors = SensorSimulator(suite, gravity=9.81)
    times = np.linspace(0.01, 0.1, 10)
    measured, delivered = [], []
    for k in range(20):
        t0 = 0.1 * k
        p = np.outer(np.ones(10), [t0, 0.0, 0.0])
        segment = FlightSegment(PointMassState(p[-1], np.zeros(3)), times, p, 0.0 * p)
        r = sensors.read(t0, np.zeros(3), segment)
        measured.append(np.column_stack([r.fix_times, r.fix_positions, r.fix_velocities]))
        delivered.append(r.delivered_fixes)
        for stamp in r.delivered_fixes[:, 0]:
            assert round(stamp + 0.2, 9) == round(t0 + 0.1, 9)
    # The fixes stamped 0.2 .. 1.8 s (arriving by 1.91 s <= 2.0 s), in order, once; the
    # one stamped 2.0 s is still on its way.
    np.testing.assert_array_equal(np.vstack(delivered), np.vstack(measured)[:9])
    assert len(np.vstack(measured)) == 10


def refusal(*overrides: str) -> str:
    """The message of the ScenarioError that loading ``HOVER`` with ``overrides`` raises."""
    data = HOVER
    for assignment in overrides:
        data = apply_override(data, assignment)
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data)
    return str(caught.value)


def test_bad_sensing_input_is_refused_with_the_field_and_the_reason() -> None:
    px4 = "sensors.preset=px4-defaults"
    cases = [
        (
            (px4, "sensors.gnss.position_noise_m=-0.1"),
            ("sensors.gnss.position_noise_m", "greater than or equal to 0"),
        ),
        (
            (px4, "sensors.imu.gyro_noise_density=-1"),
            ("sensors.imu.gyro_noise_density", "greater than or equal to 0"),
        ),
        ((px4, "sensors.gnss.delay_s=2"), ("sensors.gnss.delay_s", "less than or equal to 1")),
        (("sensors.gnss.delay_s=0.1",), ("sensors", "ideal sensors have nothing to override")),
        (
            ("simulation.command_delay_s=0.05",),
            ("simulation.command_delay_s", "whole number of controller periods"),
        ),
        (("controller.estimator=kalman",), ("controller.estimator", "no sensors to feed it")),
        (
            (px4, "sensors.gnss.rate_hz=3"),
            ("sensors.gnss.rate_hz", "must divide simulation.log_rate"),
        ),
        (
            (px4, "controller.period=0.015"),
            ("sensors.imu.rate_hz", "whole number of samples per controller period"),
        ),
    ]
    for overrides, (field, reason) in cases:
        message = refusal(*overrides)
        assert field in message and reason in message, message
    with pytest.raises(ConfigError, match=r"sensors\.gnss\.delay_s.*>= 0"):
        GnssModel(delay_s=-0.01)
    with pytest.raises(ConfigError, match=r"controller\.estimator.*no sensors"):
        SensingConfig(estimator=EstimatorKind.KALMAN)
    controller = scenario(HOVER).build_controller()
    with pytest.raises(ConfigError, match=r"disturbance estimate.*3 finite numbers"):
        controller.step(WAYPOINT, [0.0, 0.0, 0.0], [float("nan"), 0.0, 0.0])


def test_without_sensing_the_run_is_the_exact_loop_and_a_command_delay_shifts_it() -> None:
    """No sensors section: the study's loop (no estimation log). A delay of two periods: the
    plant flies hover for two periods, then the commands of the undelayed run's... own
    controller, which sees a different state: checked against the FIFO directly."""
    s = scenario(HOVER, "simulation.max_time=2")
    assert s.build_sensing() is None
    plain = run_scenario(s).result
    assert plain.estimation is None
    delayed = run_scenario(
        scenario(HOVER, "simulation.max_time=2", "simulation.command_delay_s=0.2")
    )
    r = delayed.result
    # The first two periods fly the hover command: only the wind accelerates the vehicle.
    np.testing.assert_allclose(r.velocities[2], [2 * 0.1 * 0.5, 0.0, 0.0], atol=1e-12)
    # From then on, period k flies the command of step k - 2.
    a = np.diff(r.velocities, axis=0) / 0.1 - [0.5, 0.0, -9.81] - [0, 0, 9.81]
    np.testing.assert_allclose(a[2:], r.accelerations[:-2], atol=1e-9)


def steady_offset(s: Scenario, sensing: SensingConfig | None = None) -> tuple[float, float]:
    """(the mean x offset [m] of the state the controller was given, the true one), over
    the last 30 s of a 40 s hover (``sensing``: in place of the scenario's)."""
    if sensing is None:
        r = run_scenario(s).result
    else:
        r = simulate(
            s.build_controller(), s.build_plant(), s.build_simulation_config(), sensing=sensing
        )
    given = r.positions if r.estimation is None else r.estimation.positions
    return float(np.mean(given[100:-1, 0]) - WAYPOINT[0]), float(
        np.mean(r.positions[100:, 0]) - WAYPOINT[0]
    )


@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_a_constant_force_is_held_with_either_model_and_a_spiky_estimate_needs_the_model(
    plant: str,
) -> None:
    """0.5 N on 1 kg, px4-defaults sensors, the Kalman estimator (seeded). The estimate is
    held at the waypoint with and without the model (the mean of 300 samples correlated
    over ~1 s: its sigma is ~0.05 m, so 0.08 m bounds it). A filter tuned with q_v = 0.3
    (the attitude lag counted as unmodelled, method.md §13.2) gives a spiky estimate:
    without the model the MPC reads the disturbance from its last increment, whose spikes
    saturate the 1 m/s^2 horizontal box on one side more than the other, and the estimate
    is held ~0.2 m downwind; with it, at the waypoint. On the exact state both are
    offset-free (the incremental model), the observer's within 1 mm."""
    sensed = ("sensors.preset=px4-defaults", "controller.estimator=kalman", f"plant={plant}")
    plain = scenario(HOVER, *sensed)
    modelled = scenario(HOVER, *sensed, "controller.disturbance_model=estimated")
    none, _ = steady_offset(plain)
    held, true = steady_offset(modelled)
    assert abs(none) < 0.08 and abs(held) < 0.08, (none, held)
    assert abs(true) < 0.15  # what is left is the estimate's own error (GNSS noise)
    spiky: list[float] = []
    for s in (plain, modelled):
        sensing = s.build_sensing()
        assert sensing is not None and sensing.sensors is not None
        settings = dataclasses.replace(
            estimator_settings_for(sensing.sensors), unmodelled_acceleration_density=0.3
        )
        spiky.append(steady_offset(s, dataclasses.replace(sensing, estimator_settings=settings))[0])
    assert spiky[0] > 0.15 and abs(spiky[1]) < 0.08, spiky
    _, exact = steady_offset(
        scenario(
            HOVER,
            f"plant={plant}",
            "controller.disturbance_model=estimated",
            "simulation.max_time=20",
        )
    )
    assert abs(exact) < 1e-3


def test_the_wall_case_completes_with_the_estimated_disturbance_and_no_known_wind() -> None:
    from tests.test_braking_wind import WALL_CASE

    s = scenario(WALL_CASE, "controller.disturbance_model=estimated")
    assert s.build_controller_config().known_disturbance == (0.0, 0.0, 0.0)
    outcome = run_scenario(s)
    assert outcome.summary.passed, outcome.summary.verdict_message
    assert float(outcome.result.positions[:, 0].max()) < 100.0


def test_a_diverging_filter_ends_the_run_with_its_own_verdict() -> None:
    """A GNSS bias of 20 m that wanders every second, which the filter (told 0.5 m white
    noise) cannot explain: ten fixes in a row beyond the gate end the run."""
    s = scenario(
        HOVER,
        "sensors.preset=px4-defaults",
        "controller.estimator=kalman",
        "sensors.gnss.bias_sigma_m=20",
        "sensors.gnss.bias_time_constant_s=0.5",
    )
    outcome = run_scenario(s)
    assert outcome.result.exit_status is ExitStatus.ESTIMATOR_DIVERGED
    assert outcome.summary.verdict.value == "estimator-diverged"
    assert any(e.kind.value == "estimator" for e in outcome.result.events)


def test_a_sensed_run_logs_estimate_measurement_and_truth_and_sums_them_up() -> None:
    s = scenario(
        HOVER,
        "sensors.preset=px4-defaults",
        "controller.estimator=kalman",
        "simulation.max_time=10",
    )
    outcome = run_scenario(s)
    table = outcome.result.table()
    for column in ("x_est_m", "vz_est_mps", "dist_x_est_mps2", "x_gnss_m", "vy_gnss_mps", "x_m"):
        assert column in table
    summary = outcome.summary.to_dict()
    e = outcome.result.estimation
    assert e is not None
    error = e.positions - outcome.result.positions[:-1]
    assert summary["estimation_error_rms_m"] == pytest.approx(
        float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    )
    assert summary["innovations_consistent"] is True and summary["nis_mean"] > 0
    assert summary["tracking_error_rms_m"] > 0
    # A run on the exact state has no sensing figures.
    plain = run_scenario(scenario(HOVER, "simulation.max_time=1")).summary.to_dict()
    assert plain["estimation_error_rms_m"] is None and plain["innovations_consistent"] is None


def test_simulate_refuses_a_command_delay_that_is_not_whole_periods() -> None:
    s = scenario(HOVER)
    with pytest.raises(ConfigError, match=r"simulation\.command_delay_s"):
        simulate(s.build_controller(), s.build_plant(), SimulationConfig(command_delay_s=0.15))


def test_the_sensing_spec_plans_its_cells_and_its_report_gives_the_errors() -> None:
    from waypoint_mpc.experiments.sweeps.plan import load_plan
    from waypoint_mpc.experiments.sweeps.report import ReportInfo, sweep_report_markdown

    plan = load_plan("sensing", check=False)
    assert [p.name for p in plan.parts] == ["ideal", "px4", "ideal-turbulent", "px4-turbulent"]
    assert len(plan.runs) == 10 * (2 * 2 + 2 * 4 * 2 + 2 * 2 + 2 * 2)
    # Two sensed runs of one cell: the report gives the median errors beside the rate.
    rows = [
        {
            "part": "px4",
            "run": f"r{i}",
            "passed": i == 0,
            "verdict": "complete" if i == 0 else "collided",
            "plant": "quadrotor",
            "sensors.gnss.delay_s": 0.1,
            "controller.disturbance_model": "estimated",
            "tracking_error_rms_m": 0.2 + 0.2 * i,
            "estimation_error_rms_m": 0.1,
            "error": None,
        }
        for i in range(2)
    ]
    info = ReportInfo(
        flown=2, reused=0, dropped=0, wall_time_s=1.0, where="here", version="x", kept_runs=False
    )
    report = sweep_report_markdown(plan, rows, info, {})
    assert "## Tracking and estimation error by parameter" in report
    assert "| `px4` | 0.1 | 2 | 50.0 % (9.5\N{EN DASH}90.5) | 0.3 | 0.1 |" in report


def test_the_nis_bound_is_the_two_sided_chi2_interval_of_the_summed_fixes() -> None:
    """Wilson-Hilferty's chi^2 quantiles (k (1 - 2/(9k) + z sqrt(2/(9k)))^3, z = -+1.96),
    to 0.1 % at k = 6 n = 600: a mean NIS over 100 fixes within [5.34, 6.70]."""
    lo, hi = nis_bounds(100)
    k, z = 600, 1.959964
    for bound, sign in ((lo, -1.0), (hi, 1.0)):
        wilson = k * (1 - 2 / (9 * k) + sign * z * np.sqrt(2 / (9 * k))) ** 3
        assert bound == pytest.approx(wilson, rel=1e-3)
    assert 5.3 < lo / 100 < 5.4 and 6.65 < hi / 100 < 6.75


@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_the_filter_is_consistent_when_nominal_and_flagged_when_told_too_little_noise(
    plant: str,
) -> None:
    """A 20 s hover in 0.5 N with px4-defaults (100 fixes, 110 ms late): the mean NIS lies
    within its 95 % chi^2 bound (above) and close to the chi^2 mean of the GNSS noise
    actually drawn (the independent answer: the filter's error adds to the innovation what
    its variance adds to S, 4-10 % of the sensors'; measured 0.99 and 0.96), whereas a
    filter told GNSS noise 10 times smaller than the sensors' is flagged (NIS ~100 times
    its mean)."""
    s = scenario(
        HOVER,
        f"plant={plant}",
        "sensors.preset=px4-defaults",
        "controller.estimator=kalman",
        "simulation.max_time=20",
    )
    sensing = s.build_sensing()
    assert sensing is not None and sensing.sensors is not None
    outcome, drawn = run_reading_the_noise(s)
    nominal = estimation_figures(outcome.result)
    assert nominal.innovations_consistent is True, nominal
    assert nominal.nis_mean is not None and 0.85 < nominal.nis_mean / drawn < 1.15
    told = estimator_settings_for(sensing.sensors)
    mistuned = dataclasses.replace(
        sensing,
        estimator_settings=dataclasses.replace(
            told,
            gnss_position_sigma_m=told.gnss_position_sigma_m / 10,
            gnss_velocity_sigma_mps=told.gnss_velocity_sigma_mps / 10,
        ),
    )
    result = simulate(
        s.build_controller(), s.build_plant(), s.build_simulation_config(), sensing=mistuned
    )
    flagged = estimation_figures(result)
    assert flagged.innovations_consistent is False and flagged.nis_mean is not None
    assert flagged.nis_mean > 20 * NIS_DEGREES


def run_reading_the_noise(s: Scenario) -> tuple[Any, float]:
    """The run of ``s``, and the mean over its fixes of the chi^2 of the GNSS noise the
    sensors drew (fix minus truth, scaled by the sensors' sigmas)."""
    drawn: list[np.ndarray] = []
    read = SensorSimulator.read

    def reading(self: SensorSimulator, start: float, v0: np.ndarray, segment: Any) -> Any:
        readings = read(self, start, v0, segment)
        at = self._fix_index(start, segment.times)
        g = self.suite.gnss
        drawn.append(
            np.sum(((readings.fix_positions - segment.positions[at]) / g.position_noise_m) ** 2, 1)
            + np.sum(
                ((readings.fix_velocities - segment.velocities[at]) / g.velocity_noise_mps) ** 2,
                1,
            )
        )
        return readings

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(SensorSimulator, "read", reading)
        outcome = run_scenario(s)
    return outcome, float(np.mean(np.concatenate(drawn)))


def test_a_sensed_run_flies_in_turbulence_and_logs_and_draws_both() -> None:
    """Sensors and wind together (the sensing spec's turbulent cells): light Dryden
    turbulence beside the constant force, px4-defaults on the Kalman filter with the
    disturbance model; the run holds the hover, and its table and figure carry both."""
    from waypoint_mpc.reports.run_figure import build_run_png

    s = scenario(
        HOVER,
        "sensors.preset=px4-defaults",
        "controller.estimator=kalman",
        "controller.disturbance_model=estimated",
        "wind.turbulence.intensity=light",
        "simulation.max_time=10",
    )
    outcome = run_scenario(s)
    assert outcome.summary.passed, outcome.summary.verdict_message
    table = outcome.result.table()
    assert {"x_est_m", "dist_x_est_mps2", "x_gnss_m", "wind_x_mps", "wind_z_mps"} <= set(table)
    assert np.std(table["wind_x_mps"]) > 0.05  # turbulent, not still air
    fig: Any = build_run_png(
        outcome.result, outcome.mission, outcome.obstacles, outcome.acceleration_box, "t"
    )
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[-2:] == ["position against the truth", "wind at the vehicle (ground frame)"]
    pytest.importorskip("plotly")
    from waypoint_mpc.reports.interactive import build_interactive_figure

    traces = {t.name: t for t in build_interactive_figure(outcome, max_frames=5).data}
    assert {"estimate (kalman)", "wind w_x"} <= set(traces)
    e = outcome.result.estimation
    assert e is not None and np.array_equal(traces["estimate (kalman)"].x, e.positions[:, 0])


def test_the_sensing_sweep_flies_each_repeat_with_its_own_sensor_noise() -> None:
    """The spec makes the sensors section with its overrides (``set``), after the world is
    drawn: it must still take the world's seed, the same in every cell of a repeat (paired
    runs compare on the same noise) and another in each repeat (a seed of 0 for all would
    fly one noise realisation in every mission); a seed given is kept."""
    from waypoint_mpc.experiments.sweeps.plan import load_plan
    from waypoint_mpc.experiments.sweeps.tasks import scenario_data
    from waypoint_mpc.experiments.sweeps.worlds import with_world_seeds

    plan = load_plan("sensing", check=False)
    flown: dict[int, set[int]] = {}
    for run in plan.runs:
        if run.repeat >= 2:
            continue
        data, mission = scenario_data(run, plan.starts[run.part])
        assert mission is not None
        if run.part.startswith("px4"):
            assert data["sensors"]["seed"] == mission.seed == run.seed
            flown.setdefault(run.repeat, set()).add(data["sensors"]["seed"])
        else:  # ideal sensors: the exact state, no noise to seed
            assert data["sensors"]["preset"] == "ideal"
    assert len(flown[0]) == len(flown[1]) == 1 and flown[0] != flown[1]
    given = with_world_seeds({"sensors": {"preset": "px4-defaults", "seed": 4}}, 31)
    assert given["sensors"]["seed"] == 4
