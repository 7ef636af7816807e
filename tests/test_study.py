"""The study reproduction: run list, parallel runs, table read back against each run's own
files, figures, report, the inside-obstacle path split and the command alignment on
hand-made data, and the results-directory policy."""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import CLUSTER_WORKERS
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.study import CSV_COLUMNS, StudyReport, check_study_dir, reproduce
from waypoint_mpc.experiments.study_figures import command_difference, inside_mask, split_path
from waypoint_mpc.experiments.study_runs import Family, RunRecord, StudyRun, select_runs, study_runs
from waypoint_mpc.experiments.sweeps.executors import Executor, reusing_local_cluster
from waypoint_mpc.scenarios.sections import PlantKind
from waypoint_mpc.world.polytope import Polytope

pytestmark = pytest.mark.xdist_group("test_study")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): the reduced study
(module fixture, ~20 s) is flown once."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# One A1 row of two radii, one A2 run that enters the roof (avoidance off at 5 m/s), and
# both B runs: every figure is drawn. Point mass: the whole set flies in about a second.
REDUCED = (
    StudyRun(Family.A1, 3.0, 0.0),
    StudyRun(Family.A1, 3.0, 1.0),
    StudyRun(Family.A2, 5.0, 0.0),
    StudyRun(Family.B, 4.0, 0.0),
    StudyRun(Family.B, 4.0, 1.5),
)
FIGURES = ("a1-xy", "a2-xz", "b-paths-3d", "b-commands", "b-command-difference")


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory, local_cluster: Executor) -> StudyReport:
    """The reduced study on 2 workers: the session's local cluster (conftest)."""
    out = tmp_path_factory.mktemp("study") / "reproduce"
    with reusing_local_cluster(local_cluster, CLUSTER_WORKERS):
        return reproduce(out, plant=PlantKind.POINT_MASS, runs=REDUCED, workers=2)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# --- the run list --------------------------------------------------------------------------


def test_study_runs_are_the_26_runs_of_scenarios_md() -> None:
    runs = study_runs()
    family_a = {(r.family, r.speed, r.perception_radius) for r in runs if r.family is not Family.B}
    expected_a = set(
        itertools.product((Family.A1, Family.A2), (3.0, 4.0, 5.0), (0.0, 0.1, 0.5, 1.0))
    )
    assert family_a == expected_a
    assert [(r.speed, r.perception_radius) for r in runs if r.family is Family.B] == [
        (4.0, 0.0),
        (4.0, 1.5),
    ]
    assert len(runs) == 26
    assert len({r.name for r in runs}) == 26
    assert StudyRun(Family.A1, 3.0, 0.5).name == "a1-v3-beta0.5"
    assert StudyRun(Family.B, 4.0, 1.5).name == "b-beta1.5"


def test_each_run_loads_its_builtin_with_its_speed_radius_and_plant() -> None:
    run = StudyRun(Family.A2, 5.0, 0.1)
    scenario = run.load(PlantKind.POINT_MASS)
    assert scenario.name == "a2-v5-beta0.1"
    assert scenario.mission.speed == 5.0
    assert scenario.controller.perception_radius == 0.1
    assert scenario.plant is PlantKind.POINT_MASS
    # Everything else is the built-in's (SCENARIOS.md Table A).
    assert scenario.mission.waypoints[0] == (9.0, 8.0, 16.0)
    assert run.load().plant is PlantKind.QUADROTOR


def test_select_runs_keeps_study_order_and_refuses_unknown_names() -> None:
    picked = select_runs(["b-beta0", "a1-v3-beta0"])
    assert [r.name for r in picked] == ["a1-v3-beta0", "b-beta0"]
    with pytest.raises(ConfigError, match="no such run"):
        select_runs(["a1-v6-beta0"])


# --- what reproduce writes -----------------------------------------------------------------


