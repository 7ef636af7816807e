"""Hostile input to the scenario loader (issue 9): undecodable and exploding files, finite
but absurd values, a QP too large, unsafe run names, directories and absurd geometry.

Each is refused by ``run`` and ``check`` with exit code 2, a message that names the field
(or the file) and the value, cut to a readable length, and nothing written."""

from __future__ import annotations

import os
import resource
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from conftest import SHORT_SCENARIO_YAML as SHORT
from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.errors import ECHO_LIMIT, ConfigError, short_repr
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.safe_yaml import FAST_YAML_CHARS, MAX_FILE_BYTES, safe_load
from waypoint_mpc.scenarios.schema import scenario_json_schema
from waypoint_mpc.world.polytope import Polytope

runner = CliRunner()


def invoke(*args: str) -> Result:
    return runner.invoke(app, list(args))


def flat(text: str) -> str:
    """Output with rich's line wrapping undone."""
    return " ".join(text.split())


def refused(tmp_path: Path, scenario: str, *sets: str, names: tuple[str, ...] = ()) -> str:
    """Run and check both refuse ``scenario`` with exit 2, naming every one of ``names``,
    with no traceback and nothing written; returns the message of ``run``."""
    out = tmp_path / "results" / "out"
    options = [arg for s in sets for arg in ("--set", s)]
    messages = []
    for args in (["run", scenario, "--out", str(out), *options], ["check", scenario, *options]):
        result = invoke(*args)
        assert result.exit_code == EXIT_BAD_INPUT, (args, result.output)
        assert result.exception is None or isinstance(result.exception, SystemExit)
        message = flat(result.stderr)
        assert message.startswith("error:"), message
        assert "Traceback" not in result.output
        for name in names:  # rich may break a long path anywhere, even inside a word
            assert "".join(name.split()) in "".join(message.split()), (name, message)
        messages.append(message)
    assert not (tmp_path / "results").exists()
    assert not (tmp_path / "runs").exists()
    return messages[0]


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


@pytest.fixture(autouse=True)
def in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # a default runs/NAME would land here, and be caught


# --- a. files that do not decode -------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "offset"),
    [
        (b"name: short\n\xff\xfe\x00\x01 binary", 12),
        ("name: caf\xe9\n".encode("latin-1"), 9),
    ],
    ids=["binary", "latin-1"],
)
def test_a_file_that_is_not_utf8_is_refused_with_its_byte_offset(
    tmp_path: Path, content: bytes, offset: int
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    message = refused(tmp_path, str(path), names=(str(path), "not UTF-8", f"offset {offset}"))
    assert "UnicodeDecodeError" not in message


def test_a_utf8_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + SHORT.encode())
    assert load_scenario(str(path)).name == "short"


# --- b. files that explode --------------------------------------------------------------


