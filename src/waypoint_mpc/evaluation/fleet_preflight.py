"""The pre-flight check of a fleet scenario (docs/fleet.md §7): every vehicle's own check
(``preflight.check_scenario`` of its single-vehicle scenario, each finding's item prefixed
with ``vehicles.<i> (<name>)``), then the fleet's findings (``Scenario.fleet_problems``):
two vehicles with one name, vehicles starting closer than the separation, controllers that
cannot separate or do not share one clock."""

from __future__ import annotations

import dataclasses

from waypoint_mpc.evaluation.preflight import (
    CheckCode,
    CheckReport,
    Finding,
    Severity,
    check_scenario,
)
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario


def check_fleet(scenario: Scenario) -> CheckReport:
    """Every finding of a fleet scenario, errors first (module docstring). Pure; never
    raises for a scenario that passed schema validation."""
    findings: list[Finding] = []
    fleet_findings = [
        Finding(CheckCode(kind), Severity.ERROR, field, f"{value!r}: {reason}")
        for kind, field, value, reason in scenario.fleet_problems()
    ]
    broken = {
        f.item.split(".")[1]
        for f in fleet_findings
        if f.item.startswith("vehicles.") and ".controller" in f.item
    }
    for i, entry in enumerate(scenario.vehicles or ()):
        if str(i) in broken:
            continue  # its controller section is refused above: nothing to check it with
        try:
            flown = scenario.vehicle_scenario(i)
        except ScenarioError:
            continue
        report = check_scenario(flown)
        prefix = f"vehicles.{i} ({entry.name}): "
        findings += [dataclasses.replace(f, item=prefix + f.item) for f in report.findings]
    findings += fleet_findings
    ordered = [f for f in findings if f.severity is Severity.ERROR]
    ordered += [f for f in findings if f.severity is not Severity.ERROR]
    return CheckReport(tuple(ordered))