@pytest.mark.slow
def test_reproduce_writes_every_figure_as_png_and_svg(study: StudyReport) -> None:
    figures = study.out_dir / "figures"
    assert sorted(p.name for p in figures.iterdir()) == sorted(
        f"{stem}.{ext}" for stem in FIGURES for ext in ("png", "svg")
    )
    for stem in FIGURES:
        assert (figures / f"{stem}.png").read_bytes().startswith(PNG_SIGNATURE)
        assert "<svg" in (figures / f"{stem}.svg").read_text()[:2000]
    assert [p.as_posix() for p in study.figures] == [
        f"figures/{stem}.{ext}" for stem in FIGURES for ext in ("png", "svg")
    ]


@pytest.mark.slow
def test_every_run_has_its_own_results_folder(study: StudyReport) -> None:
    for run in REDUCED:
        folder = study.out_dir / "runs" / run.name
        assert {"summary.json", "timeseries.csv", "path.csv", "scenario.yaml", "run.png"} <= {
            p.name for p in folder.iterdir()
        }
        flown = yaml.safe_load((folder / "scenario.yaml").read_text())
        assert flown["name"] == run.name
        assert flown["mission"]["speed"] == run.speed
        assert flown["controller"]["perception_radius"] == run.perception_radius
        assert flown["plant"] == "point-mass"


@pytest.mark.slow
def test_table_has_one_row_per_run_in_study_order(study: StudyReport) -> None:
    rows = read_csv(study.out_dir / "results.csv")
    assert [r["run"] for r in rows] == [r.name for r in REDUCED]
    assert tuple(rows[0]) == CSV_COLUMNS
    markdown = (study.out_dir / "results.md").read_text()
    for run in REDUCED:
        assert markdown.count(f"| `{run.name}` |") == 1


def _number(text: str) -> float | None:
    return None if text == "" else float(text)


@pytest.mark.slow
def test_table_values_equal_each_runs_summary_json(study: StudyReport) -> None:
    """Read back independently: results.csv against runs/NAME/summary.json, and the mean
    speed against the path length in runs/NAME/path.csv up to the mission time."""
    for row in read_csv(study.out_dir / "results.csv"):
        folder = study.out_dir / "runs" / row["run"]
        summary = json.loads((folder / "summary.json").read_text())
        assert row["collided"] == ("true" if summary["collided"] else "false")
        assert row["exit_status"] == summary["exit_status"]
        for column, key in [
            ("time_inside_s", "time_inside_s"),
            ("max_penetration_m", "max_penetration_m"),
            ("min_clearance_m", "min_clearance_m"),
            ("mission_time_s", "mission_time_s"),
            ("speed_mps", "reference_speed_mps"),
        ]:
            assert _number(row[column]) == summary[key], column
        for column in ("waypoints_reached", "waypoints_total", "softened_steps", "fallback_steps"):
            assert int(row[column]) == summary[column], column
        for axis in summary["axes"]:
            assert float(row[f"saturated_{axis['axis']}_s"]) == axis["saturated_time_s"]
        assert summary["waypoints_reached"] == summary["waypoints_total"]  # all complete
        path = np.loadtxt(folder / "path.csv", delimiter=",", skiprows=1)
        t, p = path[:, 0], path[:, 1:4]
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        mission_time = summary["mission_time_s"]
        expected = float(np.interp(mission_time, t, length)) / mission_time
        assert float(row["mean_speed_mps"]) == pytest.approx(expected, rel=1e-6)
        assert float(row["speed_ratio"]) == pytest.approx(expected / summary["reference_speed_mps"])


@pytest.mark.slow
def test_the_runs_behave_as_in_the_study(study: StudyReport) -> None:
    """A2 at 5 m/s without avoidance sinks into the roof; B with beta = 1.5 m stays out of
    the buildings while B without avoidance does not (SCENARIOS.md's contrast)."""
    collided = {row.run: row.collided for row in study.rows}
    assert collided["a2-v5-beta0"]
    assert collided["b-beta0"]
    assert not collided["b-beta1.5"]


