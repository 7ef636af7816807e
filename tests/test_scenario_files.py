"""Scenario files: the built-ins against the numbers of SCENARIOS.md (typed here, not read
from the YAML), the YAML round trip, ``--set`` overrides, and every refusal naming the
field path and the offending value."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.scenarios.loading import (
    apply_override,
    builtin_names,
    builtin_text,
    load_raw,
    load_scenario,
    scenario_from_dict,
)
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import PlantKind
from waypoint_mpc.world.polytope import Polytope

# --- SCENARIOS.md, typed independently ---------------------------------------------------

THETA_1 = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
theta_1 = [16, -6, 16, -6, 10, 0]
A1 = [[0, 0, 0], [8, 1, 5], [8, 5, 5], [25, 5, 5]]
A2 = [[9, 8, 16], [12, 11, 16], [12, 11, 10.5], [20, 11, 10.5]]
ROOF = [
    [0, 0, 0],
    [0, 2, 12],
    [3, 2, 12],
    [3, 2, 10.1],
    [3, 10, 10.1],
    [3, 10, 12],
    [8, 10, 12],
    [8, 10, 10.1],
    [8, 2, 10.1],
    [8, 2, 12],
    [13, 2, 12],
    [13, 2, 10.1],
    [13, 10, 10.1],
    [11, 10, 10.1],
    [11, 1, 0],
]
ROOF_X_RANGES = [(2, 4), (7, 9), (12, 14)]
F_MIN, F_MAX = [-1, -1, 2], [1, 1, 19.81]

EXPECTED: dict[str, dict[str, Any]] = {
    "thesis-a1": {
        "waypoints": A1,
        "faces": [(THETA_1, theta_1)],
        "rho": 20.0,
        "speed": 3.0,
        "lambda": 1.0,
        "beta": 1.0,
        "r_max": [50, 50, 50],
        "F_d": [0.1, 0, 0],
    },
    "thesis-a2": {
        "waypoints": A2,
        "faces": [(THETA_1, theta_1)],
        "rho": 20.0,
        "speed": 3.0,
        "lambda": 1.0,
        "beta": 1.0,
        "r_max": [50, 50, 50],
        "F_d": [0.1, 0, 0],
    },
    "roof-inspection": {
        "waypoints": ROOF,
        "faces": [(THETA_1, [hi, -lo, 11, -1, 10, 0]) for lo, hi in ROOF_X_RANGES],
        "rho": 5.0,
        "speed": 4.0,
        "lambda": 0.5,
        "beta": 1.5,
        "r_max": [15, 20, 15],
        "F_d": [0, 0.3, 0],
    },
}


def same_halfspaces(polytope: Polytope, normals: list[list[int]], offsets: list[float]) -> bool:
    """Whether ``polytope`` is ``{r : normals @ r <= offsets}`` (unit normals, any order)."""
    want = sorted(zip(map(tuple, np.asarray(normals, float)), map(float, offsets), strict=True))
    got = sorted(zip(map(tuple, polytope.normals), map(float, polytope.offsets), strict=True))
    return len(want) == len(got) and all(
        np.allclose(wn, gn) and math.isclose(wo, go, abs_tol=1e-12)
        for (wn, wo), (gn, go) in zip(want, got, strict=True)
    )


@contextmanager
def raises_at(field: str, value_text: str | None = None) -> Iterator[Any]:
    """Expect a :class:`ScenarioError` (a ``ConfigError``) naming ``field`` among its
    problems, with ``value_text`` in that problem's message line."""
    with pytest.raises(ScenarioError) as info:
        yield info
    error = info.value
    assert isinstance(error, ConfigError)
    paths = [path for path, _, _ in error.problems]
    assert field in paths, f"{field!r} not among {paths}: {error}"
    line = next(ln for ln in str(error).splitlines() if ln.startswith(f"  {field} = "))
    if value_text is not None:
        assert value_text in line.removeprefix(f"  {field} = "), line


# --- built-ins -------------------------------------------------------------------------


