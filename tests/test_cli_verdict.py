"""Exit codes carry the verdict: 0 complete, 3 flown but failed, 1 refused, 2 bad input;
the summary line says the same; long work says what it is doing."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc import cli
from waypoint_mpc.cli import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_MISSION_FAILED,
    app,
)
from waypoint_mpc.experiments.bench import avoidance as bench_avoidance
from waypoint_mpc.experiments.bench import city as bench_city
from waypoint_mpc.experiments.bench import fleet as bench_fleet
from waypoint_mpc.experiments.bench import mapping as bench_mapping
from waypoint_mpc.experiments.bench import mavlink as bench_mavlink
from waypoint_mpc.experiments.bench import moving as bench_moving
from waypoint_mpc.experiments.bench import planning as bench_planning
from waypoint_mpc.experiments.bench import reproduce as bench_reproduce
from waypoint_mpc.experiments.bench import sensing as bench_sensing
from waypoint_mpc.experiments.bench import suite as bench
from waypoint_mpc.experiments.bench import sweep as bench_sweep

runner = CliRunner()


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def test_a_completed_mission_exits_0_and_says_complete(short: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["run", str(short), "--out", str(tmp_path / "o"), "--no-figure"])
    assert result.exit_code == 0, result.output
    assert "short on point-mass: complete: 3 of 3 waypoints, no collision" in flat(result.stdout)


def test_a_mission_blown_out_of_the_box_exits_3_with_its_results_written(
    short: Path, tmp_path: Path
) -> None:
    """A 1 N wind along x against the 1 N the Table A thrust box (pinned) allows: it cannot
    be resisted."""
    out = tmp_path / "o"
    result = runner.invoke(
        app,
        [
            "run",
            str(short),
            "--out",
            str(out),
            "--no-figure",
            "--set",
            "disturbance.force=[1.0,0,0]",
            "--set",
            "controller.thrust={min: [-1, -1, 2], max: [1, 1, 19.81]}",
        ],
    )
    assert result.exit_code == EXIT_MISSION_FAILED, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] is False
    assert summary["verdict"] == "left-environment"
    assert "left-environment" in summary["failures"]
    assert f"FAILED: {summary['verdict_message']}" in flat(result.stdout)


def test_a_waypoint_inside_the_post_exits_1_and_a_misspelt_field_2(
    short: Path, tmp_path: Path
) -> None:
    refused = runner.invoke(
        app,
        ["run", str(short), "--out", str(tmp_path / "a"), "--set", "mission.waypoints.1=[2,1.5,1]"],
    )
    assert refused.exit_code == EXIT_CHECK_FAILED, refused.output
    bad = runner.invoke(
        app, ["run", str(short), "--out", str(tmp_path / "b"), "--set", "mission.sped=1"]
    )
    assert bad.exit_code == EXIT_BAD_INPUT, bad.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_slow_warm_up_prints_a_compile_notice(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli, "COMPILE_NOTICE_AFTER_S", 0.05)
    with cli._compile_notice("controller"):
        time.sleep(0.3)
    err = capsys.readouterr().err
    assert "compiling the controller kernels (first use only" in err
    assert "compiled in" in err


def test_fast_warm_up_prints_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with cli._compile_notice("controller"):
        pass
    assert capsys.readouterr().err == ""


def test_bench_reports_progress_before_each_stage(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    monkeypatch.setattr(bench, "point_mass_benchmark", lambda: calls.append("pm") or {"a": 1})
    monkeypatch.setattr(bench, "quadrotor_benchmark", lambda: calls.append("q") or {"b": 2})
    monkeypatch.setattr(
        bench_avoidance, "avoidance_benchmarks", lambda: calls.append("a") or {"c": 3}
    )
    monkeypatch.setattr(
        bench_planning, "planning_benchmarks", lambda: calls.append("p") or {"d": 4}
    )
    monkeypatch.setattr(bench_sweep, "sweep_benchmarks", lambda: calls.append("s") or {"e": 5})
    monkeypatch.setattr(
        bench_reproduce, "reproduce_benchmarks", lambda: calls.append("r") or {"l": 12}
    )
    monkeypatch.setattr(
        bench_city, "city_benchmarks", lambda: calls.append("c") or {"f": {"10 boxes": 6.0}}
    )
    monkeypatch.setattr(bench_sensing, "sensing_benchmarks", lambda: calls.append("n") or {"h": 8})
    monkeypatch.setattr(bench_mavlink, "mavlink_benchmarks", lambda: calls.append("m") or {"g": 7})
    monkeypatch.setattr(bench_fleet, "fleet_benchmarks", lambda: calls.append("fl") or {"i": 9})
    monkeypatch.setattr(bench_moving, "moving_benchmarks", lambda: calls.append("mo") or {"j": 10})
    monkeypatch.setattr(bench_mapping, "mapping_benchmarks", lambda: calls.append("u") or {"k": 11})
    seen: list[tuple[int, int, str]] = []
    figures = bench.run_benchmarks(lambda i, n, what: seen.append((i, n, what)))
    assert figures == {
        "a": 1, "b": 2, "c": 3, "d": 4, "e": 5, "f": {"10 boxes": 6.0}, "h": 8, "g": 7, "i": 9,
        "j": 10, "k": 11, "l": 12,
    }  # fmt: skip
    assert [(i, n) for i, n, _ in seen] == [(k, 12) for k in range(1, 13)]
    assert calls == ["pm", "q", "a", "p", "s", "r", "c", "n", "m", "fl", "mo", "u"]


def test_bench_table_gives_a_figure_per_world_its_own_row(monkeypatch: pytest.MonkeyPatch) -> None:
    import waypoint_mpc.experiments.bench.suite as bench_module

    figures = {"step_us_median_by_obstacles": {"10 boxes": 29.5, "5000 boxes": 30.25}, "n": 3}
    monkeypatch.setattr(bench_module, "run_benchmarks", lambda progress: figures)
    result = CliRunner().invoke(cli.app, ["bench"])
    assert result.exit_code == 0, result.output
    assert "step_us_median_by_obstacles[10 boxes]" in result.output
    assert "step_us_median_by_obstacles[5000 boxes]" in result.output and "30.25" in result.output
    as_json = CliRunner().invoke(cli.app, ["bench", "--json"])
    assert json.loads(as_json.output) == figures
