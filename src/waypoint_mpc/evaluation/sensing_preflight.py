"""The pre-flight check of sensing (docs/method.md §13): an estimator with nothing to feed
it, and simulated sensors that nothing reads. ``preflight`` reports them as
``estimator-without-sensors`` (an error: the run would be refused) and ``sensors-unread``
(a warning: the GNSS delay and noise set change nothing the controller sees)."""

from __future__ import annotations

from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import EstimatorKind
from waypoint_mpc.vehicles.sensors import SensorSuite


def estimator_without_sensors(scenario: Scenario) -> str | None:
    """Why ``controller.estimator: kalman`` cannot fly (no sensors), or None."""
    c = scenario.controller
    if EstimatorKind(c.estimator) is EstimatorKind.KALMAN and scenario.sensors.build() is None:
        return (
            "kalman has no sensors to feed it (sensors.preset is ideal): set "
            "sensors.preset: px4-defaults, or estimator: exact"
        )
    return None


def sensors_unread(scenario: Scenario) -> str | None:
    """Why the simulated sensors change nothing the controller reads, or None."""
    suite: SensorSuite | None = scenario.sensors.build()
    if suite is None or EstimatorKind(scenario.controller.estimator) is EstimatorKind.KALMAN:
        return None
    return (
        f"{scenario.sensors.preset.value} sensors are simulated (GNSS delay "
        f"{suite.gnss.delay_s:g} s) but controller.estimator is exact: the controller reads "
        "the plant's exact state and the sensors are only logged; set controller.estimator: "
        "kalman to fly on them"
    )