def test_builtin_names_are_the_study_scenarios_and_the_city() -> None:
    assert builtin_names() == ["city-inspection", "roof-inspection", "thesis-a1", "thesis-a2"]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtin_matches_scenarios_md(name: str) -> None:
    want = EXPECTED[name]
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.plant is PlantKind.QUADROTOR

    mission = scenario.build_mission()
    np.testing.assert_array_equal(mission.waypoints, np.array(want["waypoints"], float))
    assert mission.speed == want["speed"]
    assert mission.detection_radius == want["lambda"]

    obstacles = scenario.build_obstacles()
    assert len(obstacles) == len(want["faces"])
    for polytope, (normals, offsets) in zip(obstacles, want["faces"], strict=True):
        assert same_halfspaces(polytope, normals, offsets), polytope.name

    cfg = scenario.build_controller_config()
    assert (cfg.horizon, cfg.control_horizon, cfg.period) == (20, 20, 0.1)
    assert cfg.control_weight == want["rho"]
    assert cfg.perception_radius == want["beta"]
    assert cfg.mass == 1.0
    np.testing.assert_array_equal(cfg.environment.lower, [-5, -5, -5])
    np.testing.assert_array_equal(cfg.environment.upper, want["r_max"])
    np.testing.assert_array_equal(cfg.thrust.lower, F_MIN)
    np.testing.assert_array_equal(cfg.thrust.upper, F_MAX)
    np.testing.assert_array_equal(scenario.build_disturbance().vector, want["F_d"])


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtin_vehicle_is_table_v(name: str) -> None:
    params = load_scenario(name).vehicle.build_quadrotor()
    assert params.mass == 1.0
    np.testing.assert_allclose(params.inertia, np.diag([0.02, 0.02, 0.03]))
    assert params.arm_length == 0.2
    assert params.motor_time_constant == 0.01
    assert math.isclose(params.max_rotor_speed, 10000 * 2 * math.pi / 60)
    assert params.k_f == 3.13e-5
    assert params.k_t == 7.5e-7
    assert params.gravity == 9.81


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtin_thrust_box_is_the_rounded_tilt_envelope(name: str) -> None:
    """SCENARIOS.md: phi_max = 35 deg, |F| in [2, 20] N gives the box of docs/method.md §8, of which
    the built-ins carry the rounded form: half-width F_lo tan(phi)/sqrt(2) ~ 1 N."""
    exact = ThrustBox.from_envelope(math.radians(35), 2.0, 20.0)
    box = load_scenario(name).build_controller_config().thrust
    np.testing.assert_allclose(box.lower[:2], exact.lower[:2], atol=0.01)
    np.testing.assert_allclose(box.upper[:2], exact.upper[:2], atol=0.01)
    assert box.lower[2] == exact.lower[2] == 2.0


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtin_round_trips_through_to_yaml(name: str) -> None:
    scenario = load_scenario(name)
    again = scenario_from_dict(yaml.safe_load(scenario.to_yaml()))
    assert again == scenario


def test_builtin_text_is_the_yaml_that_loads() -> None:
    data = yaml.safe_load(builtin_text("roof-inspection"))
    assert scenario_from_dict(data) == load_scenario("roof-inspection")


# --- tilt + magnitude thrust, and the other obstacle forms ---------------------------