def laughs(levels: int = 9) -> str:
    lines = ['  a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    previous = "a"
    for name in "bcdefghijklmnop"[: levels - 1]:
        lines.append(f"  {name}: &{name} [" + ", ".join([f"*{previous}"] * 9) + "]")
        previous = name
    return SHORT + "unknown:\n" + "\n".join(lines) + "\n"


def test_billion_laughs_is_refused_fast_and_small(tmp_path: Path) -> None:
    path = tmp_path / "laughs.yaml"
    path.write_text(laughs())
    assert path.stat().st_size < 2000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    message = refused(tmp_path, str(path), names=(str(path), "too many YAML aliases"))
    assert time.perf_counter() - start < 5.0
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kb < 200_000  # peak RSS grew by less than 200 MB (the attack: ~2 GB)
    assert len(message) < 2000


def test_a_few_aliases_are_fine(tmp_path: Path) -> None:
    text = SHORT.replace(
        "environment: {min: [-5, -5, -5], max: [10, 10, 10]}",
        "environment: {min: &low [-5, -5, -5], max: [10, 10, 10]}",
    ).replace("box: {min: [1.5, 1.0, 0]", "box: {min: [1.5, 1.0, 0]")
    text += "vehicle: &v {mass: 1.0}\n"
    path = tmp_path / "anchors.yaml"
    path.write_text(text.replace("max_time: 20}", "max_time: 20, settle_time: 1}"))
    assert load_scenario(str(path)).vehicle.mass == 1.0


@pytest.mark.parametrize("fast", [False, True], ids=["pyyaml", "libyaml"])
@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (laughs(), "too many YAML aliases: a scenario may use 100 aliases expanding to 100000"),
        (SHORT + "unknown: &x [1, *x]\n", "alias *x refers to itself"),
        (SHORT + "unknown: " + "[" * 100 + "]" * 100 + "\n", "nested more than 64 levels deep"),
        ("mission: [1,\n", "not valid YAML: while parsing a flow"),
        ("a: '\udce9'\n", "not valid YAML: unacceptable character #xdce9"),
    ],
)
def test_both_yaml_readers_keep_the_budget(fast: bool, text: str, reason: str) -> None:
    with pytest.raises(ScenarioError) as info:
        safe_load(text, "doc.yaml", fast=fast)
    assert reason in info.value.reason and "doc.yaml" in info.value.reason


@pytest.mark.parametrize("fast", [False, True], ids=["pyyaml", "libyaml"])
def test_both_yaml_readers_refuse_deep_nesting_without_recursing(fast: bool) -> None:
    text = "unknown: " + "[" * 100_000 + "]" * 100_000 + "\n"
    with pytest.raises(ScenarioError) as info:
        safe_load(text, "doc.yaml", fast=fast)
    # libyaml's scanner reads ahead and stops at its own 1000 levels.
    expected = "exceeded maximum nesting depth" if fast else "nested more than 64 levels deep"
    assert expected in info.value.reason


@pytest.mark.slow
def test_both_yaml_readers_read_the_same_data() -> None:
    lines = ["base: &b {min: [0, 0, 0], max: [1, 1, 1]}", "obstacles:"]
    for k in range(3000):
        lines.append(f"  - {{name: 'b{k}', box: {{min: [{k}, 0.5, -1e-3], max: [{k + 1}, 2, 3]}}}}")
    lines += ["flags: [true, false, null, ~, .nan, .inf, -.inf, 0x1f, 1_000, '12', 2024-01-02]"]
    lines += ["shared: [*b, *b]", "text: |", "  two", "  lines", "unicode: vol-über-Zürich"]
    text = "\n".join(lines) + "\n"
    assert len(text) > FAST_YAML_CHARS
    slow, fast = safe_load(text, "doc.yaml", fast=False), safe_load(text, "doc.yaml", fast=True)
    assert repr(slow) == repr(fast)  # nan != nan, so compare what they print
    # YAML 1.1 as PyYAML reads it: -1e-3 (no dot) is a string, 0x1f and 1_000 are integers.
    assert fast["obstacles"][2999]["box"] == {"min": [2999, 0.5, "-1e-3"], "max": [3000, 2, 3]}
    assert fast["flags"][7:10] == [31, 1000, "12"]


def test_a_long_document_is_read_by_libyaml(monkeypatch: pytest.MonkeyPatch) -> None:
    from waypoint_mpc.scenarios import safe_yaml

    assert safe_yaml._FastBoundedLoader is not None  # PyYAML's wheels carry libyaml

    def refuse(text: str) -> None:
        raise AssertionError("read by the Python scanner")

    monkeypatch.setattr(safe_yaml, "_BoundedLoader", refuse)
    assert safe_load("x: [" + "1, " * 30_000 + "2]\n", "doc.yaml")["x"][-1] == 2


def test_a_recursive_alias_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "loop.yaml"
    path.write_text(SHORT + "unknown: &x [1, *x]\n")
    refused(tmp_path, str(path), names=("refers to itself",))