@pytest.mark.slow
def test_report_shows_every_figure_every_run_and_the_parameters(study: StudyReport) -> None:
    report = (study.out_dir / "REPORT.md").read_text()
    for stem in FIGURES:
        assert f"](figures/{stem}.png)" in report
        assert f"](figures/{stem}.svg)" in report
    for run in REDUCED:
        assert f"`{run.name}`" in report
    for text in ("point-mass", "waypoint-mpc 0", "wall time", "generated", "[0.1, 0, 0]"):
        assert text in report
    assert "| control weight \N{GREEK SMALL LETTER RHO} | 20 |" in report  # Table A
    assert "| control weight \N{GREEK SMALL LETTER RHO} | 5 |" in report  # Table B
    # Every linked file exists (relative links).
    for link in [part.split(")")[0] for part in report.split("](")[1:]]:
        assert (study.out_dir / link).is_file(), link


@pytest.mark.slow
def test_records_carry_the_dense_path_and_commands(study: StudyReport) -> None:
    for record in study.records:
        folder = study.out_dir / "runs" / record.run.name
        path = np.loadtxt(folder / "path.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(record.path_positions, path[:, 1:4], rtol=1e-8, atol=1e-8)
        series = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1, usecols=(0,))
        np.testing.assert_allclose(record.command_times, series, atol=1e-9)
        assert record.accelerations.shape == (len(series), 3)


def test_one_worker_flies_in_process_and_draws_only_the_figures_it_can(tmp_path: Path) -> None:
    report = reproduce(
        tmp_path / "one",
        plant=PlantKind.POINT_MASS,
        runs=[StudyRun(Family.A2, 3.0, 0.0, overrides=("simulation.max_time=4",))],
        workers=1,
    )
    assert report.workers == 1
    assert sorted(p.name for p in (tmp_path / "one" / "figures").iterdir()) == [
        "a2-xz.png",
        "a2-xz.svg",
    ]
    assert "`simulation.max_time=4`" in (tmp_path / "one" / "REPORT.md").read_text()
    assert report.rows[0].exit_status == "time-limit"


# --- the results-directory policy ----------------------------------------------------------