def test_tilt_and_magnitude_thrust_builds_the_method_8_box() -> None:
    scenario = load_scenario(
        "thesis-a1",
        ["controller.thrust={max_tilt_deg: 35, min_thrust: 2, max_thrust: 20}"],
    )
    box = scenario.build_controller_config().thrust
    reference = ThrustBox.from_envelope(math.radians(35.0), 2.0, 20.0)
    np.testing.assert_allclose(box.lower, reference.lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(box.upper, reference.upper, rtol=0, atol=1e-12)
    # docs/method.md §8 by hand: horizontal reach h = F_lo tan(phi), square half-width h/sqrt(2),
    # top at sqrt(F_hi^2 - h^2).
    h = 2.0 * math.tan(math.radians(35.0))
    np.testing.assert_allclose(box.lower, [-h / math.sqrt(2), -h / math.sqrt(2), 2.0])
    np.testing.assert_allclose(
        box.upper, [h / math.sqrt(2), h / math.sqrt(2), math.sqrt(400.0 - h * h)]
    )


def test_tilt_out_of_range_names_the_degree_field_and_value() -> None:
    with raises_at("controller.thrust.max_tilt_deg", "95"):
        load_scenario(
            "thesis-a1",
            ["controller.thrust={max_tilt_deg: 95, min_thrust: 2, max_thrust: 20}"],
        )


def test_vertex_set_obstacle_loads_as_its_hull() -> None:
    corners = [[x, y, z] for x in (6, 16) for y in (6, 16) for z in (0, 10)]
    scenario = load_scenario("thesis-a1", [f"obstacles.0={{vertices: {corners}}}"])
    (polytope,) = scenario.build_obstacles()
    assert same_halfspaces(polytope, THETA_1, theta_1)


def test_halfspace_obstacle_loads() -> None:
    value = f"{{name: block, halfspaces: {{Theta: {THETA_1}, theta: {theta_1}}}}}"
    scenario = load_scenario("thesis-a1", [f"obstacles.0={value}"])
    (polytope,) = scenario.build_obstacles()
    assert polytope.name == "block"
    assert same_halfspaces(polytope, THETA_1, theta_1)


MIXED = [
    {"box": {"min": [0, 0, 0], "max": [1, 1, 1]}},
    {"name": "wedge", "vertices": [[3, 0, 0], [4, 0, 0], [3, 1, 0], [3, 0, 1]]},
    {"name": "tower", "box": {"min": [5, 0, 0], "max": [6, 1, 9]}},
    {"box": {"min": [7, 0, 0], "max": [8, 1, 2]}},
    {"halfspaces": {"Theta": THETA_1, "theta": [16, -9, 16, -6, 10, 0]}},
    {"box": {"min": [0, 5, 0], "max": [1, 6, 1]}},
]
"""Boxes, a hull, boxes, an H-form, a box: runs of boxes between other obstacles."""


def test_obstacles_build_as_one_set_equal_to_building_each_in_turn() -> None:
    from waypoint_mpc.scenarios.obstacle_specs import ObstacleSpec, build_obstacle_specs
    from waypoint_mpc.world.obstacle_set import ObstacleSet

    specs = [ObstacleSpec.model_validate(entry) for entry in MIXED]
    stacked = build_obstacle_specs(specs)
    reference = ObstacleSet.from_polytopes([spec.build(i) for i, spec in enumerate(specs)])
    assert stacked.names == reference.names == (
        "obstacles.0", "wedge", "tower", "obstacles.3", "obstacles.4", "obstacles.5"
    )  # fmt: skip
    for name in ("normals", "offsets", "face_starts", "vertices", "vertex_starts", "is_box",
                 "lower", "upper", "centres"):  # fmt: skip
        assert np.array_equal(getattr(stacked, name), getattr(reference, name)), name
    scenario = scenario_from_dict({**minimal(), "obstacles": MIXED}, build=False)
    assert np.array_equal(scenario.build_obstacles().offsets, reference.offsets)
    assert scenario.n_obstacles == 6


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_obstacles_are_the_polytopes_built_one_by_one(name: str) -> None:
    from waypoint_mpc.world.obstacle_set import ObstacleSet

    scenario = load_scenario(name)
    stacked = scenario.build_obstacles()
    reference = ObstacleSet.from_polytopes(
        [spec.build(i) for i, spec in enumerate(scenario.obstacles)]
    )
    assert stacked.names == reference.names and len(stacked) == len(scenario.obstacles)
    for array in ("normals", "offsets", "face_starts", "vertices", "is_box", "lower", "upper"):
        assert np.array_equal(getattr(stacked, array), getattr(reference, array)), array


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({1: {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}, 3: {"box": {
            "min": [0, 0, 0], "max": [1, 1, 0]}}}, "obstacles.1.vertices"),
        ({2: {"box": {"min": [0, 0, 0], "max": [1, 0, 1]}}, 4: {"halfspaces": {
            "Theta": THETA_1, "theta": [1, 1, 1, -1, 1, 1]}}}, "obstacles.2.box.max"),
        ({5: {"box": {"min": [0, 0, 0], "max": [1, 1, 0]}}}, "obstacles.5.box.max"),
    ],
)  # fmt: skip
def test_the_first_bad_obstacle_in_file_order_is_refused(
    changes: dict[int, dict[str, Any]], field: str
) -> None:
    obstacles = [changes.get(i, entry) for i, entry in enumerate(MIXED)]
    with raises_at(field):
        scenario_from_dict({**minimal(), "obstacles": obstacles})


