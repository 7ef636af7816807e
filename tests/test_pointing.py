"""The range sensor's mount (``sensors.range.pointing``, docs/unknown.md §1): the pitched
pattern against rotations built by hand, a box above a steep climb seen at its closed-form
range by the pointed mount and missed by the level one, the gimbal's limits, and flights
on legs steeper than the sensor's vertical field of view: a floating box over a 40 deg
climb (the level mount collides, the pointed one is clean, both plants) and the dead-end
corridor of tests/test_unknown_braking.py tilted 40 deg up (the braking rule stalls at
take-off with the level mount, and with the pointed one stops before the unseen wall)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mapping.pointing import (
    Gimbal,
    SensorMount,
    SensorPointing,
    aim_angles,
    point_beams,
    pointing_matrix,
)
from waypoint_mpc.mapping.range_sensors import RangePreset, RangeSensor, preset_model
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.raycast import RayCaster

CLIMB = math.radians(40.0)


def rot_z(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def rot_y(a: float) -> np.ndarray:  # right-handed about +y: +z turns toward +x
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def test_pitched_pattern_matches_rotations_built_by_hand() -> None:
    local = preset_model(RangePreset.VELODYNE_VLP16).thinned(2.0).directions()
    rng = np.random.default_rng(3)
    for yaw, pitch in [(0.0, CLIMB), (2.5, -1.2), *rng.uniform(-1.5, 1.5, (4, 2))]:
        # Pitching the nose up by `pitch` is a turn of -pitch about +y, then the yaw.
        expected = local @ (rot_z(yaw) @ rot_y(-pitch)).T
        world = np.empty_like(local)
        point_beams(local, pointing_matrix(yaw, pitch), world)
        np.testing.assert_allclose(world, expected, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(world, axis=1), 1.0, atol=1e-14)
    # Closed form: the channel at elevation e, azimuth 0, pitched by p and yawed by y, points
    # at elevation e + p in the vertical plane of azimuth y.
    e, p, y = math.radians(-7.0), math.radians(35.0), math.radians(120.0)
    beam = np.array([[math.cos(e), 0.0, math.sin(e)]])
    out = np.empty_like(beam)
    point_beams(beam, pointing_matrix(y, p), out)
    c = math.cos(e + p)
    np.testing.assert_allclose(
        out[0], [c * math.cos(y), c * math.sin(y), math.sin(e + p)], atol=1e-15
    )


def test_aim_angles_turn_the_sensor_axis_onto_the_direction() -> None:
    for d in ([3.0, -4.0, 5.0], [0.0, 0.0, -2.0], [-1.0, 0.0, 0.0]):
        yaw, pitch = aim_angles(np.array(d))
        np.testing.assert_allclose(
            pointing_matrix(yaw, pitch)[:, 0], np.array(d) / np.linalg.norm(d), atol=1e-15
        )


def test_a_box_above_a_steep_climb_is_seen_only_by_the_pointed_mount() -> None:
    # The sensor at the origin, the leg climbing 40 deg along +x; a floating box whose
    # underside (z = 8 m) the leg meets, 4 m long in x around the leg's crossing.
    h = 8.0
    x0 = h / math.tan(CLIMB)
    box = Polytope.from_box([x0 - 2.0, -2.0, h], [x0 + 2.0, 2.0, h + 2.0])
    model = preset_model(RangePreset.VELODYNE_VLP16).thinned(2.0)
    exact = dataclasses.replace(model, range_noise_m=0.0)
    sensor = RangeSensor(exact, RayCaster(ObstacleSet.from_polytopes([box])), seed=0)
    leg = np.array([math.cos(CLIMB), 0.0, math.sin(CLIMB)])
    gimbal = Gimbal(SensorMount(SensorPointing.ALONG_PATH))
    gimbal.steer(0.0, np.zeros(3), 10.0 * leg)  # at rest: it looks up the leg
    assert gimbal.pitch == pytest.approx(CLIMB, abs=1e-15) and gimbal.yaw == 0.0
    pointed = sensor.scan_pointed(np.zeros(3), gimbal.rotation())
    # The channels at +-1 deg and azimuth 0 (rows 8 and 7 of 16, column 0) now climb at
    # 41 and 39 deg and meet the underside at h / sin(elevation).
    for row, elevation in ((8, CLIMB + math.radians(1.0)), (7, CLIMB - math.radians(1.0))):
        assert pointed.ranges[row * model.columns] == pytest.approx(
            h / math.sin(elevation), rel=1e-12
        )
    level = sensor.scan(np.zeros(3), 0.0)  # its top channel, 15 deg, passes below the box
    assert np.isfinite(pointed.ranges).sum() > 10 and not np.isfinite(level.ranges).any()


def test_the_gimbal_slews_within_its_rate_and_pitch_range() -> None:
    gimbal = Gimbal(SensorMount(SensorPointing.ALONG_PATH, pitch_limit_deg=30.0))
    up_the_leg = np.array([math.cos(CLIMB), 0.0, math.sin(CLIMB)])
    gimbal.steer(0.0, np.zeros(3), up_the_leg)
    assert gimbal.pitch == pytest.approx(math.radians(30.0))  # held at its pitch limit
    # Slower than 0.5 m/s it aims at the waypoint, faster along the velocity: here the
    # velocity points back (-x); the yaw turns 180 deg/s x 0.5 s = 90 deg toward it (the
    # short way round is either; equal errors turn positive), the pitch by as much at most.
    gimbal.steer(0.5, np.array([-0.4, 0.0, 0.0]), up_the_leg)
    assert gimbal.yaw == 0.0
    gimbal.steer(1.0, np.array([-0.6, 0.0, 0.0]), up_the_leg)
    assert abs(gimbal.yaw) == pytest.approx(math.pi / 2) and gimbal.pitch == 0.0
    gimbal.steer(1.5, np.array([-0.6, 0.0, 0.0]), up_the_leg)
    assert abs(gimbal.yaw) == pytest.approx(math.pi)
    # The yaw turns the short way: from 180 deg to -170 deg is 10 deg, not 350.
    gimbal.steer(1.6, np.array([-1.0, -math.tan(math.radians(10.0)), 0.0]), up_the_leg)
    assert gimbal.yaw == pytest.approx(math.radians(-170.0))


STEEP_YAML = """\
name: steep-climb
plant: %s
mission:
  speed: 3.0
  detection_radius: 0.5
  waypoints: [[0, 0, 1], [9.19, 0, 8.71]]
