"""Waypoint-based MPC guidance with polytopic obstacle avoidance for multirotor vehicles.

The package is layered; each layer imports only the ones before it (one line a layer,
bottom to top, the order ``tests/test_layout.py`` enforces)::

    errors, compilation  the exception hierarchy; the compile decorators (numba)
    atmosphere   the air: mean wind and shear, Dryden turbulence, gusts (docs/wind.md)
    world        obstacles (convex polytopes) and the flight volume
    planning     routes that keep a clearance from obstacles, and safe flight corridors
    guidance     the embeddable controller: reference, prediction, constraints, QP, commands
    estimation   the embeddable state estimator: a Kalman filter on IMU and delayed GNSS
    vehicles     plants the simulator flies: point mass, full quadrotor, disturbances
    mapping      range sensors (lidar, depth camera) and the online voxel map
    simulation   the closed loop: the clock, the logs, the exit status
    fleet        many vehicles on one clock: broadcast plans, the fair split, the right-hand rule
    scenarios    scenario files, their schema and the built-ins
    missions     mission interchange: QGC plans, WPL, GeoJSON, import/export, inspection
    evaluation   the pre-flight check, the analysis of a flight, run_scenario
    reports      the results folder, run.png and run.html
    mavlink      serve: the simulator as a MAVLink vehicle; offboard: the controller as a client
    experiments  the study's reproduction and the benchmarks
    cli          the ``waypoint-mpc`` command

The names below are the public API, re-exported here and imported on first use, so that
``import waypoint_mpc`` stays cheap (numba, matplotlib and pydantic load only when needed).
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("waypoint-mpc")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

if TYPE_CHECKING:
    from waypoint_mpc.errors import ConfigError, GeometryError, SolverError, WaypointMPCError
    from waypoint_mpc.estimation.kalman import EstimatorSettings, KalmanEstimator
    from waypoint_mpc.estimation.measurements import GnssFix, ImuSample
    from waypoint_mpc.evaluation.analysis import RunSummary, summarize
    from waypoint_mpc.evaluation.preflight import CheckReport, check_scenario
    from waypoint_mpc.evaluation.runs import RunOutcome, run_scenario
    from waypoint_mpc.guidance.commands import ThrustCommand
    from waypoint_mpc.guidance.constraints import ThrustBox, ThrustPyramid
    from waypoint_mpc.guidance.controller import (
        ControllerConfig,
        ControlOutput,
        GuidanceController,
        StepDiagnostics,
    )
    from waypoint_mpc.guidance.mission import Mission
    from waypoint_mpc.planning.planner import Route, plan_route
    from waypoint_mpc.reports.run_folder import write_outputs
    from waypoint_mpc.scenarios.loading import builtin_names, load_scenario
    from waypoint_mpc.scenarios.schema import Scenario
    from waypoint_mpc.simulation import SensingConfig, SimulationConfig, SimulationResult, simulate
    from waypoint_mpc.vehicles.disturbances import ConstantForce
    from waypoint_mpc.vehicles.point_mass import PointMassPlant
    from waypoint_mpc.vehicles.quadrotor import QuadrotorParams, QuadrotorPlant
    from waypoint_mpc.vehicles.sensors import SensorSuite
    from waypoint_mpc.world.corridor import Corridor
    from waypoint_mpc.world.environment import EnvironmentBox
    from waypoint_mpc.world.halfspaces import HalfSpaces
    from waypoint_mpc.world.polytope import Polytope

_EXPORTS = {
    "WaypointMPCError": "errors",
    "ConfigError": "errors",
    "GeometryError": "errors",
    "SolverError": "errors",
    "HalfSpaces": "world.halfspaces",
    "Polytope": "world.polytope",
    "Corridor": "world.corridor",
    "EnvironmentBox": "world.environment",
    "Route": "planning.planner",
    "plan_route": "planning.planner",
    "Mission": "guidance.mission",
    "ThrustBox": "guidance.constraints",
    "ThrustPyramid": "guidance.constraints",
    "ThrustCommand": "guidance.commands",
    "ControllerConfig": "guidance.controller",
    "GuidanceController": "guidance.controller",
    "ControlOutput": "guidance.controller",
    "StepDiagnostics": "guidance.controller",
    "ConstantForce": "vehicles.disturbances",
    "PointMassPlant": "vehicles.point_mass",
    "QuadrotorParams": "vehicles.quadrotor",
    "QuadrotorPlant": "vehicles.quadrotor",
    "KalmanEstimator": "estimation.kalman",
    "EstimatorSettings": "estimation.kalman",
    "ImuSample": "estimation.measurements",
    "GnssFix": "estimation.measurements",
    "SensorSuite": "vehicles.sensors",
    "SensingConfig": "simulation",
    "SimulationConfig": "simulation",
    "SimulationResult": "simulation",
    "simulate": "simulation",
    "Scenario": "scenarios",
    "load_scenario": "scenarios",
    "builtin_names": "scenarios",
    "CheckReport": "evaluation.preflight",
    "check_scenario": "evaluation.preflight",
    "RunSummary": "evaluation.analysis",
    "summarize": "evaluation.analysis",
    "RunOutcome": "evaluation.runs",
    "run_scenario": "evaluation.runs",
    "write_outputs": "reports.run_folder",
}

__all__ = [
    "CheckReport",
    "ConfigError",
    "ConstantForce",
    "ControlOutput",
    "ControllerConfig",
    "Corridor",
    "EnvironmentBox",
    "EstimatorSettings",
    "GeometryError",
    "GnssFix",
    "GuidanceController",
    "HalfSpaces",
    "ImuSample",
    "KalmanEstimator",
    "Mission",
    "PointMassPlant",
    "Polytope",
    "QuadrotorParams",
    "QuadrotorPlant",
    "Route",
    "RunOutcome",
    "RunSummary",
    "Scenario",
    "SensingConfig",
    "SensorSuite",
    "SimulationConfig",
    "SimulationResult",
    "SolverError",
    "StepDiagnostics",
    "ThrustBox",
    "ThrustCommand",
    "ThrustPyramid",
    "WaypointMPCError",
    "builtin_names",
    "check_scenario",
    "load_scenario",
    "plan_route",
    "run_scenario",
    "simulate",
    "summarize",
    "write_outputs",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'waypoint_mpc' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"waypoint_mpc.{module}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
