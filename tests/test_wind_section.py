"""The scenario file's ``wind`` section (docs/scenarios.md, docs/wind.md): what it builds,
every refused input with its field and reason, the pre-flight ``wind-authority`` warning,
files unchanged without it, and the sweeps' per-run seeds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from waypoint_mpc.atmosphere.dryden import TurbulenceIntensity, low_altitude_parameters
from waypoint_mpc.evaluation.preflight import CheckCode, check_scenario
from waypoint_mpc.experiments.sweeps.worlds import with_world
from waypoint_mpc.scenarios.loading import load_scenario, scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.vehicles.aerodynamics import DragCoefficients
from waypoint_mpc.world.random_worlds import random_world

BASE: dict[str, Any] = {
    "name": "windy",
    "plant": "point-mass",
    "mission": {"speed": 2.0, "waypoints": [[0, 0, 5], [10, 0, 5]]},
    "environment": {"min": [-5, -5, 0], "max": [15, 5, 10]},
    "simulation": {"max_time": 30.0},
    "planning": {"enabled": False},
}


TABLE_A: dict[str, Any] = {"min": [-1, -1, 2], "max": [1, 1, 19.81]}
"""The study's thrust box (1 N sideways), for the tests of the box's authority."""


def scenario(wind: dict[str, Any] | None, **extra: Any) -> Any:
    data = {**BASE, **extra}
    if wind is not None:
        data["wind"] = wind
    return scenario_from_dict(data)


def refused(wind: dict[str, Any], **extra: Any) -> tuple[str, str]:
    with pytest.raises(ScenarioError) as info:
        scenario(wind, **extra)
    return info.value.field, info.value.reason


def test_a_wind_section_builds_its_field_and_switches_drag_on() -> None:
    s = scenario(
        {
            "mean": [3.0, 4.0, 0.0],
            "shear": "power",
            "turbulence": {"intensity": "moderate", "scales": "mil-hdbk-1797"},
            "gusts": [{"start": 2.0, "duration": 1.0, "amplitude": [0, 2, 0]}],
            "random_gusts": {"rate": 0.1, "amplitude": 1.0},
            "seed": 12,
        }
    )
    field = s.build_wind()
    assert field.seed == 12 and field.mean.speed == pytest.approx(5.0)
    moderate = low_altitude_parameters(TurbulenceIntensity.MODERATE, 10.0)
    assert field.turbulence is not None
    np.testing.assert_allclose(field.turbulence.parameters.sigma, moderate.sigma)
    np.testing.assert_allclose(
        field.turbulence.parameters.length_scale, moderate.length_scale * [1, 0.5, 0.5]
    )
    plant = s.build_plant()
    assert plant.wind.seed == 12 and plant._air is not None
    assert s.vehicle.resolved_drag(True).rotor == DragCoefficients.published().rotor


def test_without_a_wind_section_nothing_changes() -> None:
    """No drag, the closed-form point mass, and scenario.yaml / summary.json without new keys."""
    s = scenario(None)
    assert s.vehicle.resolved_drag(False) is None
    assert "wind" not in s.model_dump(mode="json")
    assert "drag" not in s.to_yaml()
    assert s.build_plant()._air is None
    assert "wind" not in load_scenario("thesis-a1").to_yaml()


def test_intensity_none_is_still_air_with_drag() -> None:
    s = scenario({"turbulence": {"intensity": "none"}})
    assert s.build_wind().turbulence is None
    assert s.build_plant()._air is not None


def test_drag_can_be_set_without_wind() -> None:
    s = scenario(None, vehicle={"body_drag": [0.1, 0.1, 0.2]})
    drag = s.vehicle.resolved_drag(False)
    np.testing.assert_array_equal(drag.body, [0.1, 0.1, 0.2])
    assert drag.rotor == 0.0
    assert "body_drag" in s.to_yaml()


@pytest.mark.parametrize(
    ("wind", "field", "reason"),
    [
        (
            {"turbulence": {"intensity": "extreme"}},
            "wind.turbulence.intensity",
            "'none', 'light', 'moderate' or 'severe'",
        ),
        (
            {"turbulence": {"model": "karman", "intensity": "light"}},
            "wind.turbulence.model",
            "'dryden' or 'none'",
        ),
        (
            {"turbulence": {"sigma": [1.0, -0.5, 1.0], "length_scale": [10, 10, 10]}},
            "wind.turbulence.sigma.1",
            "greater than or equal to 0",
        ),
        (
            {"turbulence": {"sigma": [1.0, 1.0, 1.0], "length_scale": [10, -1, 10]}},
            "wind.turbulence.length_scale.1",
            "greater than 0",
        ),
        ({"turbulence": {}}, "wind.turbulence", "give either intensity, or sigma and length_scale"),
        (
            {"turbulence": {"sigma": [1.0, 1.0, 1.0]}},
            "wind.turbulence",
            "needs both sigma and length_scale",
        ),
        (
            {"gusts": [{"start": 30.0, "duration": 2.0, "amplitude": [1, 0, 0]}]},
            "wind.gusts.0.start",
            "starts at or after the run's time limit (30 s)",
        ),
        (
            {"gusts": [{"start": -1.0, "duration": 2.0, "amplitude": [1, 0, 0]}]},
            "wind.gusts.0.start",
            "greater than or equal to 0",
        ),
        (
            {"random_gusts": {"rate": 0.0, "amplitude": 1.0}},
            "wind.random_gusts.rate",
            "greater than 0",
        ),
        (
            {"turbulence": {"intensity": "light", "height": 30000.0}},
            "wind.turbulence.height",
            "less than or equal to 24384",
        ),
        (
            {"shear": "log", "roughness_length": 10.0, "reference_height": 5.0},
            "wind.roughness_length",
            "below the reference height",
        ),
    ],
)
def test_bad_wind_input_is_refused_with_its_field_and_reason(
    wind: dict[str, Any], field: str, reason: str
) -> None:
    got_field, got_reason = refused(wind)
    assert got_field == field
    assert reason in got_reason


def test_a_mean_wind_whose_drag_exceeds_the_greatest_thrust_is_refused() -> None:
    """40 m/s on the point mass: body drag 0.005 x 40^2 = 8 N plus rotor drag 0.045 x 9.81
    x 40 = 17.66 N = 25.66 N, beyond the thrust box's greatest |(1, 1, 19.81)| = 19.86 N
    (the box pinned: the default tilt pyramid's greatest thrust is its F_hi, 19.81 N)."""
    field, reason = refused({"mean": [40.0, 0.0, 0.0]}, controller={"thrust": TABLE_A})
    assert field == "wind.mean"
    assert "25.66 N at 40 m/s" in reason and "greatest thrust 19.86 N" in reason


def test_check_warns_when_drag_plus_3_sigma_exceeds_the_lateral_authority() -> None:
    """Light turbulence (sigma_u 1.46 m/s) on 1 m/s: 1 + 4.37 m/s gives 0.045 x 9.81 x 5.37
    + 0.005 x 5.37^2 = 2.52 N of drag against the box's 1 N (the Table A box pinned: the
    default tilt pyramid's 4.86 N at hover holds it; tests/test_thrust_pyramid.py)."""
    report = check_scenario(
        scenario(
            {"mean": [1.0, 0.0, 0.0], "turbulence": {"intensity": "light"}},
            controller={"thrust": TABLE_A},
        )
    )
    found = [f for f in report.warnings if f.code is CheckCode.WIND_AUTHORITY]
    assert len(found) == 1 and found[0].item == "wind"
    assert "plus 3 sigma_u = 4.37 m/s" in found[0].message
    assert "2.52 N of lateral drag" in found[0].message and "x: -2.52 N needed" in found[0].message
    calm = check_scenario(scenario({"mean": [1.0, 0.0, 0.0]}, controller={"thrust": TABLE_A}))
    assert CheckCode.WIND_AUTHORITY not in calm.codes()


def test_a_random_world_gives_its_seed_to_a_wind_section_without_one() -> None:
    world = random_world(31, n_obstacles=(1, 1), kinds=("box",), leg_class="any")
    data = with_world({**BASE, "wind": {"turbulence": {"intensity": "light"}}}, world)
    assert data["wind"]["seed"] == 31
    kept = with_world({**BASE, "wind": {"seed": 4}}, world)
    assert kept["wind"]["seed"] == 4
    assert "wind" not in with_world(BASE, world)


def test_the_shipped_turbulence_sweep_gives_paired_runs_their_own_seeds() -> None:
    """960 runs; repeat r has one seed in every cell (the same world and turbulence), and
    different repeats have different seeds."""
    from waypoint_mpc.experiments.sweeps.plan import load_plan

    plan = load_plan("turbulence", check=False)
    assert len(plan.runs) == 960
    assert [p.name for p in plan.parts] == ["default", "table-a", "box-5n"]
    seeds = {(run.repeat, run.seed) for run in plan.runs}
    assert len(seeds) == 20 == len({seed for _, seed in seeds})
    assert any("wind.turbulence.intensity=severe" in run.overrides for run in plan.runs)


def test_the_turbulence_sweep_flies_each_repeat_in_its_own_air() -> None:
    """The spec makes the wind section with its overrides (``set``, ``grid``), after the
    world is drawn: the section must still take the world's seed, the same in every cell
    of a repeat and another in each repeat (a seed of 0 for all was a bug: 100 missions
    flew one realisation of the turbulence)."""
    from waypoint_mpc.experiments.sweeps.plan import load_plan
    from waypoint_mpc.experiments.sweeps.tasks import scenario_data

    plan = load_plan("turbulence", check=False)
    flown: dict[int, set[int]] = {}
    for run in plan.runs:
        if run.repeat < 2 and "plant=quadrotor" in run.overrides:
            data, mission = scenario_data(run, plan.starts[run.part])
            assert mission is not None and data["wind"]["seed"] == mission.seed == run.seed
            flown.setdefault(run.repeat, set()).add(data["wind"]["seed"])
    assert len(flown[0]) == len(flown[1]) == 1 and flown[0] != flown[1]


def test_a_sweep_report_with_wind_tabulates_the_outcomes_by_intensity() -> None:
    """Two runs a cell, made up: the table counts them and takes the medians."""
    from waypoint_mpc.experiments.sweeps.plan import plan_sweep
    from waypoint_mpc.experiments.sweeps.report import ReportInfo, sweep_report_markdown
    from waypoint_mpc.experiments.sweeps.spec import spec_from_dict

    plan = plan_sweep(
        spec_from_dict(
            {"base": "thesis-a1", "grid": {"wind.turbulence.intensity": ["none", "severe"]}}
        ),
        check=False,
    )
    rows = [
        {
            "part": plan.parts[0].name,
            "wind.turbulence.intensity": level,
            "passed": passed,
            "collided": collided,
            "verdict": "complete" if passed else "collided",
            "error": None,
            "min_clearance_m": clearance,
            "wind.cross_track_rms_m": rms,
            "wind.cross_track_max_m": 2.0 * rms,
        }
        for level, passed, collided, clearance, rms in [
            ("none", True, False, 1.0, 0.2),
            ("none", True, False, 2.0, 0.4),
            ("severe", False, True, 0.0, 3.0),
            ("severe", True, False, 0.5, 5.0),
        ]
    ]
    info = ReportInfo(
        flown=4, reused=0, dropped=0, wall_time_s=1.0, where="here", version="0", kept_runs=False
    )
    text = sweep_report_markdown(plan, rows, info, {})
    table = text.split("## Outcomes by parameter", 1)[1]
    assert "| none | 2 | 100.0 % " in table and "| 0 | 1.5 | 0.3 | 0.6 |" in table
    assert "| severe | 2 | 50.0 % " in table and "| 1 | 0.25 | 4 | 8 |" in table
    assert "## Outcomes by parameter" not in sweep_report_markdown(
        plan,
        [{k: v for k, v in r.items() if not k.startswith("wind.cross")} for r in rows],
        info,
        {},
    )