environment: {min: [-2, -6, 0], max: [14, 6, 12]}
obstacles:
  - name: floating
    box: {min: [4.5, -2, 5], max: [6.5, 2, 7]}
sensors:
  range: {preset: velodyne-vlp16, max_range_m: 30, pointing: %s}
map: {mode: unknown}
simulation: {max_time: 20}
"""


@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_a_box_over_a_steep_climb_is_flown_round_only_when_pointed(
    tmp_path: Path, plant: str
) -> None:
    # A 40 deg climb of 12 m into a floating box: the level VLP-16 (+-15 deg) first sees
    # the box's far lower edge about 1 m before entering it, at 3 m/s too late to stop;
    # the pointed one sees it from the start, and the replanned route goes round it.
    outcomes = {}
    for pointing in ("level", "along_path"):
        path = tmp_path / f"{pointing}.yaml"
        path.write_text(STEEP_YAML % (plant, pointing))
        outcomes[pointing] = run_scenario(load_scenario(str(path))).summary
    assert outcomes["level"].collided
    pointed = outcomes["along_path"]
    assert pointed.passed and not pointed.collided, pointed.verdict
    assert pointed.waypoints_reached == 2


def _tilted_box(lo: list[float], hi: list[float], origin: np.ndarray) -> list[list[float]]:
    """The corners of the box [lo, hi] of the corridor's frame (u along it, v across, w
    up from it), the corridor climbing 40 deg along +x from ``origin``."""
    u = np.array([math.cos(CLIMB), 0.0, math.sin(CLIMB)])
    v = np.array([0.0, 1.0, 0.0])
    w = np.cross(u, v)
    corners = [
        origin + a * u + b * v + c * w
        for a in (lo[0], hi[0])
        for b in (lo[1], hi[1])
        for c in (lo[2], hi[2])
    ]
    return [[round(float(x), 9) for x in corner] for corner in corners]


WALL_U = 10.0


def tilted_dead_end(speed: float, pointing: str) -> str:
    """The dead-end corridor of tests/test_unknown_braking.py, 4 m wide and 3 m tall,
    climbing 40 deg, its end wall 10 m along it; a depth camera of 5 m range (+-29 deg
    vertical: the leg is outside it when level)."""
    o = np.array([2.0, 0.0, 3.0])
    walls = {
        "left": ([-1, 2, -2.5], [14, 3, 2.5]),
        "right": ([-1, -3, -2.5], [14, -2, 2.5]),
        "floor": ([-1, -3, -2.5], [14, 3, -1.5]),
        "ceiling": ([-1, -3, 1.5], [14, 3, 2.5]),
        "end": ([WALL_U, -2, -1.5], [WALL_U + 1, 2, 1.5]),
    }
    obstacles = "".join(
        f"  - name: {name}\n    vertices: {_tilted_box(lo, hi, o)}\n"
        for name, (lo, hi) in walls.items()
    )
    goal = o + 14.0 * np.array([math.cos(CLIMB), 0.0, math.sin(CLIMB)])
    return f"""\