def test_deep_nesting_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text(SHORT + "unknown: " + "[" * 5000 + "]" * 5000 + "\n")
    refused(tmp_path, str(path), names=("nested more than",))


def test_a_5_mb_file_missing_mission_echoes_a_few_hundred_characters(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    blob = "x" * 5_000_000
    path.write_text(f"environment: {{min: [0, 0, 0], max: [1, 1, 1]}}\nunknown: '{blob}'\n")
    message = refused(tmp_path, str(path), names=("mission = (not given)", "unknown"))
    assert len(message) < 3000
    assert "5000002 chars" in message


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    with path.open("wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)  # sparse: no disk used
    refused(tmp_path, str(path), names=(str(path), "16 MiB"))


def test_a_huge_set_value_is_echoed_cut(short: Path, tmp_path: Path) -> None:
    value = "y" * 100_000
    message = refused(tmp_path, str(short), f"mission.speed={value}", names=("mission.speed",))
    assert len(message) < 1500


def test_a_5000_digit_integer_is_refused_not_crashed(short: Path, tmp_path: Path) -> None:
    refused(tmp_path, str(short), "controller.horizon=" + "9" * 5000, names=("controller.horizon",))
    refused(
        tmp_path, str(short), "controller.horizon=0x" + "f" * 5000, names=("controller.horizon",)
    )


# --- c. finite but absurd values ---------------------------------------------------------


@pytest.mark.parametrize(
    ("assignment", "field"),
    [
        ("controller.period=1.0e308", "controller.period"),
        ("simulation.max_time=1.0e308", "simulation.max_time"),
        ("simulation.log_rate=1.0e308", "simulation.log_rate"),
        ("simulation.integration_step=1.0e-300", "simulation.integration_step"),
        ("controller.control_weight=1.0e308", "controller.control_weight"),
        ("controller.thrust.max=[1, 1, 1.0e308]", "controller.thrust.max.2"),
        ("vehicle.mass=1.0e308", "vehicle.mass"),
        ("disturbance.force=[1.0e308, 0, 0]", "disturbance.force.0"),
        ("mission.speed=1.0e308", "mission.speed"),
        ("mission.waypoints.1=[1.0e308, 0, 1]", "mission.waypoints.1.0"),
        ("controller.perception_radius=1.0e308", "controller.perception_radius"),
        ("controller.slack_penalty=1.0e308", "controller.slack_penalty"),
        ("simulation.settle_time=1.0e308", "simulation.settle_time"),
        ("mission.holds_s=[0, 1.0e308, 0]", "mission.holds_s.1"),
        ("mission.leg_speeds=[1.0e308, null]", "mission.leg_speeds.0"),
        ("mission.speed=5.0e-324", "mission.speed"),  # subnormal
    ],
)
def test_absurd_values_are_refused_with_their_field(
    short: Path, tmp_path: Path, assignment: str, field: str
) -> None:
    refused(tmp_path, str(short), assignment, names=(field,))


def test_check_lists_every_absurd_value_at_once(short: Path, tmp_path: Path) -> None:
    sets = [
        "controller.period=1.0e308",
        "simulation.log_rate=1.0e308",
        "controller.control_weight=1.0e308",
        "vehicle.mass=1.0e308",
        "controller.horizon=5000",
    ]
    refused(
        tmp_path,
        str(short),
        *sets,
        names=tuple(s.partition("=")[0] for s in sets),
    )


def test_the_run_size_is_bounded_across_fields(short: Path, tmp_path: Path) -> None:
    # Each field in range, together too much: 1e6 s at 100 Hz is 1e8 log samples.
    refused(tmp_path, str(short), "simulation.max_time=1000000", names=("simulation.log_rate",))
    # 0.5 N per gram is 500 m/s^2 ... on 1 g it is 2000 N/kg: too much.
    refused(
        tmp_path,
        str(short),
        "vehicle.mass=0.001",
        "controller.thrust={min: [-1, -1, 0.001], max: [1, 1, 2]}",
        names=("controller.thrust.max.2", "vehicle.mass"),
    )


# --- d. resources -------------------------------------------------------------------------


def test_a_qp_too_large_is_refused_before_anything_is_allocated(
    short: Path, tmp_path: Path
) -> None:
    refused(
        tmp_path,
        str(short),
        "controller.horizon=5000",
        "controller.control_horizon=5000",
        names=("controller.horizon", "controller.control_horizon", "200"),
    )


# --- f. names -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    ["../escaped", "../../outside", "", "a/b", "a\\b", ".hidden", "..", "tab\there", "x" * 101],
    ids=["parent", "grandparent", "empty", "slash", "backslash", "dot", "dotdot", "ctrl", "long"],
)
def test_unsafe_names_are_refused_and_nothing_is_written(
    short: Path, tmp_path: Path, name: str
) -> None:
    escaped = name.replace("\\", "\\\\").replace("\t", "\\t")
    result = invoke("run", str(short), "--set", f'name="{escaped}"')  # default folder: runs/
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "name" in flat(result.stderr)
    assert not (tmp_path / "runs").exists()
    assert not (tmp_path.parent / "escaped").exists()
    assert {p.name for p in tmp_path.iterdir()} == {"short.yaml"}


def test_unicode_names_are_fine() -> None:
    assert load_scenario("thesis-a1", ["name=vol-über-Zürich_东京 2"]).name == (
        "vol-über-Zürich_东京 2"
    )


# --- i. messages ------------------------------------------------------------------------------


def test_a_directory_is_reported_as_a_directory(tmp_path: Path) -> None:
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    message = refused(tmp_path, str(folder), names=("is a directory",))
    assert "not found" not in message


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    refused(tmp_path, str(fifo), names=("not a regular file",))


def test_a_missing_file_is_reported_as_not_found(tmp_path: Path) -> None:
    refused(tmp_path, str(tmp_path / "nowhere.yaml"), names=("file not found",))


def test_an_absurd_box_is_refused_in_the_users_terms(short: Path, tmp_path: Path) -> None:
    message = refused(
        tmp_path, str(short), "obstacles.0.box.max=[1.0e308, 2, 3]", names=("obstacles.0.box.max",)
    )
    assert "add faces" not in message
    # The geometry itself, called directly, speaks of the box's corners too.
    with pytest.raises(ConfigError) as info:
        Polytope.from_box([0, 0, 0], [1e308, 1, 0], name="tower")
    assert info.value.field == "tower.max"
    assert "add faces" not in str(info.value) and "min [0.0, 0.0, 0.0]" in str(info.value)


def test_error_values_are_cut_to_the_echo_limit() -> None:
    text = short_repr(list(range(1_000_000)))
    assert len(text) < ECHO_LIMIT + 40 and text.endswith("chars)")
    assert short_repr([8.0, 1.0, 5.0]) == "[8.0, 1.0, 5.0]"
    assert short_repr(int("f" * 5000, 16)).startswith("<an integer of")
    error = ConfigError("x", "z" * 10_000, "bad")
    assert len(str(error)) < ECHO_LIMIT + 60
    with pytest.raises(ScenarioError) as info:
        load_scenario("thesis-a1", [f"description={'q' * 200_000}"])
    assert len(str(info.value)) < 1000


def test_the_schema_states_the_ranges() -> None:
    schema = scenario_json_schema()
    controller = schema["$defs"]["ControllerSpec"]["properties"]
    assert controller["horizon"]["maximum"] == 200
    assert controller["period"]["minimum"] == 0.001
    mission = schema["$defs"]["MissionSpec"]["properties"]
    assert mission["speed"]["exclusiveMinimum"] == 0.0 and mission["speed"]["maximum"] == 100
