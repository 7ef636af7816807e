"""Scenario files: the schema (``schema``, ``sections``, ``field_types``, ``obstacle_specs``),
loading (``loading``: built-ins, files, ``--set`` overrides; ``budget``: a run's size), the
hardened YAML reader (``safe_yaml``), obstacles files (``obstacle_files``; ``city_files``
writes a synthetic city as one), per-leg timing (``timing``) and the route a scenario flies
(``routes``). The names below are the surface the rest of the package uses."""

from waypoint_mpc.scenarios.loading import builtin_names, load_scenario, scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario, scenario_json_schema

__all__ = [
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "load_scenario",
    "scenario_from_dict",
    "scenario_json_schema",
]