def test_the_face_row_budget_counts_the_obstacles_that_add_rows() -> None:
    """A box's face folds into the environment rows; any other obstacle may add a row per
    stage: N x (6 + those) is bounded (20 x 2501 > 50000 >= 20 x 2500)."""
    boxes = [{"box": {"min": [2 * k, 8, 0], "max": [2 * k + 1, 9, 1]}} for k in range(2495)]
    data = {**minimal(), "controller": {"avoidance": "face"}, "obstacles": boxes}
    scenario_from_dict(data, build=False)  # boxes only: 20 x 6 rows
    hulls = [
        {"vertices": [[2 * k, 8, 0], [2 * k + 1, 8, 0], [2 * k, 9, 0], [2 * k, 8, 1]]}
        for k in range(2495)
    ]
    with raises_at("controller.horizon", "20") as info:
        scenario_from_dict({**data, "obstacles": hulls}, build=False)
    assert "2495 obstacles other than axis-aligned boxes" in str(info.value)
    scenario_from_dict({**data, "obstacles": hulls[:2494]}, build=False)


# --- overrides -------------------------------------------------------------------------


def test_override_sets_a_nested_field() -> None:
    scenario = load_scenario("thesis-a1", ["mission.speed=5", "controller.perception_radius=0"])
    assert scenario.mission.speed == 5.0
    assert scenario.controller.perception_radius == 0.0
    assert scenario.build_controller_config().perception_radius == 0.0


def test_override_indexes_lists() -> None:
    scenario = load_scenario(
        "roof-inspection",
        ["obstacles.0.box.max=[4, 11, 12]", "mission.waypoints.2=[1, 2, 3]"],
    )
    np.testing.assert_array_equal(scenario.build_obstacles()[0].box_bounds[1], [4, 11, 12])
    assert scenario.mission.waypoints[2] == (1.0, 2.0, 3.0)
    # Nothing else moved.
    assert scenario.mission.waypoints[1] == (0.0, 2.0, 12.0)
    assert scenario.obstacles[1].box is not None
    assert scenario.obstacles[1].box.max == (9.0, 11.0, 10.0)


def test_override_switches_the_plant() -> None:
    scenario = load_scenario("thesis-a1", ["plant=point-mass"])
    assert scenario.plant is PlantKind.POINT_MASS
    assert scenario.build_plant().name == "point-mass"


def test_apply_override_returns_a_new_dict_and_leaves_the_input_alone() -> None:
    data, _ = load_raw("thesis-a1")
    changed = apply_override(data, "obstacles.0.box.max=[4, 11, 12]")
    assert changed["obstacles"][0]["box"]["max"] == [4, 11, 12]
    assert data["obstacles"][0]["box"]["max"] == [16, 16, 10]


def test_apply_override_may_set_a_known_field_absent_from_the_file() -> None:
    data, _ = load_raw("thesis-a1")
    changed = apply_override(data, "controller.obstacle_margin=0.2")
    assert changed["controller"]["obstacle_margin"] == 0.2
    assert scenario_from_dict(changed).controller.obstacle_margin == 0.2


def test_override_value_may_contain_an_equals_sign() -> None:
    assert load_scenario("thesis-a1", ["description=a=b"]).description == "a=b"


