"""Command line: ``scenarios`` and ``run`` through Typer's test runner, and one call of the
installed console script. Bad input exits with 2, names the field and writes nothing."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner, Result

from conftest import REQUIRED_KEYS
from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.scenarios.loading import builtin_names, load_scenario, scenario_from_dict

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

runner = CliRunner()


def invoke(*args: str) -> Result:
    return runner.invoke(app, list(args))


def flat(text: str) -> str:
    """Output with rich's line wrapping undone (field names may sit at a wrap point)."""
    return " ".join(text.split())


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# --- scenarios -------------------------------------------------------------------------


def test_scenarios_lists_the_builtins() -> None:
    result = invoke("scenarios")
    assert result.exit_code == 0, result.output
    for name in ("thesis-a1", "thesis-a2", "roof-inspection", "city-inspection"):
        assert name in result.stdout


def test_scenarios_show_prints_yaml_that_loads() -> None:
    result = invoke("scenarios", "--show", "roof-inspection")
    assert result.exit_code == 0, result.output
    scenario = scenario_from_dict(yaml.safe_load(result.stdout))
    assert scenario == load_scenario("roof-inspection")
    assert len(scenario.mission.waypoints) == 15


def test_scenarios_show_unknown_name_exits_2_with_the_choices() -> None:
    result = invoke("scenarios", "--show", "thesis-z")
    assert result.exit_code == EXIT_BAD_INPUT == 2
    message = flat(result.stderr)
    assert "thesis-z" in message
    assert all(name in message for name in builtin_names())


# --- run -------------------------------------------------------------------------------


def test_schema_prints_the_json_schema_of_scenario_files() -> None:
    from waypoint_mpc.scenarios.schema import scenario_json_schema

    result = invoke("schema")
    assert result.exit_code == 0, result.output
    printed = json.loads(result.stdout)
    assert printed == scenario_json_schema()
    assert {"mission", "environment"} <= set(printed["required"])


