"""Runner: a short point-mass scenario flown and written to disk; the files read back
against the in-memory result; refusing, overwriting and failing writes."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import waypoint_mpc.reports.run_figure
from conftest import REQUIRED_KEYS
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.run_folder import check_out_dir, default_run_directory, write_outputs
from waypoint_mpc.scenarios.loading import load_scenario, scenario_from_dict

pytestmark = pytest.mark.xdist_group("test_run_folder")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): the results folder
(module fixture, a figure among its files) is written once."""

RESULT_FILES = {"summary.json", "timeseries.csv", "path.csv", "scenario.yaml", "run.png"}


@pytest.fixture(scope="module")
def written(outcome: RunOutcome, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "short"
    write_outputs(outcome, out)
    return out


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# --- the run itself --------------------------------------------------------------------


def test_short_run_completes_every_waypoint_without_collision(outcome: RunOutcome) -> None:
    s = outcome.summary
    assert s.exit_status == "completed"
    assert (s.waypoints_reached, s.waypoints_total) == (3, 3)
    assert not s.collided
    assert s.plant == "point-mass"
    assert s.scenario == "short"
    # The post stands 1 m beside the first leg (y = 0 vs y >= 1): clearance cannot exceed it.
    assert s.min_clearance_m is not None
    assert 0.0 < s.min_clearance_m <= 1.0 + 1e-9


def test_outcome_carries_the_scenarios_mission_and_obstacles(outcome: RunOutcome) -> None:
    np.testing.assert_array_equal(outcome.mission.waypoints, [[0, 0, 1], [4, 0, 1], [4, 4, 1]])
    assert [o.name for o in outcome.obstacles] == ["post"]
    assert outcome.result.n_steps > 0


# --- the files written -----------------------------------------------------------------


def test_write_outputs_writes_every_result_file(written: Path) -> None:
    assert {p.name for p in written.iterdir()} == RESULT_FILES
    assert (written / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_outputs_returns_the_files_it_wrote(outcome: RunOutcome, tmp_path: Path) -> None:
    files = write_outputs(outcome, tmp_path / "run")
    assert files == sorted((tmp_path / "run").iterdir())


def test_summary_json_holds_the_required_keys_equal_to_the_run_summary(
    written: Path, outcome: RunOutcome
) -> None:
    data = json.loads((written / "summary.json").read_text())
    assert set(data) >= REQUIRED_KEYS
    expected = outcome.summary.to_dict()
    for key in REQUIRED_KEYS:
        assert data[key] == expected[key], key
    assert data["waypoints_reached"] == outcome.summary.waypoints_reached == 3
    assert data["collided"] is False
    assert data["obstacles"][0]["name"] == "post"
    assert data["steps"] == outcome.result.n_steps


def test_timeseries_csv_has_one_row_per_controller_step(written: Path, outcome: RunOutcome) -> None:
    with (written / "timeseries.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = outcome.result.table()
    assert len(rows) == outcome.result.n_steps
    assert list(rows[0]) == list(table)
    for name in ("t_s", "x_m", "y_m", "vz_mps", "ux_mps2", "Fz_N", "max_slack_m"):
        column = np.array([float(r[name]) for r in rows])
        np.testing.assert_allclose(column, np.asarray(table[name], float), rtol=1e-8, atol=1e-12)
    for name in ("target", "softened", "fallback", "qp_iterations"):
        assert [int(r[name]) for r in rows] == [int(v) for v in table[name]], name
    # Sampled every controller period T = 0.1 s from t = 0.
    times = np.array([float(r["t_s"]) for r in rows])
    np.testing.assert_allclose(times, 0.1 * np.arange(len(rows)), atol=1e-9)


def test_path_csv_is_the_dense_plant_path(written: Path, outcome: RunOutcome) -> None:
    with (written / "path.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(outcome.result.path_times)
    xyz = np.array([[float(r[f"{a}_m"]) for a in "xyz"] for r in rows])
    np.testing.assert_allclose(xyz, outcome.result.path_positions, rtol=1e-8, atol=1e-12)


def test_scenario_yaml_reloads_to_the_same_scenario(written: Path, outcome: RunOutcome) -> None:
    again = scenario_from_dict(yaml.safe_load((written / "scenario.yaml").read_text()))
    assert again == outcome.scenario
    assert load_scenario(str(written / "scenario.yaml")) == outcome.scenario


def test_no_figure_writes_no_png(outcome: RunOutcome, tmp_path: Path) -> None:
    write_outputs(outcome, tmp_path / "run", figure=False)
    assert {p.name for p in (tmp_path / "run").iterdir()} == RESULT_FILES - {"run.png"}


def test_write_outputs_creates_missing_parent_folders(outcome: RunOutcome, tmp_path: Path) -> None:
    out = tmp_path / "a" / "b" / "run"
    write_outputs(outcome, out, figure=False)
    assert (out / "summary.json").is_file()


def test_empty_existing_directory_is_used(outcome: RunOutcome, tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    write_outputs(outcome, out, figure=False)
    assert (out / "summary.json").is_file()


# --- never replacing another run silently ----------------------------------------------


def test_non_empty_out_dir_is_refused_and_left_untouched(
    outcome: RunOutcome, written: Path
) -> None:
    before = snapshot(written)
    with pytest.raises(ConfigError) as info:
        write_outputs(outcome, written)
    assert info.value.field == "--out"
    assert str(written) in str(info.value)
    assert "--overwrite" in str(info.value)
    assert snapshot(written) == before
    assert [p.name for p in written.parent.iterdir()] == [written.name]  # no staging left


def test_out_path_that_is_a_file_is_refused(outcome: RunOutcome, tmp_path: Path) -> None:
    target = tmp_path / "results"
    target.write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ConfigError, match="--out"):
            write_outputs(outcome, target, overwrite=overwrite)
    assert target.read_text() == "keep me"


def test_overwrite_replaces_an_earlier_runs_results(outcome: RunOutcome, tmp_path: Path) -> None:
    out = tmp_path / "run"
    write_outputs(outcome, out, figure=False)
    (out / "summary.json").write_text("{}")  # stands for a different earlier run
    write_outputs(outcome, out, overwrite=True)
    assert {p.name for p in out.iterdir()} == RESULT_FILES
    data = json.loads((out / "summary.json").read_text())
    assert data["waypoints_total"] == 3
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_overwrite_refuses_a_folder_holding_other_files(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    out = tmp_path / "notes"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(ConfigError, match=r"thesis\.tex"):
        write_outputs(outcome, out, overwrite=True)
    assert snapshot(out) == {"thesis.tex": b"precious"}


def test_check_out_dir_accepts_a_new_or_empty_directory(tmp_path: Path) -> None:
    check_out_dir(tmp_path / "new")
    check_out_dir(tmp_path)  # empty
    assert list(tmp_path.iterdir()) == []


def test_default_run_directory_never_reuses_a_taken_name(tmp_path: Path) -> None:
    first = default_run_directory("short", root=tmp_path)
    assert first == tmp_path / "short"
    first.mkdir()
    second = default_run_directory("short", root=tmp_path)
    assert second == tmp_path / "short-2"
    second.mkdir()
    assert default_run_directory("short", root=tmp_path) == tmp_path / "short-3"
    assert not (tmp_path / "short-3").exists()  # naming creates nothing


# --- a failing write leaves nothing behind ---------------------------------------------


def boom(*args: object, **kwargs: object) -> None:
    raise RuntimeError("figure failed")


def test_write_failing_midway_leaves_no_directory_and_no_staging(
    outcome: RunOutcome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(waypoint_mpc.reports.run_figure, "run_figure", boom)
    with pytest.raises(RuntimeError, match="figure failed"):
        write_outputs(outcome, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_write_failing_midway_removes_the_parents_it_created(
    outcome: RunOutcome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(waypoint_mpc.reports.run_figure, "run_figure", boom)
    with pytest.raises(RuntimeError):
        write_outputs(outcome, tmp_path / "a" / "b" / "run")
    assert list(tmp_path.iterdir()) == []


def test_overwrite_failing_midway_keeps_the_earlier_results(
    outcome: RunOutcome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    write_outputs(outcome, out, figure=False)
    before = snapshot(out)
    monkeypatch.setattr(waypoint_mpc.reports.run_figure, "run_figure", boom)
    with pytest.raises(RuntimeError):
        write_outputs(outcome, out, overwrite=True)
    assert snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_results_folder_gets_the_umask_permissions_of_any_new_folder(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    import os

    reference = tmp_path / "plain"
    reference.mkdir()  # what the umask gives a folder made the ordinary way
    out = tmp_path / "run"
    write_outputs(outcome, out, figure=False)
    assert (out.stat().st_mode & 0o777) == (reference.stat().st_mode & 0o777)
    previous = os.umask(0o022)
    try:
        write_outputs(outcome, tmp_path / "run-022", figure=False)
    finally:
        os.umask(previous)
    assert ((tmp_path / "run-022").stat().st_mode & 0o777) == 0o755


# --- the claim -------------------------------------------------------------------------


def test_claim_new_folder_takes_the_next_free_name_and_gives_it_back(tmp_path: Path) -> None:
    from waypoint_mpc.reports.run_folder import LOCK_FILE, claim_new_folder

    (tmp_path / "short").mkdir()
    with claim_new_folder("short", root=tmp_path) as claim:
        assert claim.path == tmp_path / "short-2"
        assert (claim.path / LOCK_FILE).is_file()  # the lock, while held
        with claim_new_folder("short", root=tmp_path) as other:
            assert other.path == tmp_path / "short-3"
    # Nothing committed: the folders made are gone again, the one that was there stays.
    assert [p.name for p in tmp_path.iterdir()] == ["short"]


def test_a_lock_with_a_dead_pid_is_stale_and_taken_over(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    import subprocess
    import sys

    from waypoint_mpc.reports.run_folder import LOCK_FILE

    dead = int(
        subprocess.run(
            [sys.executable, "-c", "import os; print(os.getpid())"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK_FILE).write_text(json.dumps({"pid": dead, "started": "earlier"}))
    write_outputs(outcome, out, figure=False)
    assert {p.name for p in out.iterdir()} == RESULT_FILES - {"run.png"}


def test_an_out_under_a_file_is_refused_and_nothing_is_made(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    (tmp_path / "file").write_text("keep me")
    with pytest.raises(ConfigError, match="--out"):
        write_outputs(outcome, tmp_path / "file" / "a" / "run", figure=False)
    assert [p.name for p in tmp_path.iterdir()] == ["file"]
    assert (tmp_path / "file").read_text() == "keep me"


def test_check_out_dir_ignores_a_claims_own_entries(tmp_path: Path) -> None:
    from waypoint_mpc.reports.run_folder import LOCK_FILE

    (tmp_path / LOCK_FILE).write_text("{}")
    (tmp_path / ".waypoint-mpc-staging-0000").mkdir()
    check_out_dir(tmp_path)  # empty as far as results go