# --- refusals: overrides ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("assignment", "field"),
    [
        ("foo=1", "foo"),
        ("controller.foo=1", "controller.foo"),
        ("controller.thrust.foo=1", "controller.thrust.foo"),
        ("obstacles.0.box.foo=1", "obstacles.0.box.foo"),
    ],
)
def test_unknown_set_key_is_refused_with_its_path(assignment: str, field: str) -> None:
    with raises_at(field, "'1'"):
        load_scenario("thesis-a1", [assignment])


def test_set_without_equals_is_refused() -> None:
    with raises_at("--set", "mission.speed"):
        load_scenario("thesis-a1", ["mission.speed"])


def test_set_with_empty_key_is_refused() -> None:
    with raises_at("--set", "'=3'"):
        load_scenario("thesis-a1", ["=3"])


@pytest.mark.parametrize("index", ["4", "-1", "x"])
def test_set_list_index_out_of_range_is_refused(index: str) -> None:
    with raises_at(f"mission.waypoints.{index}", index):
        load_scenario("thesis-a1", [f"mission.waypoints.{index}=[1, 2, 3]"])


def test_set_value_that_is_not_yaml_is_refused() -> None:
    with raises_at("mission.speed", "[1,"):
        load_scenario("thesis-a1", ["mission.speed=[1,"])


def test_set_inside_a_number_is_refused() -> None:
    with raises_at("mission.speed.x"):
        load_scenario("thesis-a1", ["mission.speed.x=1"])


# --- refusals: values ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("assignment", "field", "value_text"),
    [
        ("mission.speed=.nan", "mission.speed", "nan"),
        ("mission.speed=.inf", "mission.speed", "inf"),
        ("mission.waypoints.2=[1, .inf, 3]", "mission.waypoints.2.1", "inf"),
        ("controller.perception_radius=.nan", "controller.perception_radius", "nan"),
        ("controller.thrust.max=[1, 1, .inf]", "controller.thrust.max.2", "inf"),
        ("vehicle.mass=-.inf", "vehicle.mass", "-inf"),
        ("environment.min=[-.inf, 0, 0]", "environment.min.0", "-inf"),
        ("obstacles.0.box.min=[.nan, 6, 0]", "obstacles.0.box.min.0", "nan"),
        ("disturbance.force=[.nan, 0, 0]", "disturbance.force.0", "nan"),
        ("simulation.max_time=.inf", "simulation.max_time", "inf"),
        ("mission.heading_deg=.nan", "mission.heading_deg", "nan"),
    ],
)
def test_non_finite_numbers_are_refused_anywhere(
    assignment: str, field: str, value_text: str
) -> None:
    with raises_at(field, value_text):
        load_scenario("thesis-a1", [assignment])


def test_non_finite_halfspace_offset_is_refused() -> None:
    offsets = [16, -6, 16, -6, 10, ".nan"]
    value = f"{{halfspaces: {{Theta: {THETA_1}, theta: [{', '.join(map(str, offsets))}]}}}}"
    with raises_at("obstacles.0.halfspaces.theta.5", "nan"):
        load_scenario("thesis-a1", [f"obstacles.0={value}"])


@pytest.mark.parametrize(
    ("assignment", "field", "value_text"),
    [
        ("mission.speed=fast", "mission.speed", "'fast'"),
        ("controller.horizon=2.5", "controller.horizon", "2.5"),
        ("plant=helicopter", "plant", "'helicopter'"),
        ("name=5", "name", "5"),
        ("mission.waypoints.1=[1, 2]", "mission.waypoints.1.2", "[1, 2]"),
        ("vehicle.layout=hex", "vehicle.layout", "'hex'"),
        ("obstacles=7", "obstacles", "7"),
    ],
)
def test_wrong_types_are_refused(assignment: str, field: str, value_text: str) -> None:
    with raises_at(field, value_text):
        load_scenario("thesis-a1", [assignment])