def test_run_writes_summary_csv_and_png(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke("run", str(short), "--out", str(out))
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= REQUIRED_KEYS
    assert (summary["waypoints_reached"], summary["waypoints_total"]) == (3, 3)
    assert summary["collided"] is False
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,x_m,y_m,z_m")
    assert len(lines) - 1 == summary["steps"]
    assert (out / "run.png").read_bytes()[:8] == PNG_SIGNATURE
    # The human summary names the run and where its results went.
    text = flat(result.stdout)
    assert "short on point-mass" in text
    assert "waypoints reached 3/3" in text
    assert str(out) in text


def test_run_without_out_writes_a_new_runs_directory_each_time(
    short: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        result = invoke("run", str(short), "--no-figure")
        assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["short", "short-2"]
    assert (tmp_path / "runs" / "short-2" / "summary.json").is_file()


def test_run_set_perception_radius_zero_perceives_no_obstacle(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke(
        "run",
        str(short),
        "--out",
        str(out),
        "--no-figure",
        "--set",
        "controller.perception_radius=0",
    )
    assert result.exit_code == 0, result.output
    scenario = load_scenario(str(out / "scenario.yaml"))
    assert scenario.controller.perception_radius == 0.0
    # beta = 0 switches avoidance off: no step perceives the post (at beta = 1 some do).
    with (out / "timeseries.csv").open(newline="") as fh:
        perceived = [int(row["perceived"]) for row in csv.DictReader(fh)]
    assert perceived
    assert set(perceived) == {0}


def test_run_repeated_set_applies_each_override(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke(
        "run",
        str(short),
        "--out",
        str(out),
        "--no-figure",
        "--set",
        "mission.speed=2",
        "--set",
        "mission.waypoints.2=[4, 3, 1]",
    )
    assert result.exit_code == 0, result.output
    scenario = load_scenario(str(out / "scenario.yaml"))
    assert scenario.mission.speed == 2.0
    assert scenario.mission.waypoints[2] == (4.0, 3.0, 1.0)


@pytest.mark.slow
def test_run_quadrotor_plant_on_a_short_mission(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke("run", str(short), "--plant", "quadrotor", "--out", str(out), "--no-figure")
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant"] == "quadrotor"
    assert summary["waypoints_reached"] == 3
    assert summary["collided"] is False
    assert "rotor_speed_max_radps" in summary["plant_extremes"]


# --- bad input: exit 2, the field named, nothing written -------------------------------


@pytest.mark.parametrize(
    ("assignment", "names"),
    [
        ("controller.perception_radiuss=1", ["controller.perception_radiuss"]),
        ("mission.speed=.nan", ["mission.speed", "nan"]),
        ("mission.speed=[1,", ["mission.speed", "not valid YAML"]),
        ("mission.waypoints.7=[1, 2, 3]", ["mission.waypoints.7", "out of range"]),
        ("mission.speed", ["--set", "key.path=value"]),
        ("mission.speed=-2", ["mission.speed", "-2"]),
    ],
    ids=["unknown-key", "nan", "not-yaml", "bad-index", "no-equals", "domain"],
)
def test_bad_set_exits_2_names_the_field_and_creates_nothing(
    short: Path, tmp_path: Path, assignment: str, names: list[str]
) -> None:
    out = tmp_path / "results" / "out"
    result = invoke("run", str(short), "--out", str(out), "--set", assignment)
    assert result.exit_code == 2, result.output
    message = flat(result.stderr)
    assert message.startswith("error:")
    for name in names:
        assert name in message
    assert "Traceback" not in result.output
    assert not (tmp_path / "results").exists()


def test_bad_plant_exits_2(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke("run", str(short), "--plant", "helicopter", "--out", str(out))
    assert result.exit_code == 2
    assert "plant" in flat(result.stderr)
    assert "helicopter" in flat(result.stderr)
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "names"),
    [
        (SHORT.replace("speed: 3.0", "sped: 3.0"), ["mission.sped"]),
        (SHORT.replace("[4, 0, 1], [4, 4, 1]", "[4, 0, 1], [4, 0, 1]"), ["mission.waypoints.2"]),
        (SHORT.replace("max: [2.5, 2.0, 3]", "max: [2.5, 2.0, 0]"), ["obstacles.0.box.max"]),
        ("mission: [1,\n", ["not valid YAML"]),
        ("- 1\n", ["(top level)"]),
    ],
    ids=["unknown-field", "duplicate-waypoint", "flat-obstacle", "invalid-yaml", "not-mapping"],
)
def test_bad_scenario_file_exits_2_and_writes_nothing(
    tmp_path: Path, text: str, names: list[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    result = invoke("run", str(path), "--out", str(out))
    assert result.exit_code == 2, result.output
    message = flat(result.stderr)
    for name in names:
        assert name in message
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def test_missing_scenario_file_exits_2(tmp_path: Path) -> None:
    result = invoke("run", str(tmp_path / "absent.yaml"), "--out", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert "file not found" in flat(result.stderr)
    assert list(tmp_path.iterdir()) == []


def test_unknown_builtin_exits_2(tmp_path: Path) -> None:
    result = invoke("run", "thesis-z", "--out", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert "thesis-z" in flat(result.stderr)
    assert list(tmp_path.iterdir()) == []


def test_existing_results_dir_exits_2_and_is_untouched(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert invoke("run", str(short), "--out", str(out), "--no-figure").exit_code == 0
    before = snapshot(out)
    result = invoke("run", str(short), "--out", str(out), "--set", "mission.speed=2")
    assert result.exit_code == 2
    message = flat(result.stderr)
    assert "--out" in message
    assert "--overwrite" in message
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.yaml"]


def test_overwrite_replaces_the_results(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert invoke("run", str(short), "--out", str(out), "--no-figure").exit_code == 0
    result = invoke(
        "run",
        str(short),
        "--out",
        str(out),
        "--no-figure",
        "--overwrite",
        "--set",
        "mission.speed=2",
    )
    assert result.exit_code == 0, result.output
    assert load_scenario(str(out / "scenario.yaml")).mission.speed == 2.0


def test_overwrite_never_deletes_a_folder_of_other_files(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    result = invoke("run", str(short), "--out", str(out), "--overwrite")
    assert result.exit_code == 2
    assert "notes.txt" in flat(result.stderr)
    assert snapshot(out) == {"notes.txt": b"keep"}


# --- the installed entry point ---------------------------------------------------------


def console_script() -> str:
    here = Path(sys.executable).parent / "waypoint-mpc"
    found = str(here) if here.exists() else shutil.which("waypoint-mpc")
    if found is None:
        pytest.fail("the waypoint-mpc console script is not installed")
    return found


@pytest.mark.slow  # a whole mission in its own process; the fast selection's signal test starts one
def test_console_script_runs_roof_inspection_on_the_point_mass(tmp_path: Path) -> None:
    out = tmp_path / "roof"
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run(
        [console_script(), "run", "roof-inspection", "--plant", "point-mass", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= REQUIRED_KEYS
    assert summary["scenario"] == "roof-inspection"
    assert summary["plant"] == "point-mass"
    assert summary["waypoints_total"] == 15
    assert (out / "run.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "roof-inspection" in done.stdout
