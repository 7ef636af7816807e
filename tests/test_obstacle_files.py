"""Obstacles files (``obstacles_file:``): NPZ and YAML give the same obstacles as the same
entries inline and fly the same run; paths resolve against the scenario's folder; every
bad file is refused naming the file and its first bad entry, with nothing half-loaded."""

from __future__ import annotations

import os
import pickle
import struct
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.scenarios import obstacle_files
from waypoint_mpc.scenarios.loading import load_raw, load_scenario, scenario_from_dict
from waypoint_mpc.scenarios.obstacle_files import (
    MAX_NPZ_BYTES,
    ObstacleFileError,
    load_obstacles_file,
    save_obstacles_npz,
)
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.safe_yaml import MAX_FILE_BYTES
from waypoint_mpc.scenarios.schema import Scenario, scenario_json_schema
from waypoint_mpc.world.obstacle_set import ObstacleSet

ARRAYS = (
    "normals",
    "offsets",
    "face_starts",
    "vertices",
    "vertex_starts",
    "is_box",
    "lower",
    "upper",
    "centres",
)

BOXES_MIN = [[1.5, 1.0, 0.0], [6.0, -3.0, 0.0], [-4.0, 6.0, 0.0]]
BOXES_MAX = [[2.5, 2.0, 3.0], [7.0, -2.0, 5.0], [-3.0, 7.5, 2.0]]
WEDGE = [[8.0, 6.0, 0.0], [9.0, 6.0, 0.0], [8.0, 7.0, 0.0], [8.0, 6.0, 1.0]]
CUBE_HULL = [[x, y, z] for x in (-4.0, -3.0) for y in (-4.0, -3.0) for z in (0.0, 1.0)]
SLAB_THETA = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 0]]
SLAB_OFFSETS = [9.0, -8.0, 1.0, 0.0, 2.0, 0.0, 9.5]
UNIT_BOX = {"box": {"min": [0, 0, 0], "max": [1, 1, 1]}}


def inline_entries() -> list[dict[str, Any]]:
    """Three boxes, two hulls and an H-form, named, as ``obstacles:`` items (the NPZ order)."""
    out: list[dict[str, Any]] = [
        {"name": f"b{k}", "box": {"min": lo, "max": hi}}
        for k, (lo, hi) in enumerate(zip(BOXES_MIN, BOXES_MAX, strict=True))
    ]
    out += [{"name": "wedge", "vertices": WEDGE}, {"name": "cube", "vertices": CUBE_HULL}]
    out.append({"name": "slab", "halfspaces": {"Theta": SLAB_THETA, "theta": SLAB_OFFSETS}})
    return out


def npz_arrays() -> dict[str, Any]:
    """The same obstacles as :func:`inline_entries`, as NPZ arrays."""
    return {
        "box_min": np.array(BOXES_MIN),
        "box_max": np.array(BOXES_MAX),
        "box_names": np.array(["b0", "b1", "b2"]),
        "hull_points": np.array(WEDGE + CUBE_HULL),
        "hull_starts": np.array([0, 4, 12]),
        "hull_names": np.array(["wedge", "cube"]),
        "halfspace_normals": np.array(SLAB_THETA, dtype=float),
        "halfspace_offsets": np.array(SLAB_OFFSETS),
        "halfspace_starts": np.array([0, 7]),
        "halfspace_names": np.array(["slab"]),
    }