@pytest.mark.parametrize(
    "thrust",
    [
        "{min: [-1, -1, 2], max: [1, 1, 19.81], max_tilt_deg: 35}",
        "{min: [-1, -1, 2], max: [1, 1, 19.81], max_tilt_deg: 35, min_thrust: 2, max_thrust: 20}",
        "{}",
        "{min: [-1, -1, 2]}",
        "{max_tilt_deg: 35, min_thrust: 2}",
    ],
    ids=["both-partial", "both-complete", "neither", "box-without-max", "tilt-incomplete"],
)
def test_thrust_in_both_forms_or_neither_complete_is_refused(thrust: str) -> None:
    with raises_at("controller.thrust"):
        load_scenario("thesis-a1", [f"controller.thrust={thrust}"])


@pytest.mark.parametrize(
    "obstacle",
    [
        "{name: nothing}",
        "{box: {min: [6, 6, 0], max: [16, 16, 10]}, vertices: [[0,0,0],[1,0,0],[0,1,0],[0,0,1]]}",
    ],
    ids=["zero-forms", "two-forms"],
)
def test_obstacle_needs_exactly_one_geometry_form(obstacle: str) -> None:
    with raises_at("obstacles.0"):
        load_scenario("thesis-a1", [f"obstacles.0={obstacle}"])


# --- refusals: domain errors surface with scenario paths ------------------------------


@pytest.mark.parametrize(
    ("assignment", "field", "value_text"),
    [
        ("mission.speed=-1", "mission.speed", "-1"),
        ("mission.detection_radius=0", "mission.detection_radius", "0"),
        ("controller.control_horizon=30", "controller.control_horizon", "30"),
        ("controller.period=0", "controller.period", "0"),
        ("controller.perception_radius=-1", "controller.perception_radius", "-1"),
        ("mission.waypoints.2=[8, 1, 5]", "mission.waypoints.2", "[8.0, 1.0, 5.0]"),
        ("obstacles.0.box.max=[16, 16, 0]", "obstacles.0.box.max", "[16.0, 16.0, 0.0]"),
        ("obstacles.0.box.max=[5, 16, 10]", "obstacles.0.box.max", "[5.0, 16.0, 10.0]"),
        ("controller.thrust.max=[1, 1, 5]", "controller.thrust", "5.0"),
        ("vehicle.motor_time_constant=0", "vehicle.motor_time_constant", "0"),
        ("vehicle.max_rotor_speed_rpm=1000", "vehicle.max_rotor_speed_rpm", "1000"),
        ("vehicle.k_f=0", "vehicle.k_f", "0"),
        ("vehicle.mass=0", "vehicle.mass", "0"),
        ("environment.max=[-10, 50, 50]", "environment.max", "-10"),
        ("simulation.max_time=-1", "simulation.max_time", "-1"),
        ("simulation.log_rate=333", "simulation.log_rate", "333"),
    ],
)
def test_domain_errors_name_the_scenario_path(assignment: str, field: str, value_text: str) -> None:
    with raises_at(field, value_text):
        load_scenario("thesis-a1", [assignment])


def test_flat_halfspace_obstacle_names_its_path() -> None:
    value = f"{{halfspaces: {{Theta: {THETA_1}, theta: [16, -6, 16, -6, 0, 0]}}}}"
    with raises_at("obstacles.0.halfspaces"):
        load_scenario("thesis-a1", [f"obstacles.0={value}"])


def test_coplanar_vertex_obstacle_names_its_path() -> None:
    value = "{vertices: [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}"
    with raises_at("obstacles.1.vertices"):
        load_scenario("roof-inspection", [f"obstacles.1={value}"])


def test_point_mass_refuses_a_bad_mass_too() -> None:
    with raises_at("vehicle.mass", "-1"):
        load_scenario("thesis-a1", ["plant=point-mass", "vehicle.mass=-1"])


# --- refusals: files -------------------------------------------------------------------


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def minimal() -> dict[str, Any]:
    return {
        "plant": "point-mass",
        "mission": {"speed": 2.0, "waypoints": [[0, 0, 1], [3, 0, 1]]},
        "environment": {"min": [-5, -5, -5], "max": [10, 10, 10]},
    }


