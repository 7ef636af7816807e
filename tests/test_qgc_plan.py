"""QGroundControl .plan files: what is read (frames, commands, geofence), what is refused or
warned about (naming the item), what is written, and round trips."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.missions.geodetic import GeodeticOrigin, geodetic_to_enu
from waypoint_mpc.missions.input_files import read_input
from waypoint_mpc.missions.mission_export import export_route
from waypoint_mpc.missions.mission_import import import_mission
from waypoint_mpc.missions.qgc_plan import parse_plan
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.routes import flight_plan
from waypoint_mpc.scenarios.sections import PlanningSpec

HOME = [47.3977419, 8.545594, 488.0]
A, F = 6378137.0, 1 / 298.257223563
E2 = F * (2 - F)


def closed_form_enu(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    """Small-offset ENU from the radii of curvature at the home (independent of pymap3d);
    good to ~1e-4 relative over ~100 m."""
    s = math.sin(math.radians(HOME[0]))
    m = A * (1 - E2) / (1 - E2 * s * s) ** 1.5
    n = A / math.sqrt(1 - E2 * s * s)
    east = math.radians(lon - HOME[1]) * n * math.cos(math.radians(HOME[0]))
    north = math.radians(lat - HOME[0]) * m
    return east, north, alt


def item(command: int, frame: int, params: list[Any], **extra: Any) -> dict[str, Any]:
    out = {"autoContinue": True, "command": command, "frame": frame, "params": params}
    out.update(type="SimpleItem", **extra)
    return out


def waypoint(lat: float, lon: float, alt: float | None, frame: int = 3, hold: float = 0):
    return item(16, frame, [hold, 0, 0, None, lat, lon, alt], Altitude=alt, AltitudeMode=1)


def plan(items: list[dict[str, Any]], **mission: Any) -> dict[str, Any]:
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": 12,
            "hoverSpeed": 4,
            "items": items,
            "plannedHomePosition": HOME,
            "vehicleType": 2,
            "version": 2,
            **mission,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write(tmp_path: Path, data: Any, name: str = "m.plan") -> str:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data, indent=4))
    return str(path)


def refused(path: str) -> tuple[str, str]:
    with pytest.raises(ScenarioError) as info:
        import_mission(path)
    return info.value.field, str(info.value)


NORTH = HOME[0] + 0.0003  # ~33 m north
EAST = HOME[1] + 0.0004  # ~30 m east


# --- the shipped example --------------------------------------------------------------------


def test_the_shipped_plan_is_read_as_qgroundcontrol_wrote_it() -> None:
    text, _ = read_input("example:block.plan")
    contents = parse_plan(text)
    assert contents.origin == GeodeticOrigin(*HOME)
    assert contents.hover_speed == 3.0
    assert [i.command for i in contents.items] == [22, 16, 2000, 16, 195, 19, 16, 178, 21]
    assert [z.inclusion for z in contents.fence] == [True, False]


def test_the_shipped_plan_imports_to_hand_derived_enu_waypoints() -> None:
    text, _ = read_input("example:block.plan")
    raw = json.loads(text)["mission"]["items"]
    result = import_mission("example:block.plan", "example:block.geojson")
    s = result.scenario
    w = np.array(s.mission.waypoints)
    assert np.allclose(w[0], [0, 0, 1]) and np.allclose(w[-1], [0, 0, 1])  # start, landing
    assert np.allclose(w[1], [0, 0, 10], atol=1e-6)  # take-off, 10 m relative
    lat, lon = raw[1]["params"][4:6]
    assert np.allclose(w[2], closed_form_enu(lat, lon, 28.0), atol=5e-3)
    lat, lon, amsl = raw[3]["params"][4:7]
    assert raw[3]["frame"] == 0 and amsl == 507  # AMSL: 19 m above the 488 m home
    assert np.allclose(w[3], closed_form_enu(lat, lon, 19.0), atol=5e-3)
    assert s.mission.speed == 3.0
    assert s.mission.holds_s == [0, 0, 2, 0, 3, 0, 0]  # waypoint hold 2 s, loiter 3 s
    assert s.mission.leg_speeds == [None, None, None, None, None, 2.0]
    # The region of interest (the courtyard, x 24, y 54) seen from waypoint 4 (50, 30).
    assert s.mission.heading_deg == pytest.approx(math.degrees(math.atan2(24, -26)), abs=1e-3)
    assert s.geodetic_origin is not None and s.geodetic_origin.lat == HOME[0]
    assert any("mission.items.2" in w and "IMAGE_START_CAPTURE" in w for w in result.warnings)
    assert s.planning.enabled


def test_the_geofence_bounds_the_environment_and_excludes_its_zone() -> None:
    s = import_mission("example:block.plan").scenario
    assert np.allclose(s.environment.min, [-15, -15, 0], atol=1e-3)
    assert np.allclose(s.environment.max[:2], [90, 85], atol=1e-3)
    assert s.environment.max[2] == pytest.approx(28 + 10, abs=1e-3)  # highest waypoint + 10
    (zone,) = s.obstacles
    assert zone.name == "fence-polygons-1"
    v = np.array(zone.vertices)
    assert np.allclose(v.min(axis=0), [80, 40, 0], atol=1e-3)
    assert np.allclose(v.max(axis=0), [86, 50, s.environment.max[2]], atol=1e-3)


# --- frames, commands, altitudes ----------------------------------------------------------


def test_relative_and_amsl_frames_give_the_same_point(tmp_path: Path) -> None:
    rel = import_mission(write(tmp_path, plan([waypoint(NORTH, EAST, 20)]), "a.plan"))
    amsl = import_mission(write(tmp_path, plan([waypoint(NORTH, EAST, 508, frame=0)]), "b.plan"))
    assert np.allclose(rel.scenario.mission.waypoints, amsl.scenario.mission.waypoints)
    assert np.allclose(
        rel.scenario.mission.waypoints[1], closed_form_enu(NORTH, EAST, 20), atol=5e-3
    )


def test_takeoff_and_land_at_the_current_position(tmp_path: Path) -> None:
    items = [
        item(22, 3, [0, 0, 0, None, 0, 0, 15]),  # 0/0: here
        waypoint(NORTH, EAST, 15),
        item(21, 3, [0, 0, 0, None, None, None, 0]),  # null: here
    ]
    w = np.array(import_mission(write(tmp_path, plan(items))).scenario.mission.waypoints)
    assert np.allclose(w[1], [0, 0, 15], atol=1e-6)
    assert np.allclose(w[3, :2], w[2, :2]) and w[3, 2] == 1.0


def test_return_to_launch_flies_home_and_skips_what_follows(tmp_path: Path) -> None:
    items = [waypoint(NORTH, EAST, 12), item(20, 2, [0] * 7), waypoint(NORTH, HOME[1], 12)]
    result = import_mission(write(tmp_path, plan(items)))
    w = np.array(result.scenario.mission.waypoints)
    assert np.allclose(w[-2], [0, 0, w[1, 2]]) and np.allclose(w[-1], [0, 0, 1])
    assert len(w) == 4
    assert any("mission.items.2" in line and "never flown" in line for line in result.warnings)


def test_speed_changes_apply_to_the_following_legs(tmp_path: Path) -> None:
    items = [
        waypoint(NORTH, HOME[1], 10),
        item(178, 2, [1, 2.5, -1, 0, 0, 0, 0]),
        waypoint(NORTH, EAST, 10),
        waypoint(HOME[0], EAST, 10),
        item(178, 2, [1, -2, -1, 0, 0, 0, 0]),  # back to the mission speed
        waypoint(HOME[0] + 0.0001, HOME[1] + 0.0001, 10),
        item(178, 2, [2, 1.0, -1, 0, 0, 0, 0]),  # a climb speed: ignored
    ]
    result = import_mission(write(tmp_path, plan(items)))
    assert result.scenario.mission.speed == 4.0  # hoverSpeed
    assert result.scenario.mission.leg_speeds == [None, 2.5, 2.5, None]
    assert any("mission.items.6" in line and "climb" in line for line in result.warnings)


def test_speed_option_overrides_the_hover_speed(tmp_path: Path) -> None:
    path = write(tmp_path, plan([waypoint(NORTH, EAST, 10)]))
    assert import_mission(path, speed=2.0).scenario.mission.speed == 2.0


def test_yaw_sets_the_heading_and_a_different_one_warns(tmp_path: Path) -> None:
    first = waypoint(NORTH, EAST, 10)
    first["params"][3] = 0.0  # facing north: ENU heading 90 deg
    second = waypoint(HOME[0], EAST, 10)
    second["params"][3] = 180.0
    result = import_mission(write(tmp_path, plan([first, second])))
    assert result.scenario.mission.heading_deg == pytest.approx(90.0)
    assert any("mission.items.1" in line and "one heading" in line for line in result.warnings)


def test_an_item_at_the_same_place_merges_its_hold(tmp_path: Path) -> None:
    items = [waypoint(NORTH, EAST, 10, hold=1), item(19, 3, [4, 0, 0, 0, 0, 0, 10])]
    s = import_mission(write(tmp_path, plan(items))).scenario
    assert len(s.mission.waypoints) == 2 and s.mission.holds_s == [0, 5]


# --- refusals name the item -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("bad", "field", "words"),
    [
        (waypoint(NORTH, EAST, 10, frame=10), "mission.items.1", "terrain"),
        (waypoint(NORTH, EAST, 10, frame=1), "mission.items.1", "unsupported frame"),
        (waypoint(NORTH, EAST, None), "mission.items.1", "altitude is null"),
        (item(17, 3, [0, 0, 0, 0, NORTH, EAST, 10]), "mission.items.1", "changes the path"),
        (item(177, 2, [1, 3, 0, 0, 0, 0, 0]), "mission.items.1", "DO_JUMP"),
        ({"type": "ComplexItem", "complexItemType": "survey"}, "mission.items.1", "complex"),
        (waypoint(NORTH, EAST, -5), "mission.items.1", "below the ground"),
        (item(178, 2, [1, 0, -1, 0, 0, 0, 0]), "mission.items.1", "speed"),
        (
            {**waypoint(NORTH, EAST, 10), "params": [0, 0, 0, None, NORTH, EAST]},
            "mission.items.1.params",
            "7",
        ),
    ],
)
def test_an_item_that_cannot_be_flown_is_refused_by_its_index(
    tmp_path: Path, bad: dict[str, Any], field: str, words: str
) -> None:
    path = write(tmp_path, plan([waypoint(NORTH, HOME[1], 10), bad]))
    got, message = refused(path)
    assert got == field, message
    assert words in message


def test_a_command_that_does_not_change_the_path_is_skipped_with_a_warning(tmp_path: Path) -> None:
    items = [waypoint(NORTH, EAST, 10), item(206, 2, [5, 0, 1, 0, 0, 0, 0])]
    result = import_mission(write(tmp_path, plan(items)))
    assert len(result.scenario.mission.waypoints) == 2
    assert any("mission.items.1" in w and "DO_SET_CAM_TRIGG_DIST" in w for w in result.warnings)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('{"fileType": "Plan", ', "(file)"),
        ('{"fileType": "Mission"}', "fileType"),
        ('{"fileType": "Plan", "version": 1}', "mission"),
        (
            '{"fileType": "Plan", "version": 1, "mission": {"items": []}}',
            "mission.plannedHomePosition",
        ),
        ("hello", "(file)"),
    ],
)
def test_a_malformed_plan_is_refused(tmp_path: Path, text: str, field: str) -> None:
    got, message = refused(write(tmp_path, text))
    assert got == field, message


def test_a_plan_without_movement_is_refused(tmp_path: Path) -> None:
    got, _ = refused(write(tmp_path, plan([item(206, 2, [5, 0, 1, 0, 0, 0, 0])])))
    assert got == "mission.items"


def test_geofence_polygon_that_intersects_itself_is_refused(tmp_path: Path) -> None:
    data = plan([waypoint(NORTH, EAST, 10)])
    corners = [
        [HOME[0] - 0.001, HOME[1] - 0.001],
        [HOME[0] + 0.001, HOME[1] + 0.001],
        [HOME[0] - 0.001, HOME[1] + 0.001],
        [HOME[0] + 0.001, HOME[1] - 0.001],
    ]
    data["geoFence"]["polygons"] = [{"inclusion": True, "polygon": corners, "version": 1}]
    got, message = refused(write(tmp_path, data))
    assert got == "geoFence.polygons.0.polygon" and "intersect" in message


def test_waypoints_must_keep_to_the_geofence(tmp_path: Path) -> None:
    data = plan([waypoint(NORTH, EAST, 10)])
    box = [
        [HOME[0] - 0.0001, HOME[1] - 0.0001],
        [HOME[0] + 0.0001, HOME[1] - 0.0001],
        [HOME[0] + 0.0001, HOME[1] + 0.0001],
        [HOME[0] - 0.0001, HOME[1] + 0.0001],
    ]
    data["geoFence"]["polygons"] = [{"inclusion": True, "polygon": box, "version": 1}]
    got, message = refused(write(tmp_path, data, "in.plan"))
    assert got == "mission.items.0" and "outside the inclusion geofence" in message
    data["geoFence"]["polygons"] = [{"inclusion": False, "polygon": box, "version": 1}]
    got, message = refused(write(tmp_path, data, "out.plan"))
    assert got == "home" and "exclusion" in message  # the start, 1 m over home, is in it


def test_an_exclusion_circle_becomes_a_prism_around_the_whole_circle(tmp_path: Path) -> None:
    data = plan([waypoint(NORTH, EAST, 10)])
    centre = [HOME[0] - 0.0005, HOME[1] + 0.0005]
    data["geoFence"]["circles"] = [
        {"circle": {"center": centre, "radius": 8.0}, "inclusion": False, "version": 1}
    ]
    (zone,) = import_mission(write(tmp_path, data)).scenario.obstacles
    v = np.array(zone.vertices)
    c = geodetic_to_enu(GeodeticOrigin(*HOME), centre[0], centre[1], HOME[2])[0]
    radii = np.hypot(v[:, 0] - c[0], v[:, 1] - c[1])
    assert radii.min() * math.cos(math.pi / 16) == pytest.approx(8.0, rel=1e-6)
    assert len(v) == 32  # a 16-gon prism


# --- writing and round trips --------------------------------------------------------------


def test_export_writes_a_plan_as_qgroundcontrol_does(tmp_path: Path) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text(import_mission("example:block.plan").scenario.to_yaml())
    text = export_route(str(scenario), "plan").text
    data = json.loads(text)
    assert text.startswith('{\n    "fileType": "Plan",')  # 4 spaces, keys sorted
    assert '"hoverSpeed": 3,' in text  # whole numbers without ".0"
    assert data["version"] == 1 and data["groundStation"] == "QGroundControl"
    mission = data["mission"]
    assert mission["version"] == 2 and mission["plannedHomePosition"] == HOME
    assert mission["globalPlanAltitudeMode"] == 1
    items = mission["items"]
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert items[0]["command"] == 22 and items[-1]["command"] == 21
    for i in items:
        assert i["type"] == "SimpleItem" and len(i["params"]) == 7
        if i["frame"] == 3:
            assert i["AltitudeMode"] == 1 and i["AMSLAltAboveTerrain"] is None
            assert i["Altitude"] == i["params"][6]
    fence = data["geoFence"]["polygons"]
    assert len(fence) == 1 and fence[0]["inclusion"] is True


def effective_speeds(mission: Any) -> list[float]:
    speeds = mission.leg_speeds or [None] * (len(mission.waypoints) - 1)
    return [mission.speed if s is None else s for s in speeds]


@pytest.mark.parametrize("fmt", ["plan", "wpl"])
def test_import_export_import_gives_the_same_mission(tmp_path: Path, fmt: str) -> None:
    imported = import_mission("example:block.plan", "example:block.geojson").scenario
    # Planning off: the route is the waypoints (the planned case is the next test).
    first = imported.model_copy(update={"planning": PlanningSpec(enabled=False)})
    path = tmp_path / "first.yaml"
    path.write_text(first.to_yaml())
    exported = tmp_path / f"again.{'plan' if fmt == 'plan' else 'waypoints'}"
    exported.write_text(export_route(str(path), fmt).text)
    again = import_mission(str(exported), speed=first.mission.speed).scenario
    a, b = np.array(first.mission.waypoints), np.array(again.mission.waypoints)
    assert a.shape == b.shape
    assert np.abs(a - b).max() < 1e-6
    assert again.mission.holds_s == first.mission.holds_s
    assert effective_speeds(again.mission) == pytest.approx(effective_speeds(first.mission))
    assert again.mission.heading_deg == pytest.approx(first.mission.heading_deg, abs=1e-9)
    assert again.geodetic_origin == first.geodetic_origin


def test_a_planned_route_exports_with_its_via_points_and_user_timing(tmp_path: Path) -> None:
    data = json.loads(read_input("example:block.plan")[0])
    first = import_mission("example:block.plan", "example:block.geojson").scenario
    path = tmp_path / "first.yaml"
    path.write_text(first.to_yaml())
    result = export_route(str(path), "plan")
    items = json.loads(result.text)["mission"]["items"]
    positions = [i for i in items if i["command"] in (16, 19, 21, 22)]
    assert len(positions) > len(first.mission.waypoints) - 1  # via-points around buildings
    holds = [i["params"][0] for i in positions]
    assert sorted(h for h in holds if h) == [2, 3]
    speeds = [i["params"][1] for i in items if i["command"] == 178]
    assert speeds == [2]
    assert data["mission"]["hoverSpeed"] == json.loads(result.text)["mission"]["hoverSpeed"]
    # Read back, the route is the waypoints, with the holds at the user waypoints' rows.
    exported = tmp_path / "route.plan"
    exported.write_text(result.text)
    again = import_mission(str(exported)).scenario
    route = flight_plan(first)
    assert np.abs(np.array(again.mission.waypoints) - route.waypoints).max() < 1e-6
    holds = np.zeros(len(route.waypoints))
    holds[route.user_index] = first.mission.holds_s
    assert again.mission.holds_s == holds.tolist()


def test_export_needs_an_origin_for_a_scenario_that_was_not_imported() -> None:
    with pytest.raises(Exception) as info:
        export_route("thesis-a1", "plan")
    assert getattr(info.value, "field", None) == "--origin"
    text = export_route("thesis-a1", "plan", GeodeticOrigin(47.0, 8.0, 400.0)).text
    assert json.loads(text)["mission"]["plannedHomePosition"] == [47, 8, 400]