def scenario_text(obstacles_file: str | None = None, inline: bool = True) -> str:
    """The short scenario, its post inline (or not), with ``obstacles_file``."""
    text = SHORT
    if not inline:
        text = text.replace(
            "obstacles:\n  - name: post\n    box: {min: [1.5, 1.0, 0], max: [2.5, 2.0, 3]}\n", ""
        )
    if obstacles_file is not None:
        text += f"obstacles_file: {obstacles_file}\n"
    return text


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def write_npz(path: Path, compressed: bool = True, **arrays: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    (np.savez_compressed if compressed else np.savez)(path, **arrays)
    return path


def assert_same_set(a: ObstacleSet, b: ObstacleSet) -> None:
    assert len(a) == len(b)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def refusal(scenario: Path) -> tuple[str, object, str]:
    """The one problem with which loading ``scenario`` is refused (for flight and for
    ``check`` alike)."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(scenario))
    with pytest.raises(ScenarioError) as again:
        load_scenario(str(scenario), build=False)
    assert again.value.problems == info.value.problems
    assert len(info.value.problems) == 1
    return info.value.problems[0]


@pytest.fixture(autouse=True)
def in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)


# --- the same obstacles, inline or from a file -----------------------------------------


def test_an_npz_file_builds_the_set_of_the_same_obstacles_inline(tmp_path: Path) -> None:
    inline = scenario_from_dict({**yaml.safe_load(SHORT), "obstacles": inline_entries()})
    write_npz(tmp_path / "world.npz", **npz_arrays())
    from_file = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("world.npz", False))))
    assert_same_set(from_file.build_obstacles(), inline.build_obstacles())
    assert from_file.build_obstacles().names == ("b0", "b1", "b2", "wedge", "cube", "slab")
    # The cube given by its corners is a box too (its distance is then in closed form).
    assert from_file.build_obstacles().is_box.tolist() == [True] * 3 + [False, True, False]


def test_a_yaml_file_builds_the_set_of_the_same_obstacles_inline(tmp_path: Path) -> None:
    inline = scenario_from_dict({**yaml.safe_load(SHORT), "obstacles": inline_entries()})
    write(tmp_path / "world.yaml", yaml.safe_dump(inline_entries()))
    from_file = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("world.yaml", False))))
    assert_same_set(from_file.build_obstacles(), inline.build_obstacles())
    assert from_file.build_obstacles().names == inline.build_obstacles().names


def test_unnamed_obstacles_of_a_file_are_named_after_their_place(tmp_path: Path) -> None:
    arrays = {k: v for k, v in npz_arrays().items() if not k.endswith("_names")}
    write_npz(tmp_path / "world.npz", **arrays)
    scenario = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("world.npz"))))
    assert scenario.build_obstacles().names == (
        "post",
        "obstacles_file.box.0",
        "obstacles_file.box.1",
        "obstacles_file.box.2",
        "obstacles_file.hull.0",
        "obstacles_file.hull.1",
        "obstacles_file.halfspaces.0",
    )
    entries = [{k: v for k, v in e.items() if k != "name"} for e in inline_entries()[:2]]
    write(tmp_path / "few.yaml", yaml.safe_dump(entries))
    few = load_scenario(str(write(tmp_path / "t.yaml", scenario_text("few.yaml"))))
    assert few.build_obstacles().names == ("post", "obstacles_file.0", "obstacles_file.1")


def test_inline_obstacles_come_first_and_every_one_is_counted(tmp_path: Path) -> None:
    write_npz(tmp_path / "world.npz", **npz_arrays())
    scenario = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("world.npz"))))
    obstacles = scenario.build_obstacles()
    assert scenario.n_obstacles == len(obstacles) == 7
    assert len(scenario.obstacles) == 1 and obstacles.names[0] == "post"
    np.testing.assert_array_equal(obstacles.lower[0], [1.5, 1.0, 0.0])
    np.testing.assert_array_equal(obstacles.lower[1:4], BOXES_MIN)


def test_an_obstacles_file_flies_the_same_run_as_the_obstacles_inline(tmp_path: Path) -> None:
    from waypoint_mpc.evaluation.runs import run_scenario

    inline = load_scenario(str(write(tmp_path / "inline.yaml", SHORT)))
    write_npz(
        tmp_path / "post.npz",
        box_min=np.array([[1.5, 1.0, 0.0]]),
        box_max=np.array([[2.5, 2.0, 3.0]]),
        box_names=np.array(["post"]),
    )
    from_file = load_scenario(str(write(tmp_path / "file.yaml", scenario_text("post.npz", False))))
    a, b = run_scenario(inline).result, run_scenario(from_file).result
    assert a.n_steps == b.n_steps > 10
    for column, values in a.table().items():
        if column.endswith("_us"):  # wall-clock timings, not part of the run
            continue
        assert np.array_equal(np.asarray(values), np.asarray(b.table()[column])), column
    assert np.array_equal(a.path_positions, b.path_positions)


def test_save_obstacles_npz_writes_a_file_that_reads_back(tmp_path: Path) -> None:
    # Boxes, a wedge, then a box given by its corners and a box: the order is kept.
    entries = [*inline_entries()[:5], inline_entries()[0]]
    original = scenario_from_dict({**yaml.safe_load(SHORT), "obstacles": entries}).build_obstacles()
    save_obstacles_npz(tmp_path / "out.npz", original)
    again = load_obstacles_file(tmp_path / "out.npz")
    assert again.names == original.names
    assert again.is_box.tolist() == original.is_box.tolist() == [True] * 3 + [False, True, True]
    for name in ("lower", "upper", "vertices", "vertex_starts", "face_starts"):
        np.testing.assert_array_equal(getattr(again, name), getattr(original, name), name)
    # The same faces, the last box's (written as a hull) in the hull's order.
    faces = int(original.face_starts[5])
    np.testing.assert_allclose(again.normals[:faces], original.normals[:faces], atol=1e-12)
    np.testing.assert_allclose(again.offsets[:faces], original.offsets[:faces], atol=1e-12)
    for polytope in (again[5], original[5]):
        assert polytope.box_bounds is not None
        np.testing.assert_array_equal(polytope.box_bounds, (BOXES_MIN[0], BOXES_MAX[0]))


def test_100000_boxes_from_npz_build_into_one_obstacle_set(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    lower = rng.uniform(-5e4, 5e4, size=(100_000, 3))
    upper = lower + rng.uniform(1.0, 30.0, size=(100_000, 3))
    path = write_npz(tmp_path / "city.npz", compressed=False, box_min=lower, box_max=upper)
    obstacles = load_obstacles_file(path)
    assert len(obstacles) == 100_000 and obstacles.is_box.all()
    np.testing.assert_array_equal(obstacles.lower, lower)
    assert obstacles.normals.shape == (600_000, 3)
    assert obstacles[99_999].name == "obstacles_file.box.99999"


# --- paths -----------------------------------------------------------------------------


def test_a_relative_path_is_relative_to_the_scenario_folder_and_kept_absolute(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "worlds" / "city"
    write_npz(folder / "data" / "world.npz", **npz_arrays())
    scenario_path = write(folder / "s.yaml", scenario_text("data/world.npz"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    relative = os.path.relpath(scenario_path, elsewhere)
    data, _ = load_raw(relative)
    assert data["obstacles_file"] == str(folder / "data" / "world.npz")
    scenario = load_scenario(relative)
    assert scenario.obstacles_file == str(folder / "data" / "world.npz")
    assert scenario.n_obstacles == 7
    # What a run folder keeps (to_yaml) names the file absolutely: it loads from anywhere.
    written = yaml.safe_load(scenario.to_yaml())
    assert written["obstacles_file"] == str(folder / "data" / "world.npz")
    assert len(scenario.to_yaml()) < 2000  # the path, not the obstacles
    copy = write(tmp_path / "runs" / "city" / "scenario.yaml", scenario.to_yaml())
    again = load_scenario(str(copy))
    assert again == scenario
    assert_same_set(again.build_obstacles(), scenario.build_obstacles())


def test_a_set_override_path_is_relative_to_the_working_folder(tmp_path: Path) -> None:
    write_npz(tmp_path / "here.npz", **npz_arrays())
    scenario_path = write(tmp_path / "sub" / "s.yaml", SHORT)
    scenario = load_scenario(str(scenario_path), ["obstacles_file=here.npz"])
    assert scenario.obstacles_file == str(tmp_path / "here.npz")
    assert scenario.n_obstacles == 1 + 6


@pytest.mark.parametrize("value", ["world.csv", "world", "world.npz.txt"])
def test_an_obstacles_file_of_another_kind_is_refused(tmp_path: Path, value: str) -> None:
    path, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text(value)))
    assert path == "obstacles_file" and "NPZ (.npz) or YAML (.yaml, .yml)" in reason


def test_the_schema_states_the_obstacles_file() -> None:
    field = scenario_json_schema()["properties"]["obstacles_file"]
    assert "NPZ or YAML" in field["description"] and "relative" in field["description"]
    (text,) = [option for option in field["anyOf"] if option.get("type") == "string"]
    assert "pattern" in text and text["maxLength"] == 4096


# --- built once ------------------------------------------------------------------------


def test_obstacles_are_built_once_and_copies_with_other_obstacles_build_again(
    tmp_path: Path,
) -> None:
    write_npz(tmp_path / "world.npz", **npz_arrays())
    scenario = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("world.npz"))))
    first = scenario.build_obstacles()
    assert scenario.build_obstacles() is first
    assert scenario.file_obstacles() is scenario.file_obstacles()
    faster = scenario.model_copy(update={"mission": scenario.mission.model_copy()})
    assert faster.build_obstacles() is first  # same obstacles, same file: kept
    fewer = scenario.model_copy(update={"obstacles": []})
    assert len(fewer.build_obstacles()) == 6 and fewer.n_obstacles == 6
    assert scenario.build_obstacles() is first  # the copy did not disturb the original
    without = scenario.model_copy(update={"obstacles_file": None})
    assert len(without.build_obstacles()) == 1 and without.n_obstacles == 1
    # What is built is no part of the scenario's value, nor of its pickle.
    assert load_scenario(str(tmp_path / "s.yaml")) == scenario
    thawed = pickle.loads(pickle.dumps(scenario))
    assert thawed == scenario
    assert thawed._built.obstacles is None
    assert_same_set(thawed.build_obstacles(), first)


# --- refusals: NPZ ---------------------------------------------------------------------


def npz_refusal(tmp_path: Path, **arrays: Any) -> str:
    """The reason an NPZ file of ``arrays`` is refused for."""
    path = write_npz(tmp_path / "world.npz", **arrays)
    field, value, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert (field, value) == ("obstacles_file", str(path))
    return reason


def good(**changes: Any) -> dict[str, Any]:
    """:func:`npz_arrays` with ``changes`` (a value None drops the array)."""
    out = {**npz_arrays(), **changes}
    return {k: v for k, v in out.items() if v is not None}


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"boxes": np.zeros((1, 3))}, "unknown arrays ['boxes.npy']"),
        ({"box_max": None}, "box_min: given without ['box_max']"),
        ({"box_min": None, "box_max": None}, "box_names: names without"),
        ({"box_min": np.zeros((3, 2))}, "box_min: shape (3, 2), expected (n, 3)"),
        ({"box_max": np.zeros((2, 3)) + 9}, "box_max: shape (2, 3) differs from box_min's"),
        ({"box_min": np.array(BOXES_MIN, dtype=complex)}, "box_min: dtype complex128 is not"),
        ({"box_min": np.array(BOXES_MIN) > 0}, "box_min: dtype bool is not numbers"),
        ({"box_names": np.array(["a", "b"])}, "box_names: 2 names for 3 boxes: one per box"),
        ({"box_names": np.array(["a", "b" * 101, "c"])}, "box_names: entry 1"),
        ({"box_names": np.array([b"a", b"b", b"c"])}, "box_names: dtype |S1 is not strings"),
        ({"hull_starts": np.array([0.0, 4.0, 12.0])}, "hull_starts: dtype float64 is not integ"),
        ({"hull_starts": np.array([1, 4, 12])}, "hull_starts: entry 0 = 1; the first start"),
        ({"hull_starts": np.array([0, 4, 11])}, "hull_starts: the last entry is 11; it must"),
        (
            {"hull_starts": np.array([0, 13, 12])},
            "hull_starts: entry 2 = 12 is less than entry 1 = 13",
        ),
        ({"hull_starts": np.array([0, 8, 4, 12])}, "hull_names: 2 names for 3 hulls"),
        (
            {"hull_starts": np.array([0, 8, 4, 12]), "hull_names": None},
            "hull_starts: entry 2 = 4 is less than entry 1 = 8; starts never decrease",
        ),
        ({"hull_starts": np.zeros(0, dtype=int)}, "hull_starts: shape (0,), expected"),
        ({"halfspace_offsets": np.zeros(6)}, "halfspace_offsets: 6 offsets for 7 rows"),
    ],
)
def test_an_npz_file_with_wrong_arrays_is_refused_naming_the_array(
    tmp_path: Path, changes: dict[str, Any], expected: str
) -> None:
    assert expected in npz_refusal(tmp_path, **good(**changes))


def test_an_npz_file_of_python_objects_is_refused_unread(tmp_path: Path) -> None:
    names = np.array(["a", 2, None], dtype=object)
    reason = npz_refusal(tmp_path, **good(box_names=names))
    assert "box_names: holds Python objects" in reason and "dtype=str" in reason


def test_an_npz_file_without_obstacles_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "empty.npz"
    with zipfile.ZipFile(path, "w"):
        pass
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("empty.npz")))
    assert "holds no obstacle arrays" in reason


def test_empty_arrays_are_a_world_without_obstacles(tmp_path: Path) -> None:
    write_npz(tmp_path / "none.npz", box_min=np.zeros((0, 3)), box_max=np.zeros((0, 3)))
    scenario = load_scenario(str(write(tmp_path / "s.yaml", scenario_text("none.npz"))))
    assert scenario.n_obstacles == 1


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        (
            {"box_max": np.array([[2.5, 2.0, 3.0], [7.0, -2.0, np.nan], [-3.0, 7.5, 2.0]])},
            "box 1: min = [6.0, -3.0, 0.0], max = [7.0, -2.0, nan]: coordinates [m] must be "
            "finite numbers",
        ),
        (
            {"box_min": np.array([[1.5, 1.0, 0.0], [6.0, -3.0, 0.0], [-4.0, -2e6, 0.0]])},
            "box 2: min = [-4.0, -2000000.0, 0.0], max = [-3.0, 7.5, 2.0]: coordinates [m] "
            "must lie in [-1e+06, 1e+06]",
        ),
        (
            {"box_max": np.array([[2.5, 2.0, 3.0], [7.0, -2.0, 5.0], [-3.0, 7.5, 0.0]])},
            "box 2: max = [-3.0, 7.5, 0.0]: must exceed min [-4.0, 6.0, 0.0] on every axis "
            "(not on z): a box needs an interior",
        ),
        (
            {"hull_points": np.array(WEDGE + CUBE_HULL[:7] + [[np.inf, 0, 0]])},
            "hull 1: point 7 (hull_points row 11) = [inf, 0.0, 0.0]: coordinates [m] must be "
            "finite numbers",
        ),
        (
            {"hull_points": np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], *CUBE_HULL])},
            "hull 0: vertices = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, "
            "0.0]]: points are coplanar",
        ),
        (
            {"hull_starts": np.array([0, 2, 12])},
            "hull 0: vertices = (2, 3): need at least 4 points",
        ),
        (
            {"halfspace_offsets": np.array([*SLAB_OFFSETS[:5], np.nan, 9.5])},
            "halfspace set 0: face 5 (halfspace_offsets row 5) = [nan]: must be finite",
        ),
        (
            {"halfspace_normals": np.array([*SLAB_THETA[:6], [2000000.0, 0, 0]], dtype=float)},
            "halfspace set 0: face 6 (halfspace_normals row 6) = [2000000.0, 0.0, 0.0]: must "
            "lie in [-1e+06, 1e+06]",
        ),
        (
            {
                "halfspace_normals": np.array(SLAB_THETA[:5], dtype=float),
                "halfspace_offsets": np.array(SLAB_OFFSETS[:5]),
                "halfspace_starts": np.array([0, 5]),
            },
            "halfspace set 0: offsets = [9.0, -8.0, 1.0, 0.0, 2.0]: the polytope is unbounded "
            "(towards -z): add faces",
        ),
        (
            {"halfspace_normals": np.array([*SLAB_THETA[:6], [0, 0, 0]], dtype=float)},
            "halfspace set 0: Theta[6] = [0.0, 0.0, 0.0]: face normal is zero",
        ),
    ],
)
def test_an_npz_file_with_a_bad_obstacle_is_refused_naming_the_first(
    tmp_path: Path, changes: dict[str, Any], expected: str
) -> None:
    assert npz_refusal(tmp_path, **good(**changes)).startswith(expected)


def test_the_first_bad_box_is_named_among_many(tmp_path: Path) -> None:
    lower = np.tile([0.0, 0.0, 0.0], (1000, 1)) + np.arange(1000)[:, None] * [10, 0, 0]
    upper = lower + 1.0
    upper[17, 2] = lower[17, 2]  # thin
    upper[400, 0] = lower[400, 0] - 1.0  # inverted, later
    reason = npz_refusal(tmp_path, box_min=lower, box_max=upper)
    assert reason.startswith("box 17: max = [171.0, 1.0, 0.0]: must exceed min")


def test_a_file_that_is_not_a_zip_is_refused(tmp_path: Path) -> None:
    (tmp_path / "world.npz").write_bytes(b"PK\x03\x04 this is not really a zip" * 10)
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason.startswith("is not an NPZ file (a zip archive of .npy arrays")


def test_a_member_that_is_not_npy_is_refused(tmp_path: Path) -> None:
    with zipfile.ZipFile(tmp_path / "world.npz", "w") as archive:
        archive.writestr("box_min.npy", b"not an array at all")
        archive.writestr("box_max.npy", b"nor this")
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason.startswith("box_min: not a .npy array")


def test_a_member_given_twice_is_refused(tmp_path: Path) -> None:
    path = write_npz(tmp_path / "world.npz", **good())
    with zipfile.ZipFile(path, "a") as archive, pytest.warns(UserWarning, match="Duplicate"):
        archive.writestr("box_min.npy", b"")
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason == "box_min: the archive holds it twice"


def test_a_zip_bomb_is_refused_by_its_declared_sizes_before_decompressing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A real small archive whose directory then declares a 3 GB box_min (zip64 aside, the
    # 32-bit size field): refused from the directory alone.
    path = tmp_path / "world.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for key, value in good().items():
            with archive.open(f"{key}.npy", "w") as handle:
                np.lib.format.write_array(handle, value)
    raw = bytearray(path.read_bytes())
    entry = raw.find(b"PK\x01\x02")  # each member's entry in the central directory
    while entry >= 0:
        name_length = struct.unpack("<H", raw[entry + 28 : entry + 30])[0]
        if raw[entry + 46 : entry + 46 + name_length] == b"box_min.npy":
            raw[entry + 24 : entry + 28] = struct.pack("<I", 3_000_000_000)
        entry = raw.find(b"PK\x01\x02", entry + 4)
    path.write_bytes(bytes(raw))

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("an array was read")

    monkeypatch.setattr(np.lib.format, "read_array", never)
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert "declare" in reason and "bytes uncompressed" in reason and "(1 GiB)" in reason


def test_a_huge_zip_directory_is_refused_before_it_is_listed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(obstacle_files, "MAX_ZIP_DIRECTORY_BYTES", 100)
    write_npz(tmp_path / "world.npz", **good())
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason.startswith("its zip directory takes") and "at most 100" in reason


def test_an_npz_file_over_its_size_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "world.npz"
    with path.open("wb") as handle:
        handle.truncate(MAX_NPZ_BYTES + 1)  # sparse: no disk used
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason == (
        f"is {MAX_NPZ_BYTES + 1} bytes; an NPZ obstacles file may hold at most "
        f"{MAX_NPZ_BYTES} bytes (256 MiB)"
    )


def test_too_many_obstacles_are_refused_from_the_headers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(obstacle_files, "MAX_OBSTACLES", 5)
    assert npz_refusal(tmp_path, **good()) == (
        "holds 6 obstacles; an obstacles file may hold at most 5"
    )
    monkeypatch.setattr(obstacle_files, "MAX_GENERAL_OBSTACLES", 2)
    monkeypatch.setattr(obstacle_files, "MAX_OBSTACLES", 50)
    assert npz_refusal(tmp_path, **good()).startswith("holds 3 hulls and H-forms; an obstacles")


# --- refusals: YAML and the file itself ------------------------------------------------


def yaml_refusal(tmp_path: Path, text: str | bytes) -> str:
    path = tmp_path / "world.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    field, value, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.yaml")))
    assert (field, value) == ("obstacles_file", str(path))
    return reason


@pytest.mark.parametrize(
    ("entries", "expected"),
    [
        (
            [UNIT_BOX, {"box": {"min": [0, 0], "max": [1, 1, 1]}}],
            "entry 1: box.min.2 = [0, 0]: Field required",
        ),
        (
            [UNIT_BOX, {"boxx": {}}],
            "entry 1: boxx = {}: Extra inputs are not permitted",
        ),
        ([{"box": {"min": [0, 0, 0]}}], "entry 0: box.max = (not given): Field required"),
        (["a box"], "entry 0 = 'a box': Input should be a valid dictionary or instance of"),
        (
            [UNIT_BOX] * 3 + [{"name": "thin", "box": {"min": [0, 0, 0], "max": [1, 1, 0]}}],
            "entry 3: box.max = [1.0, 1.0, 0.0]: must exceed min [0.0, 0.0, 0.0] on every axis "
            "(not on z): a box needs an interior",
        ),
        (
            [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}],
            "entry 0: vertices = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, "
            "0.0]]: points are coplanar or degenerate: the hull has no interior",
        ),
        (
            [{"box": {"min": [0, 0, 0], "max": [1, 1, float("nan")]}}],
            "entry 0: box.max.2 = nan: Input should be a finite number",
        ),
    ],
)
def test_a_yaml_file_with_a_bad_entry_is_refused_naming_the_first(
    tmp_path: Path, entries: list[Any], expected: str
) -> None:
    assert yaml_refusal(tmp_path, yaml.safe_dump(entries)).startswith(expected)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("obstacles: []\n", "holds a dict at its top level; a YAML obstacles file is a list"),
        ("- box: {min: [0, 0, 0]\n", "not valid YAML: "),
        ("- &a [*a]\n", "alias *a refers to itself"),
        (b"- name: caf\xe9\n", "is not UTF-8 text: byte 0xe9 at offset 11 (line 1)"),
    ],
)
def test_a_yaml_file_that_cannot_be_read_is_refused(
    tmp_path: Path, text: str | bytes, expected: str
) -> None:
    assert expected in yaml_refusal(tmp_path, text)


def test_a_yaml_file_over_the_size_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "world.yaml"
    with path.open("wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.yaml")))
    assert "a YAML obstacles file may hold at most 16777216 bytes (16 MiB)" in reason


def test_a_yaml_file_with_too_many_entries_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(obstacle_files, "MAX_OBSTACLES", 2)
    entries = [{"box": {"min": [0, 0, 0], "max": [1, 1, 1]}}] * 3
    reason = yaml_refusal(tmp_path, yaml.safe_dump(entries))
    assert reason == "holds 3 obstacles; an obstacles file may hold at most 2"


@pytest.mark.parametrize("name", ["world.npz", "world.yaml"])
def test_a_missing_file_a_directory_or_a_pipe_is_refused(tmp_path: Path, name: str) -> None:
    scenario = write(tmp_path / "s.yaml", scenario_text(name))
    assert refusal(scenario) == ("obstacles_file", str(tmp_path / name), "file not found")
    (tmp_path / name).mkdir()
    _, _, reason = refusal(scenario)
    assert reason.startswith("is a directory, not a") and "obstacles file" in reason
    (tmp_path / name).rmdir()
    os.mkfifo(tmp_path / name)  # reading it would block
    _, _, reason = refusal(scenario)
    assert reason == "is not a regular file (a pipe, socket or device)"


def test_run_and_check_refuse_a_bad_file_with_exit_2_and_write_nothing(tmp_path: Path) -> None:
    path = write_npz(tmp_path / "world.npz", **good(box_min=np.zeros((3, 2))))
    scenario = write(tmp_path / "s.yaml", scenario_text("world.npz"))
    runner = CliRunner()
    for args in (["run", str(scenario), "--out", str(tmp_path / "out")], ["check", str(scenario)]):
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        message = " ".join(result.stderr.split())
        assert message.startswith("error:") and "Traceback" not in result.output
        assert "box_min: shape (3, 2), expected (n, 3)" in message
        assert str(path) in "".join(message.split())  # rich may break a long path anywhere
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_nothing_is_half_loaded_and_a_mended_file_then_loads(tmp_path: Path) -> None:
    arrays = good(hull_starts=np.array([0, 2, 12]))  # the boxes are fine, hull 0 is not
    path = write_npz(tmp_path / "world.npz", **arrays)
    data = {**yaml.safe_load(SHORT), "obstacles_file": str(path)}
    scenario = Scenario.model_validate(data)  # validation alone does not read the file
    for _ in range(2):
        with pytest.raises(ObstacleFileError, match="hull 0: vertices"):
            scenario.build_obstacles()
        assert scenario._built.obstacles is None and scenario._built.file_obstacles is None
    write_npz(path, **good())
    assert scenario.n_obstacles == 7
    assert len(scenario.build_obstacles()) == 7


def test_a_file_is_read_once_until_it_changes(tmp_path: Path) -> None:
    path = write_npz(tmp_path / "world.npz", **npz_arrays())
    first = load_obstacles_file(path)
    assert load_obstacles_file(path) is first  # a sweep's runs share one read
    write_npz(path, **good(box_names=None))  # another file: other size, other time
    again = load_obstacles_file(path)
    assert again is not first and again.names[0] == "obstacles_file.box.0"


def test_a_damaged_member_is_refused_naming_it(tmp_path: Path) -> None:
    path = write_npz(tmp_path / "world.npz", compressed=False, **good())
    raw = bytearray(path.read_bytes())
    at = raw.find(np.array(BOXES_MAX).tobytes())  # box_max's data, stored as it is
    raw[at] ^= 0xFF
    path.write_bytes(bytes(raw))
    _, _, reason = refusal(write(tmp_path / "s.yaml", scenario_text("world.npz")))
    assert reason == "box_max: cannot be read: Bad CRC-32 for file 'box_max.npy'"


def test_face_mode_budget_counts_only_obstacles_that_add_rows(tmp_path: Path) -> None:
    """With ``face`` avoidance a box's face folds into the environment rows: 5,000 boxes at
    N = 200 stay far under the QP-size budget, 250 turned buildings (200 x 256 rows) not."""
    from waypoint_mpc.world.city_worlds import city_world

    face = ["controller.avoidance=face", "controller.horizon=200", "controller.control_horizon=5"]
    boxes = city_world(5000, 0, seed=2).obstacles
    save_obstacles_npz(tmp_path / "boxes.npz", boxes)
    write(tmp_path / "boxes.yaml", scenario_text("boxes.npz"))
    loaded = load_scenario(str(tmp_path / "boxes.yaml"), face, build=False)
    assert loaded.n_obstacles == len(boxes) + 1 > 4000
    turned = ObstacleSet.from_polytopes(list(city_world(0, 260, seed=2).obstacles)[:250])
    save_obstacles_npz(tmp_path / "turned.npz", turned)
    write(tmp_path / "turned.yaml", scenario_text("turned.npz"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(tmp_path / "turned.yaml"), face, build=False)
    (field, _, reason), *_ = info.value.problems
    assert field == "controller.horizon"
    assert "250 obstacles other than axis-aligned boxes" in reason
