"""Sweep specs without flying: validation (every bad input refused with its field named,
before anything starts, nothing written), the expansion into runs (order, ids, seeds and
draws that depend only on the spec), the override values, the row flattening, and the
study's spec."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.experiments.study_runs import study_plan, study_runs
from waypoint_mpc.experiments.sweeps.engine import batch_size, make_batches
from waypoint_mpc.experiments.sweeps.plan import SweepPlan, load_plan, yaml_value
from waypoint_mpc.experiments.sweeps.rows import flatten_summary
from waypoint_mpc.experiments.sweeps.spec import SpecError

TINY = {
    "base": "thesis-a2",
    "set": ["plant=point-mass", "simulation.max_time=2"],
    "grid": {"mission.speed": [3.0, 4.0], "controller.perception_radius": [0.0, 1.0]},
    "random": {"mission.detection_radius": {"uniform": [0.8, 1.2]}},
    "repeats": 2,
}


def write(tmp_path: Path, data: dict[str, object], name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def plan_of(tmp_path: Path, data: dict[str, object]) -> SweepPlan:
    return load_plan(write(tmp_path, data))


def flat(text: str) -> str:
    return " ".join(text.split())


# --- refused before anything starts ------------------------------------------------------------

BAD = [
    pytest.param({**TINY, "grid": {"mission.sped": [3.0]}}, "grid.mission.sped", id="grid-key"),
    pytest.param(
        {**TINY, "random": {"controller.beta": {"uniform": [0, 1]}}},
        "random.controller.beta",
        id="random-key",
    ),
    pytest.param({**TINY, "set": ["mission.sped=3"]}, "set.0", id="set-key"),
    pytest.param(
        {**TINY, "grid": {"obstacles.4.box.max": [[1, 2, 3]]}},
        "grid.obstacles.4.box.max",
        id="list-index",
    ),
    pytest.param({**TINY, "grid": {"mission.speed": []}}, "grid.mission.speed", id="empty-grid"),
    pytest.param({**TINY, "grid": {}}, "grid", id="grid-without-keys"),
    pytest.param(
        {**TINY, "random": {"mission.speed": {"uniform": [4.0, 2.0]}}},
        "random.mission.speed.uniform",
        id="inverted-uniform",
    ),
    pytest.param(
        {
            "base": "thesis-a2",
            "random": {"mission.speed": {"normal": {"mean": 3, "std": 1, "clip": [5, 1]}}},
        },
        "random.mission.speed.normal.clip",
        id="inverted-clip",
    ),
    pytest.param(
        {"base": "thesis-a2", "random": {"mission.speed": {"normal": {"mean": 3, "std": -1}}}},
        "random.mission.speed.normal.std",
        id="negative-std",
    ),
    pytest.param(
        {**TINY, "grid": {"mission.speed": [3.0, math.nan]}}, "grid.mission.speed.1", id="nan"
    ),
    pytest.param({**TINY, "set": ["mission.speed=.inf"]}, "set.0", id="inf-in-set"),
    pytest.param(
        {"base": "thesis-a2", "random": {"mission.speed": {"uniform": [1, math.inf]}}},
        "random.mission.speed.uniform",
        id="inf-bound",
    ),
    pytest.param(
        {**TINY, "grid": {"mission.speed": [3.0, -1.0]}}, "grid.mission.speed.1", id="bad-value"
    ),
    pytest.param(
        {**TINY, "random": {"controller.period": {"choice": [0.1, 0.0]}}},
        "random.controller.period",
        id="bad-choice",
    ),
    pytest.param({**TINY, "repeats": 0}, "repeats", id="repeats"),
    pytest.param({**TINY, "bogus": 1}, "bogus", id="unknown-field"),
    pytest.param({**TINY, "base": "thesis-a9"}, "base", id="base"),
    pytest.param({"grid": {"mission.speed": [3.0]}}, "base", id="no-base-no-worlds"),
    pytest.param({**TINY, "run_name": "v{mission.speed:g}"}, "run_name", id="duplicate-run-names"),
    pytest.param({**TINY, "run_name": "v{speed}"}, "run_name", id="unknown-template-field"),
    pytest.param(
        {"worlds": {"n_obstacles": [5, 2]}, "set": ["plant=point-mass"]},
        "worlds.n_obstacles",
        id="inverted-world-range",
    ),
    pytest.param(
        {**TINY, "grid": {"worlds.n_obstacles": [3]}}, "grid.worlds.n_obstacles", id="no-worlds"
    ),
    pytest.param(
        {**TINY, "random": {"mission.speed": {"uniform": [2, 3]}}, "grid": {"mission.speed": [3]}},
        "random.mission.speed",
        id="grid-and-random",
    ),
    pytest.param({**TINY, "grid": {"name": ["a"]}}, "grid.name", id="reserved-name"),
    pytest.param(
        {"parts": [{"name": "a", "base": "thesis-a1"}, {"name": "a", "base": "thesis-a2"}]},
        "parts",
        id="duplicate-parts",
    ),
]


@pytest.mark.parametrize(("data", "field"), BAD)
def test_a_bad_spec_is_refused_naming_the_field(
    tmp_path: Path, data: dict[str, object], field: str
) -> None:
    with pytest.raises(SpecError) as caught:
        plan_of(tmp_path, data)
    assert any(
        path == field or path.startswith(field + ".") for path, _, _ in caught.value.problems
    ), caught.value


@pytest.mark.parametrize(("data", "field"), BAD[:14])
def test_the_command_exits_2_names_the_field_and_writes_nothing(
    tmp_path: Path, data: dict[str, object], field: str
) -> None:
    spec = write(tmp_path, data)
    out = tmp_path / "results" / "sweep"
    result = CliRunner().invoke(app, ["sweep", str(spec), "--out", str(out)])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert field in flat(result.stderr).replace(" ", "") or field in flat(result.stderr)
    assert not (tmp_path / "results").exists()


def test_every_problem_is_listed_at_once(tmp_path: Path) -> None:
    keys = {**TINY, "grid": {"mission.sped": [3.0], "controller.percepton_radius": [1.0]}}
    with pytest.raises(SpecError) as caught:
        plan_of(tmp_path, keys)
    assert [p for p, _, _ in caught.value.problems] == [
        "grid.mission.sped",
        "grid.controller.percepton_radius",
    ]
    assert "perception_radius" in str(caught.value)  # the fields known there
    values = {
        **TINY,
        "grid": {"mission.speed": [3.0, -1.0, "fast"]},
        "random": {"controller.period": {"choice": [0.1, 0.0]}},
    }
    with pytest.raises(SpecError) as caught:
        plan_of(tmp_path, values)
    assert [p for p, _, _ in caught.value.problems] == [
        "grid.mission.speed.1",
        "grid.mission.speed.2",
        "random.controller.period",
    ]


def test_options_and_missing_files_exit_2(tmp_path: Path) -> None:
    spec = write(tmp_path, TINY)
    runner = CliRunner()
    for args, option in [
        (["sweep", str(tmp_path / "none.yaml")], "SPEC"),
        (["sweep", str(spec), "--workers", "0"], "--workers"),
        (["sweep", str(spec), "--batch", "0"], "--batch"),
        (["sweep", str(spec), "--resume"], "--resume"),
        (
            ["sweep", str(spec), "--scheduler", "nonsense", "--out", str(tmp_path / "x")],
            "--scheduler",
        ),
        (
            ["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
            "--workers",
        ),
    ]:
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_BAD_INPUT, (args, result.output)
        assert option in result.stderr, (args, result.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml"]


def test_a_foreign_or_finished_folder_is_refused(tmp_path: Path) -> None:
    spec = write(tmp_path, TINY)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    runner = CliRunner()
    for extra in ([], ["--resume"]):
        result = runner.invoke(app, ["sweep", str(spec), "--out", str(out), *extra])
        assert result.exit_code == EXIT_BAD_INPUT
        assert "--out" in result.stderr
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_a_folder_held_by_a_live_command_is_refused_and_left_alone(tmp_path: Path) -> None:
    """Another sweep holds the folder (its flock'd lock file): a second one, new or
    --resume, exits 2 naming the folder and its holder, and touches nothing."""
    from waypoint_mpc.reports.run_folder import LOCK_FILE, folder_lock

    spec = write(tmp_path, TINY)
    out = tmp_path / "out"
    out.mkdir()
    runner = CliRunner()
    with folder_lock(out):
        for extra in ([], ["--resume"]):
            result = runner.invoke(app, ["sweep", str(spec), "--out", str(out), *extra])
            assert result.exit_code == EXIT_BAD_INPUT, result.output
            assert "in use by another waypoint-mpc run" in flat(result.stderr)
        assert [p.name for p in out.iterdir()] == [LOCK_FILE]
    assert list(out.iterdir()) == []  # the lock goes with its holder


# --- the expansion -------------------------------------------------------------------------------


def test_runs_are_the_grid_product_times_repeats_in_spec_order(tmp_path: Path) -> None:
    plan = plan_of(tmp_path, TINY)
    assert len(plan.runs) == 2 * 2 * 2
    expected = [(v, b, r) for v, b in itertools.product([3.0, 4.0], [0.0, 1.0]) for r in range(2)]
    got = [
        (r.params["mission.speed"], r.params["controller.perception_radius"], r.repeat)
        for r in plan.runs
    ]
    assert got == expected
    assert [r.index for r in plan.runs] == list(range(8))
    assert plan.parameters == (
        "mission.speed",
        "controller.perception_radius",
        "mission.detection_radius",
    )
    run = plan.runs[0]
    assert run.overrides[0] == f"name={run.run}"
    assert "plant=point-mass" in run.overrides
    assert "mission.speed=3.0" in run.overrides
    assert len({r.run for r in plan.runs}) == 8


def test_ids_seeds_and_draws_depend_on_the_spec_only(tmp_path: Path) -> None:
    first = plan_of(tmp_path, TINY)
    again = plan_of(tmp_path, TINY)
    assert first.runs == again.runs
    # Paired (default): repeat r of every grid point has the same seed and draws.
    by_repeat = {r.repeat: set() for r in first.runs}
    for r in first.runs:
        by_repeat[r.repeat].add((r.seed, r.params["mission.detection_radius"]))
    assert all(len(v) == 1 for v in by_repeat.values())
    assert by_repeat[0] != by_repeat[1]
    unpaired = plan_of(tmp_path, {**TINY, "paired": False})
    assert len({r.seed for r in unpaired.runs}) == 8
    reseeded = plan_of(tmp_path, {**TINY, "seed": 7})
    assert {r.seed for r in reseeded.runs}.isdisjoint({r.seed for r in first.runs})
    # One stream per random key: adding a key leaves the others' draws alone.
    more = plan_of(
        tmp_path,
        {
            **TINY,
            "random": {**TINY["random"], "disturbance.force": {"choice": [[0, 0, 0], [0.1, 0, 0]]}},
        },  # type: ignore[dict-item]
    )
    assert [r.params["mission.detection_radius"] for r in more.runs] == [
        r.params["mission.detection_radius"] for r in first.runs
    ]
    assert all(0.8 <= r.params["mission.detection_radius"] <= 1.2 for r in first.runs)


def test_a_changed_base_changes_every_fingerprint(tmp_path: Path) -> None:
    base = tmp_path / "base.yaml"
    base.write_text(CliRunner().invoke(app, ["scenarios", "--show", "thesis-a2"]).stdout)
    first = plan_of(tmp_path, {**TINY, "base": "base.yaml"})  # relative to the spec
    base.write_text(base.read_text().replace("name: thesis-a2", "name: changed"))
    second = plan_of(tmp_path, {**TINY, "base": "base.yaml"})
    assert not {r.fingerprint for r in first.runs} & {r.fingerprint for r in second.runs}
    assert first.spec.base == str(base.resolve())


def test_an_edited_obstacles_file_changes_every_fingerprint(tmp_path: Path) -> None:
    """The base keeps its obstacles in a file: the same path with other obstacles in it
    must not be taken for the runs already flown (resume compares fingerprints)."""
    from waypoint_mpc.scenarios.obstacle_files import save_obstacles_npz
    from waypoint_mpc.world.obstacle_set import ObstacleSet

    text = CliRunner().invoke(app, ["scenarios", "--show", "thesis-a2"]).stdout
    (tmp_path / "base.yaml").write_text(text + "obstacles_file: far.npz\n")
    far = tmp_path / "far.npz"
    save_obstacles_npz(far, ObstacleSet.from_boxes([[40.0, 40, 0]], [[41.0, 41, 1]]))
    first = plan_of(tmp_path, {**TINY, "base": "base.yaml"})
    again = plan_of(tmp_path, {**TINY, "base": "base.yaml"})
    assert [r.fingerprint for r in first.runs] == [r.fingerprint for r in again.runs]
    save_obstacles_npz(far, ObstacleSet.from_boxes([[40.0, 40, 0]], [[42.0, 41, 1]]))
    second = plan_of(tmp_path, {**TINY, "base": "base.yaml"})
    assert not {r.fingerprint for r in first.runs} & {r.fingerprint for r in second.runs}


def test_parts_inherit_and_merge_the_top_level(tmp_path: Path) -> None:
    plan = plan_of(
        tmp_path,
        {
            "set": ["plant=point-mass"],
            "grid": {"mission.speed": [3.0, 4.0]},
            "repeats": 2,
            "parts": [
                {"name": "a1", "base": "thesis-a1"},
                {
                    "name": "a2",
                    "base": "thesis-a2",
                    "repeats": 1,
                    "grid": {"controller.perception_radius": [0.0, 1.0]},
                },
            ],
        },
    )
    a1 = [r for r in plan.runs if r.part == "a1"]
    a2 = [r for r in plan.runs if r.part == "a2"]
    assert len(a1) == 2 * 2 and len(a2) == 2 * 2
    assert "controller.perception_radius" not in a1[0].params
    assert all("plant=point-mass" in r.overrides for r in plan.runs)


def test_world_runs_get_their_own_world_seed_and_world_keys(tmp_path: Path) -> None:
    plan = plan_of(
        tmp_path,
        {
            "set": ["plant=point-mass", "simulation.max_time=2"],
            "worlds": {"n_obstacles": [1, 3], "size": [30, 30, 15], "leg_class": "any"},
            "grid": {"worlds.n_obstacles": [[1, 1], [3, 3]]},
            "repeats": 3,
        },
    )
    assert len(plan.runs) == 6
    assert [r.worlds["n_obstacles"] for r in plan.runs if r.worlds] == [(1, 1)] * 3 + [(3, 3)] * 3
    assert len({r.seed for r in plan.runs}) == 3  # paired: the same 3 worlds per point
    assert plan.kinds["worlds.n_obstacles"] == "json"


def test_yaml_values_read_back_exactly() -> None:
    for value in [
        1e-05,
        -2.5e-300,
        1e20,
        0.1 + 0.2,
        3,
        True,
        None,
        "true",
        "1.0",
        "a: b",
        "point-mass",
        [1.5e-7, [0, 1]],
        {"min": [0, 0, 0], "max": [1, 1e-9, 2]},
    ]:
        assert yaml.safe_load(yaml_value(value)) == value, value


def test_batches_cover_every_run_once_in_order(tmp_path: Path) -> None:
    plan = plan_of(tmp_path, TINY)
    size = batch_size(len(plan.runs), 2)
    batches = make_batches(plan.runs, plan.starts, 3)
    assert [r for b in batches for r in b.runs] == list(plan.runs)
    assert len({b.label for b in batches}) == len(batches)
    assert size == 1
    assert batch_size(200, 2) == 7
    assert batch_size(10**6, 2) == 50


def test_summary_flattening(outcome) -> None:  # type: ignore[no-untyped-def]
    flat_ = flatten_summary(outcome.summary.to_dict())
    assert flat_["axes.x.saturated_time_s"] >= 0.0
    assert isinstance(flat_["waypoint_times_s"], str)
    assert json.loads(flat_["failures"]) == []
    assert all(not isinstance(v, list | dict) for v in flat_.values())


def test_the_study_is_a_shipped_spec_of_its_26_runs() -> None:
    plan = study_plan()
    assert [r.run for r in plan.runs] == [r.name for r in study_runs()]
    assert [p.name for p in plan.parts] == ["A1", "A2", "B"]
    checked = load_plan("study")  # the full checks pass on the shipped spec
    assert [r.run for r in checked.runs] == [r.run for r in plan.runs]
