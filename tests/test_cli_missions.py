"""``import``, ``export`` and ``inspect`` on the command line: exit codes 0 / 1 / 2, never a
traceback, never an existing file overwritten without --overwrite."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, app

runner = CliRunner()

PLAN = "example:block.plan"
BUILDINGS = "example:block.geojson"


def flat(text: str) -> str:
    return " ".join(text.split())


def invoke(*args: str) -> tuple[int, str]:
    result = runner.invoke(app, list(args))
    output = result.output
    assert "Traceback" not in output, output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, output


def test_import_prints_the_scenario_and_its_warnings() -> None:
    code, output = invoke("import", PLAN, "--buildings", BUILDINGS)
    assert code == 0, output
    assert "mission.items.2" in flat(output) and "IMAGE_START_CAPTURE" in output
    start = output.index("name:")
    data = yaml.safe_load(
        output[start : output.index("\nwarning") if "\nwarning" in output[start:] else None]
    )
    assert data["geodetic_origin"] == {"lat": 47.3977419, "lon": 8.545594, "alt": 488.0}


def test_import_writes_a_file_and_never_overwrites_one(tmp_path: Path) -> None:
    out = tmp_path / "s.yaml"
    code, output = invoke("import", PLAN, "--out", str(out))
    assert code == 0, output
    first = out.read_text()
    assert yaml.safe_load(first)["mission"]["speed"] == 3.0
    code, output = invoke("import", PLAN, "--out", str(out), "--speed", "2")
    assert code == EXIT_BAD_INPUT and "--overwrite" in flat(output)
    assert out.read_text() == first  # untouched
    code, _ = invoke("import", PLAN, "--out", str(out), "--speed", "2", "--overwrite")
    assert code == 0 and yaml.safe_load(out.read_text())["mission"]["speed"] == 2.0
    assert not list(tmp_path.glob(".*partial"))


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def plan_with(item: dict[str, object]) -> str:
    return json.dumps(
        {
            "fileType": "Plan",
            "version": 1,
            "mission": {
                "items": [item],
                "plannedHomePosition": [47.3977419, 8.545594, 488.0],
                "hoverSpeed": 3,
            },
        }
    )


TERRAIN = {
    "type": "SimpleItem",
    "command": 16,
    "frame": 10,
    "autoContinue": True,
    "params": [0, 0, 0, None, 47.398, 8.546, 20],
}
SURVEY = {"type": "ComplexItem", "complexItemType": "survey"}
LOITER_TURNS = {**TERRAIN, "command": 18, "frame": 3}


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("broken.plan", '{"fileType": "Plan", "mission": ', "not valid JSON"),
        ("terrain.plan", plan_with(TERRAIN), "mission.items.0"),
        ("survey.plan", plan_with(SURVEY), "complex items"),
        ("turns.plan", plan_with(LOITER_TURNS), "NAV_LOITER_TURNS"),
        ("old.waypoints", "QGC WPL 100\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\t1\n", "QGC WPL 110"),
        ("short.waypoints", "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\n", "12"),
        ("notes.txt", "my mission: fly around\n", "not a mission file"),
    ],
)
def test_import_refuses_bad_missions_with_exit_2(
    tmp_path: Path, name: str, text: str, words: str
) -> None:
    code, output = invoke("import", write(tmp_path, name, text))
    assert code == EXIT_BAD_INPUT, output
    assert words in flat(output)


def test_import_of_a_missing_file_or_example_exits_2(tmp_path: Path) -> None:
    code, output = invoke("import", str(tmp_path / "nope.plan"))
    assert code == EXIT_BAD_INPUT and "file not found" in flat(output)
    code, output = invoke("import", "example:nope.plan")
    assert code == EXIT_BAD_INPUT and "block.plan" in flat(output)


def footprint(ring: list[list[float]], **properties: float) -> str:
    feature = {
        "type": "Feature",
        "properties": properties,
        "geometry": {"type": "Polygon", "coordinates": [ring]},
    }
    return json.dumps({"type": "FeatureCollection", "features": [feature]})


A, B, C, D = [8.5456, 47.3978], [8.5457, 47.3978], [8.5457, 47.3979], [8.5456, 47.3979]


@pytest.mark.parametrize(
    ("geojson", "words"),
    [
        (footprint([A, B, C, D], height=5), "not closed"),
        (footprint([A, C, B, D, A], height=5), "intersect"),
        (footprint([A, B, C, A]), "no height"),
        ("[1, 2", "not valid JSON"),
    ],
)
def test_bad_buildings_exit_2_naming_the_feature(tmp_path: Path, geojson: str, words: str) -> None:
    path = write(tmp_path, "b.geojson", geojson)
    code, output = invoke("import", PLAN, "--buildings", path)
    assert code == EXIT_BAD_INPUT, output
    assert words in flat(output)
    code, output = invoke("inspect", path, "--standoff", "3", "--out", str(tmp_path / "i.yaml"))
    assert code == EXIT_BAD_INPUT, output
    assert not (tmp_path / "i.yaml").exists()


def test_export_of_a_run_folder_and_of_a_scenario(tmp_path: Path) -> None:
    scenario = tmp_path / "block.yaml"
    assert invoke("import", PLAN, "--buildings", BUILDINGS, "--out", str(scenario))[0] == 0
    run = tmp_path / "run"
    code, output = invoke(
        "run", str(scenario), "--plant", "point-mass", "--no-figure", "--out", str(run)
    )
    assert code == 0, output
    planned = json.loads((run / "summary.json").read_text())["planning"]["planned_waypoints"]
    plan_file = tmp_path / "flown.plan"
    code, output = invoke("export", str(run), "--format", "plan", "--out", str(plan_file))
    assert code == 0, output
    again = tmp_path / "again.yaml"
    assert invoke("import", str(plan_file), "--out", str(again))[0] == 0
    waypoints = yaml.safe_load(again.read_text())["mission"]["waypoints"]
    assert np.abs(np.array(waypoints) - np.array(planned)).max() < 1e-6
    # The scenario itself, planned on the fly, gives the same route; WPL to standard output.
    code, output = invoke("export", str(scenario), "--format", "wpl")
    assert code == 0 and output.startswith("QGC WPL 110")
    rows = [line for line in output.splitlines()[1:] if line.count("\t") == 11]
    positions = [r for r in rows[1:] if r.split("\t")[3] in ("16", "21", "22")]
    assert len(positions) == len(planned) - 1  # the route after the start (home, row 0)


def test_export_refusals(tmp_path: Path) -> None:
    code, output = invoke("export", "thesis-a1", "--format", "plan")
    assert code == EXIT_BAD_INPUT and "--origin" in output
    code, output = invoke("export", "thesis-a1", "--format", "kml", "--origin", "47,8,400")
    assert code == EXIT_BAD_INPUT and "plan" in output
    code, output = invoke("export", "thesis-a1", "--format", "plan", "--origin", "470,8")
    assert code == EXIT_BAD_INPUT
    code, output = invoke("export", str(tmp_path), "--format", "plan")
    assert code == EXIT_BAD_INPUT and "scenario.yaml" in output
    out = tmp_path / "a.plan"
    out.write_text("keep")
    code, output = invoke(
        "export", "thesis-a1", "--format", "plan", "--origin", "47,8,400", "--out", str(out)
    )
    assert code == EXIT_BAD_INPUT and out.read_text() == "keep"
    code, output = invoke(
        "export",
        "thesis-a1",
        "--format",
        "plan",
        "--origin",
        "47,8,400",
        "--set",
        "planning.enabled=true",
    )
    assert code != 0  # export takes no --set: a usage error


def test_export_without_a_route_exits_1(tmp_path: Path) -> None:
    scenario = tmp_path / "tight.yaml"
    text = (
        "mission: {speed: 3.0, waypoints: [[0, 0, 1], [25, 5, 5]]}\n"
        "environment: {min: [-5, -5, 0], max: [50, 50, 50]}\n"
        "obstacles: [{box: {min: [6, 6, 0], max: [16, 16, 10]}}]\n"
        "planning: {clearance: 30}\n"
        "geodetic_origin: {lat: 47, lon: 8, alt: 400}\n"
    )
    scenario.write_text(text)
    code, output = invoke("export", str(scenario), "--format", "plan")
    assert code == EXIT_CHECK_FAILED and "no route" in output


def test_inspect_writes_a_scenario_and_never_overwrites(tmp_path: Path) -> None:
    out = tmp_path / "inspect.yaml"
    code, output = invoke("inspect", BUILDINGS, "--standoff", "3", "--out", str(out), "--hold", "1")
    assert code == 0, output
    assert "roof point" in output
    data = yaml.safe_load(out.read_text())
    assert data["planning"]["enabled"] is True and data["geodetic_origin"]["alt"] == 0.0
    code, output = invoke("inspect", BUILDINGS, "--standoff", "3", "--out", str(out))
    assert code == EXIT_BAD_INPUT and "--overwrite" in flat(output)
    code, output = invoke(
        "inspect", BUILDINGS, "--standoff", "-3", "--out", str(tmp_path / "x.yaml")
    )
    assert code == EXIT_BAD_INPUT
    code, output = invoke("inspect", BUILDINGS, "--out", str(tmp_path / "y.yaml"))
    assert code == EXIT_BAD_INPUT  # --standoff is required
    code, output = invoke("check", str(out))
    assert code == 0, output


@pytest.mark.parametrize(
    ("assignment", "field"),
    [
        ("mission.leg_speeds=[1, -1, 2]", "mission.leg_speeds.1"),
        ("mission.holds_s=[0, -2, 0, 0]", "mission.holds_s.1"),
        ("mission.leg_speeds=[1, 2]", "mission.leg_speeds"),
        ("mission.holds_s=[0, 1]", "mission.holds_s"),
        ("geodetic_origin={lat: 95, lon: 8}", "geodetic_origin.lat"),
    ],
)
def test_bad_mission_timing_or_origin_is_bad_input(assignment: str, field: str) -> None:
    code, output = invoke("run", "thesis-a1", "--plant", "point-mass", "--set", assignment)
    assert code == EXIT_BAD_INPUT, output
    assert field in flat(output)
