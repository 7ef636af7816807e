"""``plan`` writes a scenario that flies its route; ``run`` plans first and refuses, with
the reason, a mission that has no route (exit 1, nothing flown, even with --force);
``campaign`` flies random missions and tabulates them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, app
from waypoint_mpc.scenarios.loading import load_scenario

runner = CliRunner()

CROSSING = """\
name: crossing
plant: point-mass
mission: {speed: 2.0, detection_radius: 0.5, waypoints: [[0, 0, 2], [12, 0, 2]]}
environment: {min: [-5, -8, 0], max: [17, 8, 10]}
obstacles:
  - {name: wall, box: {min: [5, -3, 0], max: [6, 3, 4]}}
simulation: {max_time: 40}
"""


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture
def crossing(tmp_path: Path) -> Path:
    path = tmp_path / "crossing.yaml"
    path.write_text(CROSSING)
    return path


def test_plan_writes_a_scenario_that_flies_the_route(crossing: Path, tmp_path: Path) -> None:
    out = tmp_path / "planned.yaml"
    result = runner.invoke(app, ["plan", str(crossing), "--out", str(out)])
    assert result.exit_code == 0, result.output
    planned = yaml.safe_load(out.read_text())
    assert planned["planning"]["enabled"] is False
    route = planned["planning"]["route"]
    waypoints = planned["mission"]["waypoints"]
    assert len(waypoints) > 2  # via-points around the wall
    assert route["user_waypoints"] == [0, len(waypoints) - 1]
    assert len(route["corridors"]) == len(waypoints) - 1
    assert np.allclose(waypoints[0], [0, 0, 2]) and np.allclose(waypoints[-1], [12, 0, 2])
    # Flying it flies that route, unplanned, and reports the user's two waypoints.
    flown = tmp_path / "flown"
    result = runner.invoke(app, ["run", str(out), "--out", str(flown), "--no-figure"])
    assert result.exit_code == 0, result.output
    summary = json.loads((flown / "summary.json").read_text())
    assert summary["waypoints_total"] == 2
    assert summary["planning"]["planned_waypoints"] == waypoints
    assert load_scenario(str(flown / "scenario.yaml")).planning.route is not None


def test_plan_without_out_prints_the_scenario(crossing: Path) -> None:
    result = runner.invoke(app, ["plan", str(crossing)])
    assert result.exit_code == 0, result.output
    assert yaml.safe_load(result.stdout)["planning"]["route"]["user_waypoints"][0] == 0


def test_plan_refuses_to_replace_a_file_and_a_scenario_with_planning_off(
    crossing: Path, tmp_path: Path
) -> None:
    out = tmp_path / "planned.yaml"
    out.write_text("keep me")
    result = runner.invoke(app, ["plan", str(crossing), "--out", str(out)])
    assert result.exit_code == EXIT_BAD_INPUT
    assert out.read_text() == "keep me"
    off = runner.invoke(app, ["plan", "thesis-a1"])
    assert off.exit_code == EXIT_BAD_INPUT
    assert "planning.enabled" in flat(off.stderr)


def test_no_route_exits_1_with_the_reason_and_flies_nothing(crossing: Path, tmp_path: Path) -> None:
    out = tmp_path / "results" / "run"
    for extra in ([], ["--force"]):
        result = runner.invoke(
            app,
            ["run", str(crossing), "--out", str(out), "--set", "planning.clearance=12", *extra],
        )
        assert result.exit_code == EXIT_CHECK_FAILED, result.output
        text = flat(result.stderr)
        assert "no-route" in text and "clearance-too-large" in text
        assert not (tmp_path / "results").exists()
    check = runner.invoke(app, ["check", str(crossing), "--set", "planning.clearance=12"])
    assert check.exit_code == EXIT_CHECK_FAILED
    assert "no-route" in flat(check.stdout)


def test_run_says_how_the_route_was_planned(crossing: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["run", str(crossing), "--out", str(tmp_path / "o"), "--no-figure"])
    assert result.exit_code == 0, result.output
    assert "planned route:" in flat(result.stderr)


def test_campaign_flies_random_missions_and_writes_its_table(tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    result = runner.invoke(
        app,
        [
            "campaign",
            "--missions",
            "2",
            "--plant",
            "point-mass",
            "--out",
            str(out),
            "--workers",
            "1",
        ],
    )
    assert result.exit_code == 0, result.output
    with (out / "campaign.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["leg_class"], r["seed"]) for r in rows] == [
        ("clear", "0"),
        ("clear", "1"),
        ("crossing", "0"),
        ("crossing", "1"),
    ]
    assert "| crossing | point-mass | 2 |" in (out / "CAMPAIGN.md").read_text()


def test_campaign_refuses_unknown_choices() -> None:
    assert runner.invoke(app, ["campaign", "--avoidance", "magic"]).exit_code == EXIT_BAD_INPUT
    assert runner.invoke(app, ["campaign", "--plant", "blimp"]).exit_code == EXIT_BAD_INPUT
    assert runner.invoke(app, ["campaign", "--missions", "0"]).exit_code == EXIT_BAD_INPUT