def test_reproduce_refuses_a_non_empty_directory_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="already holds results"):
        reproduce(out, plant=PlantKind.POINT_MASS, runs=REDUCED[:1], workers=1)
    with pytest.raises(ConfigError, match="not an earlier reproduction"):
        reproduce(out, plant=PlantKind.POINT_MASS, runs=REDUCED[:1], workers=1, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging left behind


@pytest.mark.slow
def test_overwrite_replaces_an_earlier_reproduction_only(tmp_path: Path) -> None:
    out = tmp_path / "out"
    short = StudyRun(Family.A2, 3.0, 0.0, overrides=("simulation.max_time=2",))
    reproduce(out, plant=PlantKind.POINT_MASS, runs=[short], workers=1)
    check_study_dir(out, overwrite=True)  # an earlier reproduction: may be replaced
    with pytest.raises(ConfigError, match="--overwrite"):
        check_study_dir(out)
    other = StudyRun(Family.A2, 4.0, 0.0, overrides=("simulation.max_time=2",))
    reproduce(out, plant=PlantKind.POINT_MASS, runs=[other], workers=1, overwrite=True)
    assert [p.name for p in (out / "runs").iterdir()] == ["a2-v4-beta0"]
    (out / "runs" / "a2-v4-beta0" / "extra.txt").write_text("mine")
    with pytest.raises(ConfigError, match=r"extra\.txt"):
        check_study_dir(out, overwrite=True)


def test_reproduce_refuses_duplicate_runs_and_bad_workers(tmp_path: Path) -> None:
    run = StudyRun(Family.A1, 3.0, 0.0)
    with pytest.raises(ConfigError, match="unique"):
        reproduce(tmp_path / "x", runs=[run, run])
    with pytest.raises(ConfigError, match="workers"):
        reproduce(tmp_path / "x", runs=[run], workers=0)
    assert not (tmp_path / "x").exists()


# --- the inside-obstacle split, on hand-made paths -----------------------------------------

UNIT_BOX = Polytope.from_box([0, 0, 0], [1, 1, 1])


def test_split_path_cuts_a_straight_pass_exactly_at_the_faces() -> None:
    x = np.array([-0.45, -0.15, 0.15, 0.45, 0.75, 1.05, 1.35])
    path = np.column_stack([x, np.full(7, 0.5), np.full(7, 0.5)])
    pieces = split_path(path, [UNIT_BOX])
    assert len(pieces.inside) == 1
    assert len(pieces.outside) == 2
    np.testing.assert_allclose(pieces.inside[0][:, 0], [0.0, 0.15, 0.45, 0.75, 1.0])
    np.testing.assert_allclose(pieces.outside[0][:, 0], [-0.45, -0.15, 0.0])
    np.testing.assert_allclose(pieces.outside[1][:, 0], [1.0, 1.05, 1.35])
    np.testing.assert_allclose(pieces.inside[0][:, 1:], 0.5)


def test_split_path_enters_through_the_last_face_plane_crossed() -> None:
    """From (-0.2, -0.1) to (0.3, 0.4) the segment crosses y = 0 (at x = -0.1, still
    outside) before x = 0: it enters at t = 0.4, the point (0, 0.1)."""
    path = np.array([[-0.2, -0.1, 0.5], [0.3, 0.4, 0.5]])
    pieces = split_path(path, [UNIT_BOX])
    np.testing.assert_allclose(pieces.outside[0][-1], [0.0, 0.1, 0.5])
    np.testing.assert_allclose(pieces.inside[0], [[0.0, 0.1, 0.5], [0.3, 0.4, 0.5]])


def test_split_path_with_two_obstacles_and_a_path_starting_inside() -> None:
    second = Polytope.from_box([2, 0, 0], [3, 1, 1])
    x = np.array([0.5, 1.5, 2.5, 3.5])
    path = np.column_stack([x, np.full(4, 0.5), np.full(4, 0.5)])
    assert inside_mask(path, [UNIT_BOX, second]).tolist() == [True, False, True, False]
    pieces = split_path(path, [UNIT_BOX, second])
    assert [p[:, 0].tolist() for p in pieces.inside] == [[0.5, 1.0], [2.0, 2.5, 3.0]]
    assert [p[:, 0].tolist() for p in pieces.outside] == [[1.0, 1.5, 2.0], [3.0, 3.5]]


def test_split_path_of_a_path_that_never_enters_is_the_path() -> None:
    path = np.column_stack([np.linspace(-1, 2, 5), np.full(5, 2.0), np.zeros(5)])
    pieces = split_path(path, [UNIT_BOX])
    assert pieces.inside == ()
    np.testing.assert_array_equal(pieces.outside[0], path)


# --- aligning the two B runs' commands -----------------------------------------------------


def _record(times: np.ndarray, accelerations: np.ndarray) -> RunRecord:
    return RunRecord(
        run=StudyRun(Family.B, 4.0, 0.0),
        summary={},
        path_positions=np.zeros((1, 3)),
        command_times=times,
        accelerations=accelerations,
        acceleration_lower=-np.ones(3),
        acceleration_upper=np.ones(3),
        waypoints=np.zeros((2, 3)),
        obstacles=(),
    )


def test_command_difference_uses_the_shared_instants_up_to_the_shorter_run() -> None:
    t_long, t_short = np.arange(8) * 0.1, np.arange(5) * 0.1
    long = _record(t_long, np.column_stack([t_long, 2 * t_long, np.ones(8)]))
    short = _record(t_short, np.column_stack([np.zeros(5), t_short, np.ones(5)]))
    t, diff = command_difference(long, short)
    np.testing.assert_allclose(t, t_short)
    np.testing.assert_allclose(diff, np.column_stack([-t_short, -t_short, np.zeros(5)]))


def test_command_difference_holds_the_coarser_runs_command_between_its_instants() -> None:
    coarse = _record(np.array([0.0, 0.2, 0.4]), np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]]))
    fine = _record(np.arange(5) * 0.1, np.zeros((5, 3)))
    t, diff = command_difference(coarse, fine)
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(diff[:, 0], [-1.0, -1.0, -2.0, -2.0, -3.0])
