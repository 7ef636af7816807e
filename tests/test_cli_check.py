"""``waypoint-mpc check`` and the pre-flight refusal of ``run``, through Typer's test runner:
exit codes 0 (no errors), 1 (errors), 2 (unreadable), the JSON report, and ``run`` refusing
a scenario with errors before writing anything unless ``--force``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.cli import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, app

runner = CliRunner()

# The short mission's second waypoint moved into the post (x 1.5..2.5, y 1..2, z 0..3).
INSIDE_POST = "mission.waypoints.1=[2, 1.5, 1]"


def invoke(*args: str) -> Result:
    return runner.invoke(app, list(args))


def flat(text: str) -> str:
    """Output with rich's line wrapping and table borders undone."""
    for border in "│┃┏┓┗┛┡┩└┘━─┳┻╇┼┴┬":
        text = text.replace(border, " ")
    return " ".join(text.split())


def squashed(text: str) -> str:
    """``flat`` without any spaces: table cells fold long paths across lines."""
    return flat(text).replace(" ", "")


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def report(result: Result) -> dict[str, object]:
    data = json.loads(result.stdout)
    assert isinstance(data, dict)
    return data


# --- check ---------------------------------------------------------------------------------


def test_check_clean_scenario_exits_0(short: Path) -> None:
    result = invoke("check", str(short), "--plant", "point-mass")
    assert result.exit_code == 0, result.output
    assert "short: 0 error(s), 0 warning(s): ready to fly" in flat(result.stdout)


def test_check_warnings_only_exits_0_and_lists_them(short: Path) -> None:
    result = invoke("check", str(short), "--set", "controller.perception_radius=0")
    assert result.exit_code == 0, result.output
    text = flat(result.stdout)
    assert "avoidance-off" in text
    assert "controller.perception_radius" in squashed(result.stdout)
    assert "0 error(s), 1 warning(s)" in text


def test_check_errors_exit_1_with_code_and_item(short: Path) -> None:
    result = invoke("check", str(short), "--set", INSIDE_POST)
    assert result.exit_code == EXIT_CHECK_FAILED == 1, result.output
    text = flat(result.stdout)
    assert "waypoint-in-obstacle" in text
    assert "mission.waypoints.1" in squashed(result.stdout)
    assert "not ready to fly" in text


def test_check_json_is_one_object_with_counts(short: Path) -> None:
    result = invoke("check", str(short), "--json", "--set", INSIDE_POST)
    assert result.exit_code == 1
    data = report(result)
    assert data["scenario"] == "short"
    assert data["ok"] is False
    findings = data["findings"]
    assert isinstance(findings, list)
    assert data["errors"] == sum(f["severity"] == "error" for f in findings) >= 1
    assert data["warnings"] == sum(f["severity"] == "warning" for f in findings)
    assert {"code": "waypoint-in-obstacle", "item": "mission.waypoints.1"}.items() <= next(
        f for f in findings if f["code"] == "waypoint-in-obstacle"
    ).items()
    # The legs into and out of the waypoint cross the post too.
    assert {f["item"] for f in findings if f["code"] == "leg-crosses-obstacle"} == {
        "leg 0->1, obstacles.0 (post)",
        "leg 1->2, obstacles.0 (post)",
    }


def test_check_json_of_a_builtin_exits_0() -> None:
    result = invoke("check", "roof-inspection", "--json")
    assert result.exit_code == 0, result.output
    assert report(result) == {
        "scenario": "roof-inspection",
        "ok": True,
        "errors": 0,
        "warnings": 0,
        "findings": [],
    }


def test_check_reports_a_duplicate_waypoint_that_run_refuses_to_load(short: Path) -> None:
    duplicate = "mission.waypoints.2=[4, 0, 1]"
    result = invoke("check", str(short), "--json", "--set", duplicate)
    assert result.exit_code == 1
    assert [(f["code"], f["item"]) for f in report(result)["findings"]] == [  # type: ignore[union-attr]
        ("waypoint-duplicate", "mission.waypoints.2")
    ]
    assert invoke("run", str(short), "--set", duplicate).exit_code == EXIT_BAD_INPUT


@pytest.mark.parametrize(
    "args",
    [
        ["--set", "mission.sped=3"],
        ["--set", "mission.speed"],
        ["--set", "mission.speed=[1,"],
        ["--plant", "helicopter"],
    ],
    ids=["unknown-field", "no-equals", "not-yaml", "bad-plant"],
)
def test_check_unreadable_input_exits_2(short: Path, args: list[str]) -> None:
    result = invoke("check", str(short), *args)
    assert result.exit_code == EXIT_BAD_INPUT == 2, result.output
    assert flat(result.stderr).startswith("error:")


def test_check_missing_file_exits_2(tmp_path: Path) -> None:
    result = invoke("check", str(tmp_path / "absent.yaml"))
    assert result.exit_code == 2
    assert "file not found" in flat(result.stderr)


# --- run's pre-flight refusal ----------------------------------------------------------


def test_run_refuses_a_scenario_with_errors_and_writes_nothing(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "results" / "out"
    result = invoke("run", str(short), "--out", str(out), "--set", INSIDE_POST)
    assert result.exit_code == 1, result.output
    text = flat(result.stderr)
    assert "waypoint-in-obstacle" in text
    assert "--force" in text
    assert "waypoints reached" not in result.stdout  # it did not fly
    assert not (tmp_path / "results").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.yaml"]


def test_run_force_flies_despite_errors(short: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = invoke(
        "run", str(short), "--out", str(out), "--no-figure", "--force", "--set", INSIDE_POST
    )
    # It flies, and the waypoint inside the post makes the mission fail: exit 3, not 1.
    assert result.exit_code == 3, result.output
    assert "flying anyway (--force)" in flat(result.stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["waypoints_total"] == 3
    assert summary["passed"] is False


def test_run_with_warnings_only_flies_and_mentions_them(short: Path, tmp_path: Path) -> None:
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
    assert "pre-flight check: 1 warning(s)" in flat(result.stderr)
    assert (out / "summary.json").is_file()


def test_run_bad_input_still_exits_2_before_the_check(short: Path, tmp_path: Path) -> None:
    result = invoke("run", str(short), "--out", str(tmp_path / "out"), "--set", "mission.speed=-2")
    assert result.exit_code == 2
    assert "mission.speed" in flat(result.stderr)


# --- a thin wedge ----------------------------------------------------------------------------

SLIVER = (
    "obstacles.0={name: sliver, vertices: [[5, 3, 0], [12, 3.0000000001, 0], [19, 3, 0], "
    "[5, 3, 10], [12, 3.0000000001, 10], [19, 3, 10]]}"
)
"""A prism over a triangle whose middle corner is 1e-10 m off the line of the others."""


def test_run_refuses_a_wedge_too_thin_for_its_faces_with_exit_2(
    short: Path, tmp_path: Path
) -> None:
    out = tmp_path / "runs"
    result = invoke("run", str(short), "--set", SLIVER, "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT == 2, result.output
    message = flat(result.stderr)
    assert message.startswith("error:")
    assert "obstacles.0.vertices" in message
    assert "obstacle 'sliver' is thinner than the minimum width for its faces" in message
    assert "Traceback" not in result.output
    assert not out.exists()


def test_check_reports_a_wedge_too_thin_for_its_faces(short: Path) -> None:
    result = invoke("check", str(short), "--set", SLIVER)
    assert result.exit_code == EXIT_CHECK_FAILED == 1, result.output
    assert "obstacle 'sliver' is thinner than the minimum width" in flat(result.stdout)
