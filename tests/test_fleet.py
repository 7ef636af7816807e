"""Fleets (docs/fleet.md): the plan exchange, the fair split's geometry, the dense-path
separation, the right-hand rule, the swap on both plants, one vehicle flown as today, and
the bad input a fleet scenario gets refused for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.fleet_preflight import check_fleet
from waypoint_mpc.evaluation.fleet_runs import run_fleet_scenario
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.fleet.exchange import CommunicationSettings, PlanExchange
from waypoint_mpc.fleet.right_hand import RightHandRule, right_hand_routes
from waypoint_mpc.fleet.separation import pairwise_separation
from waypoint_mpc.fleet.split import FairSplit, delay_margin, neighbour_poses
from waypoint_mpc.fleet.stall import StallRule, detour_mission, original_target
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.moving import stage_halfspaces
from waypoint_mpc.scenarios import ScenarioError, load_scenario, scenario_from_dict
from waypoint_mpc.scenarios.fleet_generators import corridor_scenario, swap_scenario
from waypoint_mpc.world.environment import EnvironmentBox

# --- the exchange -----------------------------------------------------------------------


def test_a_received_plan_is_the_newest_arrived_broadcast_time_shifted_to_the_stages() -> None:
    # Broadcast every 2 periods, 1 period of delay: at step k the newest plan is the one of
    # the latest even step <= k - 2 (hand-derived: k = 5 -> 2, k = 6 -> 4, k = 1 -> none).
    settings = CommunicationSettings(period_steps=2, delay_steps=1)
    assert [settings.source_step(k) for k in range(7)] == [-1, -1, 0, 0, 2, 2, 4]
    N = 4
    exchange = PlanExchange(settings, [[0.0, 0.0, 0.0], [9.0, 0.0, 0.0]], N)
    np.testing.assert_array_equal(exchange.received(1)[1], np.tile([9.0, 0.0, 0.0], (N + 1, 1)))
    for j in range(5):  # steps 0..4 broadcast, as the runner has done before step 5
        # Step j's plan: stage i (time j + i) at x = 10 j + i, so a row names its instant.
        plans = np.zeros((2, N, 3))
        plans[:, :, 0] = 10 * j + np.arange(1, N + 1)
        exchange.broadcast(j, plans)
    got = exchange.received(5)[0, :, 0]  # step 2's plan, seen at step 5
    # Stages 0..4 of step 5 are times 5..9; step 2's plan covers times 3..6 (held after).
    np.testing.assert_array_equal(got, [20 + 3, 20 + 4, 20 + 4, 20 + 4, 20 + 4])


def test_communication_times_must_be_whole_controller_periods() -> None:
    with pytest.raises(ConfigError, match="whole number of controller periods") as info:
        CommunicationSettings.from_seconds(0.15, 0.0, 0.1)
    assert info.value.field == "fleet.communication_period_s"
    assert CommunicationSettings.from_seconds(0.3, 0.2, 0.1).extra_age_steps == 4


# --- the fair split -----------------------------------------------------------------------


BOX = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81])).acceleration_box(1.0)
"""The study's box (Table A) on 1 kg: the facility's exit face needs an authority."""


def _plans(rng: np.random.Generator, N: int) -> tuple[np.ndarray, np.ndarray]:
    a = rng.uniform(-3, 3, 3) + np.cumsum(rng.normal(0, 0.2, (N + 1, 3)), axis=0)
    b = rng.uniform(-3, 3, 3) + np.cumsum(rng.normal(0, 0.2, (N + 1, 3)), axis=0)
    return a, b


def test_the_two_vehicles_planes_are_parallel_and_at_least_the_separation_apart() -> None:
    # The proof of docs/fleet.md §3, checked on the facility's own rows (its readable twin):
    # at every stage A's half-space n . y >= c_A and B's -n . y >= c_B, so the least
    # distance between them is c_A + c_B >= s (plus both face margins).
    rng = np.random.default_rng(7)
    s, margin, N = 1.0, 0.05, 8
    split = FairSplit(s)
    for _ in range(40):
        a, b = _plans(rng, N)
        if np.min(np.linalg.norm(a - b, axis=1)) <= math.sqrt(3) * split.half_width:
            continue  # a plan point inside the other's cube: the facility's inside rule
        received = np.stack([a, b])
        rows = []
        for me, other in ((0, 1), (1, 0)):
            own = received[me]
            stage, kept = split.stage_obstacles(own, received, np.array([other]), 1e3)
            assert kept.tolist() == [0]
            rows.append(stage_halfspaces(stage, [0], own[1:], margin, own[0], BOX, 0.1))
        (na, ca), (nb, cb) = rows
        # Slot 0: each stage's own half-space.
        np.testing.assert_allclose(na[:, 0], -nb[:, 0], atol=1e-12)
        assert np.all(ca[:, 0] + cb[:, 0] >= s + 2 * margin - 1e-9)


def test_the_compiled_neighbour_selection_is_its_readable_twin_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    split = FairSplit(1.0, 0.1)
    received = rng.uniform(-4, 4, (12, 1, 3)) + np.cumsum(rng.normal(0, 0.1, (12, 6, 3)), axis=1)
    own = received[4]
    others = np.array([j for j in range(12) if j != 4])
    poses = np.zeros((12, 6, 3))
    kept = np.zeros(12, dtype=np.int64)
    count = neighbour_poses(own, received, others, 2.0, math.sqrt(3) * 0.6, poses, kept)
    twin_poses, twin_kept = split.neighbour_poses_readable(own, received, others, 2.0)
    assert 0 < count < 11  # some near, some far: the test can tell them apart
    np.testing.assert_array_equal(kept[:count], twin_kept)
    np.testing.assert_array_equal(poses[:count], twin_poses)


def test_the_default_delay_margin_is_half_the_acceleration_span_times_the_age_squared() -> None:
    assert delay_margin(2.0, 0.3) == pytest.approx(0.09)
    assert delay_margin(2.0, 0.0) == 0.0


# --- the separation on the dense paths ----------------------------------------------------------


def test_the_closest_approach_between_samples_is_found_in_closed_form() -> None:
    # Two vehicles crossing at right angles, sampled only at t = 0 and 2 s: closest at
    # t = 1 s, 0.2 m apart (one passes 0.2 m above the other), between the two samples.
    times = np.array([0.0, 2.0])
    a = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, -1.0, 0.2], [0.0, 1.0, 0.2]])
    report = pairwise_separation([times, times], [a, b], 0.5)
    assert report.min_separation_m == pytest.approx(0.2)
    assert report.closest[0].time_s == pytest.approx(1.0)
    assert len(report.collisions) == 1


# --- the right-hand rule ------------------------------------------------------------------


def test_two_vehicles_flying_at_each_other_each_get_a_via_point_to_their_right() -> None:
    # Head on along x through the origin: both meet there at t = 5 s; each moves
    # delta = 2.5 s max(1/2, 2 / (2 pi)) = 1.25 m to its right (f x z).
    routes = [np.array([[-10.0, 0, 5], [10.0, 0, 5]]), np.array([[10.0, 0, 5], [-10.0, 0, 5]])]
    env = EnvironmentBox(np.array([-20.0, -20, 0]), np.array([20.0, 20, 20]))
    out = right_hand_routes(routes, [2.0, 2.0], RightHandRule(1.0), env)
    np.testing.assert_allclose(out[0][0][1], [0.0, -1.25, 5.0], atol=1e-9)  # east-bound: south
    np.testing.assert_allclose(out[1][0][1], [0.0, 1.25, 5.0], atol=1e-9)  # west-bound: north
    assert out[0][1] == out[1][1] == 1


# --- flights ------------------------------------------------------------------------------


def _min_distance(outcome: object) -> float:
    """The least distance between two vehicles, recomputed here from the dense paths: all
    vehicles log on one clock, so sample k of each path is the same instant."""
    paths = np.stack([v.result.path_positions for v in outcome.vehicles])  # type: ignore[attr-defined]
    times = [v.result.path_times for v in outcome.vehicles]  # type: ignore[attr-defined]
    assert all(np.array_equal(t, times[0]) for t in times)
    gaps = np.linalg.norm(paths[:, None] - paths[None, :], axis=3)
    gaps[np.arange(len(paths)), np.arange(len(paths))] = np.inf
    return float(gaps.min())


def _swap(n: int, **fleet: object) -> object:
    data = swap_scenario(n)
    data["fleet"].update(fleet)
    return run_fleet_scenario(scenario_from_dict(data))


def test_without_the_right_hand_rule_two_vehicles_swapping_deadlock() -> None:
    data = swap_scenario(2)
    data["fleet"]["right_hand_rule"] = False
    data["fleet"]["stall_rule"] = False
    data["simulation"] = {"max_time": 20.0}
    outcome = run_fleet_scenario(scenario_from_dict(data))
    assert not outcome.result.completed  # both hover face to face for good
    assert outcome.result.collision_free
    speeds = [np.linalg.norm(v.result.velocities[-1]) for v in outcome.vehicles]
    assert max(speeds) < 0.01


def test_the_stall_rule_turns_two_deadlocked_vehicles_right_and_both_complete() -> None:
    # The deadlock above, with the stall rule acting after 3 s of standing: both stand face
    # to face on the x axis, each turns to its right (f x z) and they pass.
    data = swap_scenario(2)
    data["fleet"].update(right_hand_rule=False, stall_after_s=3.0)
    data["simulation"] = {"max_time": 40.0}
    outcome = run_fleet_scenario(scenario_from_dict(data))
    r = outcome.result
    assert r.completed, r.stop_reason
    assert _min_distance(outcome) >= 1.0
    assert [i for i, _, _ in r.detours] == [0, 1] and r.detours[0][1] == r.detours[1][1]
    for i, t, via in r.detours:
        v = outcome.vehicles[i].result
        k = int(np.searchsorted(v.times, t))
        here, goal = v.positions[k], outcome.vehicles[i].mission.waypoints[-1]
        f = (goal - here)[:2] / np.linalg.norm((goal - here)[:2])
        right = np.array([f[1], -f[0], 0.0])  # f x z, by hand
        np.testing.assert_allclose(via, here + 2.5 * 1.0 / 2 * right, atol=1e-12)
    # The log counts the vehicles' own two waypoints, the detour not among them.
    assert [v.summary.waypoints_reached for v in outcome.vehicles] == [2, 2]
    assert outcome.summary()["fleet"]["stall_detours"] == 2
    # Each step's CPU time is its own thread's: no more than the wall time around it, but
    # for the kernel's CPU accounting (measured up to 17 us over), and most of it (a step
    # preempted is one in twenty on a loaded machine, not half of them).
    cpu, wall = r.agent_step_cpu_times, r.agent_step_times
    assert cpu.shape == wall.shape and np.all(cpu > 0.0) and np.all(cpu <= wall + 1e-4)
    assert np.median(cpu) >= 0.5 * np.median(wall)


def test_a_detour_needs_another_vehicle_near_and_room_in_the_environment() -> None:
    env = EnvironmentBox(np.array([-20.0, -20.0, 0.0]), np.array([20.0, 20.0, 10.0]))
    rule = StallRule(1.0, env)
    here, goal = np.array([0.0, 0.0, 5.0]), np.array([10.0, 0.0, 5.0])
    near, far = np.array([[1.2, 0.0, 5.0]]), np.array([[3.1, 0.0, 5.0]])
    np.testing.assert_allclose(rule.detour(here, goal, near), [0.0, -1.25, 5.0])
    assert rule.detour(here, goal, far) is None  # beyond 3 w
    assert rule.detour(here, np.array([0.0, 0.0, 9.0]), near) is None  # no horizontal way
    walled = StallRule(1.0, EnvironmentBox(np.array([-20.0, -1.0, 0.0]), np.array([20, 20, 10])))
    assert walled.detour(here, goal, near) is None  # 1.25 m right is beyond the wall
    mission = Mission(np.array([[0.0, 0, 5], [5, 0, 5], [10, 0, 5]]), 2.0, 0.5)
    flown = detour_mission(mission, 1, here + np.array([1.0, 0, 0]), np.array([1.0, -1.25, 5.0]))
    np.testing.assert_array_equal(flown.waypoints[2:], mission.waypoints[1:])
    assert [original_target(1, k) for k in range(4)] == [1, 1, 1, 2]


@pytest.mark.parametrize("n", [2, 8, pytest.param(16, marks=pytest.mark.slow)])
def test_the_point_mass_swap_completes_and_never_comes_closer_than_the_separation(n: int) -> None:
    outcome = _swap(n)
    assert outcome.result.completed, outcome.result.stop_reason  # type: ignore[attr-defined]
    assert _min_distance(outcome) >= 1.0
    assert outcome.result.separation.min_separation_m >= 1.0  # type: ignore[attr-defined]
    assert outcome.passed  # type: ignore[attr-defined]


def test_a_swap_with_delayed_plans_completes_clear_with_the_delay_margin() -> None:
    # Plans every 0.2 s, 0.1 s late: tau = 0.2 s, e = D_u tau^2 / 2 = 0.45 m, D_u the
    # diameter of the default tilt pyramid (35 deg, 2 to 19.81 N, 1 kg): the diagonal of
    # its top square, 2 F_hi sin(35 deg) (F_z = F_hi cos phi, half-width F_z tan phi/sqrt 2).
    span = 2.0 * 19.81 * math.sin(math.radians(35.0))
    outcome = _swap(4, communication_period_s=0.2, communication_delay_s=0.1)
    assert outcome.split.delay_margin_m == pytest.approx(0.5 * span * 0.04)  # type: ignore[attr-defined]
    assert outcome.result.completed  # type: ignore[attr-defined]
    assert _min_distance(outcome) >= 1.0


@pytest.mark.slow
def test_the_quadrotor_swap_of_four_completes_clear_of_each_other() -> None:
    data = swap_scenario(4, plant="quadrotor")
    outcome = run_fleet_scenario(scenario_from_dict(data))
    assert {v.result.plant for v in outcome.vehicles} == {"quadrotor"}
    assert outcome.result.completed, outcome.result.stop_reason
    assert _min_distance(outcome) >= 1.0


def test_one_vehicle_in_vehicles_flies_exactly_as_the_scenario_without_them() -> None:
    # A planned route and separating avoidance: the fleet's path, with a single vehicle.
    data = swap_scenario(2)
    del data["fleet"]
    data["vehicles"] = data["vehicles"][:1]
    plain = {k: v for k, v in data.items() if k != "vehicles"}
    plain["mission"] = data["vehicles"][0]["mission"]
    alone = run_fleet_scenario(scenario_from_dict(data)).vehicles[0].result
    today = run_scenario(scenario_from_dict(plain)).result
    for name in ("positions", "velocities", "accelerations", "path_positions", "predictions"):
        np.testing.assert_array_equal(getattr(alone, name), getattr(today, name))
    assert alone.exit_status is today.exit_status


def test_a_scenario_without_vehicles_writes_no_fleet_sections() -> None:
    text = load_scenario("thesis-a1").to_yaml()
    assert "vehicles" not in text and "fleet" not in text


# --- bad input ----------------------------------------------------------------------------


def test_two_vehicles_with_one_name_are_refused_with_the_item_and_the_reason() -> None:
    data = swap_scenario(3)
    data["vehicles"][2]["name"] = data["vehicles"][0]["name"]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.problems[0][:2] == ("vehicles.2.name", "agent-00")
    assert "vehicles 0 and 2 have one name" in info.value.problems[0][2]
    report = check_fleet(scenario_from_dict(data, build=False))
    assert [(f.code.value, f.item) for f in report.errors] == [
        ("vehicle-name-repeated", "vehicles.2.name")
    ]


def test_vehicles_starting_closer_than_the_separation_are_refused() -> None:
    data = swap_scenario(3)
    data["fleet"]["separation_m"] = 3.0
    data["vehicles"][1]["mission"]["waypoints"][0] = [9.0, 1.0, 5.0]  # 1.41 m from agent-00
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    field, _, reason = info.value.problems[0]
    assert field == "vehicles.1.mission.waypoints.0"
    assert "starts 1.41 m from vehicle 0 (agent-00), closer than fleet.separation_m = 3 m" in reason
    codes = {f.code.value for f in check_fleet(scenario_from_dict(data, build=False)).errors}
    assert codes == {"vehicles-too-close"}


@pytest.mark.parametrize(
    ("after", "reason"),
    [(0.5, "greater than or equal to 1"), (7200.0, "less than or equal to 3600")],
)
def test_a_stall_time_out_of_range_is_refused_naming_the_field(after: float, reason: str) -> None:
    data = swap_scenario(2)
    data["fleet"]["stall_after_s"] = after
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.problems[0][:2] == ("fleet.stall_after_s", after)
    assert reason in info.value.problems[0][2]


def test_a_fleet_section_without_vehicles_is_refused() -> None:
    data = load_scenario("thesis-a1").model_dump(mode="json")
    data["fleet"] = {"separation_m": 1.0}
    with pytest.raises(ScenarioError, match="a fleet section needs vehicles"):
        scenario_from_dict(data)


# --- the command line ---------------------------------------------------------------------


def test_the_corridor_flows_keep_right_in_order_and_all_complete() -> None:
    data = corridor_scenario(8)
    starts = np.array([v["mission"]["waypoints"][0] for v in data["vehicles"]])
    goals = np.array([v["mission"]["waypoints"][1] for v in data["vehicles"]])
    east = goals[:, 0] > starts[:, 0]
    assert east.sum() == 4 and np.all(starts[east, 1] < 0) and np.all(starts[~east, 1] > 0)
    np.testing.assert_array_equal(starts[:, 1:], goals[:, 1:])  # along its lane
    for flow in (east, ~east):  # one shift for the whole block: its order is kept
        assert len(set(np.round(goals[flow, 0] - starts[flow, 0], 9))) == 1
    outcome = run_fleet_scenario(scenario_from_dict(data))
    assert outcome.result.completed, outcome.result.stop_reason
    assert _min_distance(outcome) >= 1.0
    # 100 a flow in 2 lanes: 50 rows 1.5 m apart leave no room to move along 30 m.
    with pytest.raises(ConfigError) as info:
        corridor_scenario(200)
    assert (info.value.field, info.value.value) == ("--agents", 200)
    assert "50 rows of 2 lanes do not fit a 30 m corridor" in str(info.value)


def test_generate_writes_a_swap_that_loads_and_refuses_a_circle_too_small(tmp_path: object) -> None:
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from waypoint_mpc.cli import app

    out = Path(str(tmp_path)) / "swap.yaml"
    runner = CliRunner()
    done = runner.invoke(app, ["generate", "swap", "--agents", "6", "--out", str(out)])
    assert done.exit_code == 0, done.output
    scenario = load_scenario(str(out))
    assert [v.name for v in scenario.vehicles or ()] == [f"agent-{i:02d}" for i in range(6)]
    # 6 agents 1 m apart need a radius of 1 m; 0.8 m is refused, naming the option.
    small = runner.invoke(app, ["generate", "swap", "--agents", "6", "--radius", "0.8"])
    assert small.exit_code == 2
    message = " ".join(small.output.split())  # the console wraps long lines
    assert (
        "--radius = 0.8: neighbours would start 0.8 m apart, closer than the separation" in message
    )
    # check on a fleet with one name twice: exit 1 and the finding's code and item.
    data = swap_scenario(3)
    data["vehicles"][1]["name"] = "agent-00"
    bad = Path(str(tmp_path)) / "bad.yaml"
    bad.write_text(json.dumps(data))
    checked = runner.invoke(app, ["check", str(bad), "--json"])
    assert checked.exit_code == 1
    finding = json.loads(checked.output)["findings"][0]
    assert (finding["code"], finding["item"]) == ("vehicle-name-repeated", "vehicles.1.name")


def test_a_generated_swap_checks_clean_and_vehicles_exactly_the_separation_apart_may_start() -> (
    None
):
    # The close non-triggers of the fleet's codes: distinct names, starts exactly s apart.
    data = swap_scenario(8)
    assert check_fleet(scenario_from_dict(data, build=False)).findings == ()
    data["vehicles"][1]["mission"]["waypoints"][0] = [10.0, 1.0, 5.0]  # 1 m from agent-00
    codes = {f.code.value for f in check_fleet(scenario_from_dict(data, build=False)).findings}
    assert "vehicles-too-close" not in codes


def test_a_vehicle_that_cannot_separate_is_refused() -> None:
    data = swap_scenario(2)
    data["vehicles"][1]["controller"] = {"avoidance": "face"}
    report = check_fleet(scenario_from_dict(data, build=False))
    assert [(f.code.value, f.item) for f in report.errors] == [
        ("fleet-invalid", "vehicles.1.controller.avoidance")
    ]
    data["vehicles"][1]["controller"] = {"horizon": 0}
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert info.value.problems[0][0] == "vehicles.1.controller.horizon"


# --- moving obstacles in a fleet ----------------------------------------------------------------


MOVING_BOX = {"box": {"min": [-0.5, -0.5, -0.5], "max": [0.5, 0.5, 0.5]}}


def test_a_moving_obstacle_starting_on_any_vehicle_is_refused() -> None:
    data = swap_scenario(3)
    start = data["vehicles"][2]["mission"]["waypoints"][0]
    data["moving_obstacles"] = [
        {"shape": MOVING_BOX, "constant_velocity": {"start": start, "velocity": [0, 0, 0.5]}}
    ]
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert info.value.field == "vehicles.2: moving_obstacles.0"
    report = check_fleet(scenario_from_dict(data, build=False))
    assert [(f.code.value, f.item) for f in report.errors] == [
        ("moving-obstacle-at-start", "vehicles.2 (agent-02): moving_obstacles.0")
    ]


@pytest.fixture(scope="module")
def moving_fleet() -> object:
    # A box crossing both legs at 0.5 m/s, at the height the swap flies; each vehicle is
    # told its pose and velocity every step, before the other vehicle's cube.
    data = swap_scenario(2)
    data["moving_obstacles"] = [
        {
            "shape": MOVING_BOX,
            "constant_velocity": {"start": [4.0, -6.0, 5.0], "velocity": [0, 0.5, 0]},
        }
    ]
    return run_fleet_scenario(scenario_from_dict(data))


def test_a_fleet_avoids_a_moving_obstacle_and_each_other(moving_fleet: object) -> None:
    outcome = moving_fleet
    assert outcome.result.completed  # type: ignore[attr-defined]
    assert _min_distance(outcome) >= 1.0
    each = [v.summary.to_dict()["moving_obstacles"] for v in outcome.vehicles]  # type: ignore[attr-defined]
    for moving in each:
        assert moving["collisions"] == 0 and moving["min_clearance_m"] > 0.0
    totals = outcome.summary()["fleet"]["moving_obstacles"]  # type: ignore[attr-defined]
    assert totals == {
        "min_clearance_m": min(m["min_clearance_m"] for m in each),
        "collisions": 0,
        "could_not_escape": 0,
        "vehicles_collided": 0,
    }


def test_the_fleet_figure_draws_the_moving_obstacle_swept_and_at_four_times(
    moving_fleet: object, tmp_path: object
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from waypoint_mpc.reports import fleet_figure as ff

    outcome = moving_fleet
    shown: list[object] = []
    saved = plt.Figure.savefig
    try:  # keep the figure to read its artists back
        plt.Figure.savefig = lambda fig, *a, **k: shown.append(fig)  # type: ignore[method-assign]
        ff.fleet_figure(outcome, tmp_path / "run.png")  # type: ignore[arg-type, operator]
    finally:
        plt.Figure.savefig = saved  # type: ignore[method-assign]
    top = shown[0].axes[0]  # type: ignore[attr-defined]
    lines = {line.get_label(): line for line in top.get_lines()}
    # The swept path: the box's centre (4, -6 + 0.5 t), by hand, at the flight's samples.
    times = outcome.vehicles[0].result.path_times  # type: ignore[attr-defined]
    swept = lines["moving obstacles' paths"].get_xydata()
    np.testing.assert_allclose(swept, np.column_stack([np.full_like(times, 4.0), -6 + 0.5 * times]))
    # Four footprints: the 1 m square about the centre at 0, 1/3, 2/3 and the whole flight.
    end = float(times[-1])
    for k, t in enumerate(np.linspace(0.0, end, 4)):
        ring = lines[f"moving obstacles at t = {t:.1f} s"].get_xydata()
        assert ring.shape == (5, 2)  # a closed square
        np.testing.assert_allclose(ring.min(axis=0), [3.5, -6.5 + 0.5 * t], atol=1e-9)
        np.testing.assert_allclose(ring.max(axis=0), [4.5, -5.5 + 0.5 * t], atol=1e-9)
        assert lines[f"moving obstacles at t = {t:.1f} s"].get_color() == ff.SNAPSHOT_SHADES[k]
    plt.close("all")


def test_the_fleet_page_outlines_the_moving_obstacle_in_every_frame(moving_fleet: object) -> None:
    pytest.importorskip("plotly")
    from waypoint_mpc.reports.animation import animated_tracks_figure
    from waypoint_mpc.reports.fleet_folder import fleet_tracks

    tracks = fleet_tracks(moving_fleet)  # type: ignore[arg-type]
    fig = animated_tracks_figure(tracks, max_frames=7)  # each frame is built alike
    box = next(t for t in tracks if t.shape is not None)
    assert [t.name for t in tracks if t.shape is not None] == [box.name]
    for frame in (fig.frames[0], fig.frames[len(fig.frames) // 2], fig.frames[-1]):
        markers, outline = frame.data
        t = float(frame.name) * box.times[-1] / (len(fig.frames) - 1)
        centre = np.array([4.0, -6.0 + 0.5 * t, 5.0])  # by hand
        here = np.column_stack([markers.x, markers.y, markers.z])
        np.testing.assert_allclose(here[[t.name for t in tracks].index(box.name)], centre)
        xyz = np.column_stack([outline.x, outline.y, outline.z]).astype(float)
        xyz = xyz[~np.isnan(xyz).any(axis=1)]
        np.testing.assert_allclose(xyz.min(axis=0), centre - 0.5, atol=1e-9)
        np.testing.assert_allclose(xyz.max(axis=0), centre + 0.5, atol=1e-9)


def test_the_shipped_obstacle_speed_sweep_pairs_its_speeds_on_generated_fleets() -> None:
    from importlib import resources

    import yaml

    from waypoint_mpc.experiments.sweeps.plan import load_plan
    from waypoint_mpc.scenarios.fleet_generators import random_fleet_scenario

    plan = load_plan("moving-speed", check=False)
    assert len(plan.runs) == 4 * 25 + 12  # the single part's grid x repeats, 12 fleets
    single = [r for r in plan.runs if r.part == "single"]
    assert len({r.seed for r in single}) == 25  # paired: one world per repeat at every speed
    # Each fleet base is what `generate random --agents 8 --moving 8 --seed S
    # --moving-speed F` writes, and the speeds differ only along the same paths.
    folder = resources.files("waypoint_mpc.experiments") / "specs" / "fleet"
    shipped = yaml.safe_load((folder / "random-8-seed1-v1.5.yaml").read_text())
    assert shipped == yaml.safe_load(
        yaml.safe_dump(random_fleet_scenario(8, seed=1, moving=8, moving_speed=1.5))
    )
    slow = yaml.safe_load((folder / "random-8-seed1-v0.25.yaml").read_text())
    assert [o.get("orbit", {}).get("radius") for o in slow["moving_obstacles"]] == [
        o.get("orbit", {}).get("radius") for o in shipped["moving_obstacles"]
    ]