name: tilted-dead-end
plant: point-mass
planning: {{enabled: false}}
mission:
  speed: {speed}
  detection_radius: 0.5
  waypoints: [[2, 0, 3], {[round(float(x), 6) for x in goal]}]
environment: {{min: [-2, -5, 0], max: [16, 5, 16]}}
obstacles:
{obstacles}sensors:
  range: {{preset: realsense-d435, columns: 48, rows: 32, max_range_m: 5, pointing: {pointing}}}
map: {{mode: unknown, unknown_space: occupied_beyond_range, replan: false}}
simulation: {{max_time: 10}}
"""


@pytest.mark.parametrize(
    ("speed", "pointing"), [(3.0, "along_path"), (6.0, "along_path"), (3.0, "level")]
)
def test_a_steep_dead_end_is_stopped_before_and_no_longer_stalls(
    tmp_path: Path, speed: float, pointing: str
) -> None:
    path = tmp_path / "tilted.yaml"
    path.write_text(tilted_dead_end(speed, pointing))
    outcome = run_scenario(load_scenario(str(path)))
    assert not outcome.summary.collided
    u = np.array([math.cos(CLIMB), 0.0, math.sin(CLIMB)])
    along = (outcome.result.positions - np.array([2.0, 0.0, 3.0])) @ u
    assert float(along.max()) < WALL_U  # never reached the end wall's face
    if pointing == "level":  # the known-free run up the leg never grows: it stalls
        assert float(along.max()) < 1.0
    else:  # it flew up the corridor and was held in front of the wall to the end
        last = outcome.result.times >= outcome.result.times[-1] - 2.0
        assert float(along[last].min()) > WALL_U - 5.0


@pytest.mark.parametrize(
    ("override", "field", "reason"),
    [
        ("sensors.range.pointing=up", "sensors.range.pointing", "along_path"),
        (
            "sensors.range.gimbal_pitch_limit_deg=0",
            "sensors.range.gimbal_pitch_limit_deg",
            "(0, 90]",
        ),
        (
            "sensors.range.gimbal_pitch_limit_deg=120",
            "sensors.range.gimbal_pitch_limit_deg",
            "(0, 90]",
        ),
        ("sensors.range.gimbal_slew_rate_deg_s=0", "sensors.range.gimbal_slew_rate_deg_s", "> 0"),
    ],
)
def test_bad_mount_refused(tmp_path: Path, override: str, field: str, reason: str) -> None:
    path = tmp_path / "steep.yaml"
    path.write_text(STEEP_YAML % ("point-mass", "along_path"))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(str(path), [override])
    assert any(p == field and reason in why for p, _, why in caught.value.problems), (
        caught.value.problems
    )