def test_minimal_file_loads_with_documented_defaults(tmp_path: Path) -> None:
    scenario = load_scenario(str(write(tmp_path, yaml.safe_dump(minimal()))))
    assert scenario.obstacles == []
    assert scenario.controller.perception_radius == 1.0
    assert scenario.mission.detection_radius == 1.0
    assert scenario.disturbance.force == (0.0, 0.0, 0.0)


def test_unknown_top_level_field_in_a_file_is_refused(tmp_path: Path) -> None:
    data = minimal() | {"wind": 3}
    with raises_at("wind", "3"):
        load_scenario(str(write(tmp_path, yaml.safe_dump(data))))


def test_unknown_nested_field_in_a_file_is_refused(tmp_path: Path) -> None:
    data = minimal()
    data["mission"]["sped"] = 3
    with raises_at("mission.sped", "3"):
        load_scenario(str(write(tmp_path, yaml.safe_dump(data))))


def test_missing_required_section_is_refused(tmp_path: Path) -> None:
    data = minimal()
    del data["environment"]
    with raises_at("environment"):
        load_scenario(str(write(tmp_path, yaml.safe_dump(data))))


def test_invalid_yaml_text_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "mission: {speed: [1,\n")
    with raises_at("(file)", str(path)):
        load_scenario(str(path))


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just a string\n", ""])
def test_top_level_that_is_not_a_mapping_is_refused(tmp_path: Path, text: str) -> None:
    with raises_at("(top level)"):
        load_scenario(str(write(tmp_path, text)))


def test_scenario_from_dict_refuses_a_non_mapping() -> None:
    with raises_at("(top level)", "list"):
        scenario_from_dict([1, 2])


def test_missing_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "absent.yaml"
    with raises_at("scenario", str(path)):
        load_scenario(str(path))


def test_directory_is_not_a_scenario_file(tmp_path: Path) -> None:
    with raises_at("scenario", str(tmp_path)):
        load_scenario(str(tmp_path))


def test_unknown_builtin_name_is_refused_with_the_choices() -> None:
    with raises_at("scenario", "thesis-z") as info:
        load_scenario("thesis-z")
    assert all(name in str(info.value) for name in builtin_names())


def test_scenario_error_lists_every_problem_and_is_a_config_error(tmp_path: Path) -> None:
    data = minimal()
    data["mission"]["speed"] = "fast"
    data["environment"]["max"] = [1, 2, ".nan"]
    with pytest.raises(ConfigError) as info:
        load_scenario(str(write(tmp_path, yaml.safe_dump(data))))
    error = info.value
    assert isinstance(error, ScenarioError)
    assert isinstance(error, ValueError)
    paths = {path for path, _, _ in error.problems}
    assert {"mission.speed", "environment.max.2"} <= paths
    assert error.field == error.problems[0][0]


def test_file_round_trips_through_to_yaml(tmp_path: Path) -> None:
    data = minimal()
    data["obstacles"] = [
        {"name": "post", "box": {"min": [1, 1, 0], "max": [2, 2, 3]}},
        {"halfspaces": {"Theta": THETA_1, "theta": theta_1}},
    ]
    data["controller"] = {"thrust": {"max_tilt_deg": 35, "min_thrust": 2, "max_thrust": 20}}
    scenario = load_scenario(str(write(tmp_path, yaml.safe_dump(data))))
    assert isinstance(scenario, Scenario)
    assert scenario_from_dict(yaml.safe_load(scenario.to_yaml())) == scenario


# --- JSON Schema for editors ---------------------------------------------------------


def _validator() -> Any:
    import jsonschema

    from waypoint_mpc.scenarios.schema import scenario_json_schema

    schema = scenario_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_schema_accepts_every_builtin_file(name: str) -> None:
    errors = list(_validator().iter_errors(yaml.safe_load(builtin_text(name))))
    assert errors == []


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"mission": {"speed": "fast", "waypoints": A1}}, ["mission", "speed"]),
        ({"controller": {"horizon": 2.5}}, ["controller", "horizon"]),
        ({"mission": {"speed": 3, "waypoints": [[0, 0]]}}, ["mission", "waypoints", 0]),
        ({"plant": "helicopter"}, ["plant"]),
        ({"obstacles": [{"box": {"min": [0, 0, 0]}}]}, ["obstacles", 0, "box"]),
        ({"windd": 3}, []),
    ],
)
def test_schema_refuses_what_loading_refuses(change: dict[str, Any], where: list[Any]) -> None:
    data = {**yaml.safe_load(builtin_text("thesis-a1")), **change}
    errors = list(_validator().iter_errors(data))
    assert errors, "the schema accepted a bad file"
    assert any(list(e.absolute_path) == where for e in errors), [e.message for e in errors]
    with pytest.raises(ScenarioError):
        scenario_from_dict(data)


def test_schema_describes_every_field_for_editors() -> None:
    from waypoint_mpc.scenarios.schema import scenario_json_schema

    schema = scenario_json_schema()
    models = [schema, *schema["$defs"].values()]
    undocumented = [
        f"{model.get('title')}.{name}"
        for model in models
        for name, field in model.get("properties", {}).items()
        if not field.get("description")
    ]
    assert undocumented == []


# --- the written scenario repeats the run ----------------------------------------------


def test_dumped_scenario_flies_the_same_run_bit_for_bit(tmp_path: Path) -> None:
    from conftest import SHORT_SCENARIO_YAML
    from waypoint_mpc.evaluation.runs import run_scenario

    first = load_scenario(str(write(tmp_path, SHORT_SCENARIO_YAML)))
    again_path = tmp_path / "again.yaml"
    again_path.write_text(first.to_yaml())
    again = load_scenario(str(again_path))
    a, b = run_scenario(first).result, run_scenario(again).result
    assert a.n_steps == b.n_steps > 10
    for column, values in a.table().items():
        if column.endswith("_us"):  # wall-clock timings, not part of the run
            continue
        assert np.array_equal(np.asarray(values), np.asarray(b.table()[column])), column
    assert np.array_equal(a.path_positions, b.path_positions)


# --- controller.avoidance ----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_builtins_fly_the_study_face_rule(name: str) -> None:
    assert yaml.safe_load(builtin_text(name))["controller"]["avoidance"] == "face"
    config = load_scenario(name).build_controller_config()
    assert config.avoidance is AvoidanceMode.FACE


def test_a_file_that_does_not_say_flies_separating(tmp_path: Path) -> None:
    scenario = load_scenario(str(write(tmp_path, yaml.safe_dump(minimal()))))
    assert scenario.controller.avoidance is AvoidanceMode.SEPARATING
    assert scenario.build_controller_config().avoidance is AvoidanceMode.SEPARATING
    flown = load_scenario(
        str(write(tmp_path, yaml.safe_dump(minimal()))), ["controller.avoidance=face"]
    )
    assert flown.build_controller().mode is AvoidanceMode.FACE


def test_an_unknown_avoidance_mode_is_refused_with_its_path() -> None:
    with raises_at("controller.avoidance", "faces"):
        load_scenario("thesis-a1", ["controller.avoidance=faces"])


def test_corridor_mode_without_corridors_is_refused_naming_the_setting() -> None:
    scenario = load_scenario("thesis-a1", ["controller.avoidance=corridor"])
    with pytest.raises(ConfigError, match="needs corridors") as info:
        scenario.build_controller()  # the corridors come with a planned route
    assert info.value.field == "controller.avoidance"


def test_the_schema_lists_and_describes_the_avoidance_modes() -> None:
    from waypoint_mpc.scenarios.schema import scenario_json_schema

    schema = scenario_json_schema()
    field = schema["$defs"]["ControllerSpec"]["properties"]["avoidance"]
    modes = schema["$defs"][field["$ref"].rsplit("/", 1)[-1]]
    assert modes["enum"] == ["face", "separating", "corridor"]
    assert field["default"] == "separating"
    assert "separating" in field["description"] and "corridor" in field["description"]
