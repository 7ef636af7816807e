"""QGC WPL 110 text missions: the header, the 12 tab-separated fields, row 0 as home; what
is written (as QGroundControl writes it) and round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.missions.geodetic import GeodeticOrigin
from waypoint_mpc.missions.mission_export import export_route
from waypoint_mpc.missions.mission_import import import_mission
from waypoint_mpc.missions.wpl import parse_wpl
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.sections import PlanningSpec

HOME = "0\t1\t0\t16\t0\t0\t0\t0\t47.3977419\t8.545594\t488\t1"
MISSION = (
    "\r\n".join(
        [
            "QGC WPL 110",
            HOME,
            "1\t0\t3\t22\t0\t0\t0\tnan\t47.3977419\t8.545594\t12\t1",
            "2\t0\t3\t16\t2.5\t0\t0\tnan\t47.3980419\t8.545594\t12\t1",
            "3\t0\t2\t178\t1\t2\t-1\t0\t0\t0\t0\t1",
            "4\t0\t0\t16\t0\t0\t0\tnan\t47.3980419\t8.545994\t500\t1",
            "5\t0\t3\t21\t0\t0\t0\tnan\t0\t0\t0\t1",
        ]
    )
    + "\r\n"
)


def write(tmp_path: Path, text: str, name: str = "m.waypoints") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_a_wpl_mission_is_read_with_row_0_as_home(tmp_path: Path) -> None:
    home, items, warnings = parse_wpl(MISSION)
    assert home == GeodeticOrigin(47.3977419, 8.545594, 488.0)
    assert [i.command for i in items] == [22, 16, 178, 16, 21]
    assert items[0].params[3] is None  # nan: unset
    assert not warnings
    s = import_mission(write(tmp_path, MISSION), speed=3.0).scenario
    w = np.array(s.mission.waypoints)
    assert np.allclose(w[1], [0, 0, 12], atol=1e-6)
    assert w[2, 1] == pytest.approx(33.4, abs=0.1) and abs(w[2, 0]) < 1e-6  # 0.0003 deg north
    assert w[3, 2] == pytest.approx(12.0, abs=0.01)  # 500 AMSL over a 488 m home
    assert np.allclose(w[4, :2], w[3, :2]) and w[4, 2] == 1.0  # land here
    assert s.mission.holds_s == [0, 0, 2.5, 0, 0]
    assert s.mission.leg_speeds == [None, None, 2.0, 2.0]
    assert s.mission.speed == 3.0


def test_without_speed_the_mission_flies_the_default_speed(tmp_path: Path) -> None:
    assert import_mission(write(tmp_path, MISSION)).scenario.mission.speed == 5.0


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ("QGC WPL 120\r\n" + HOME, "line 1", "only 'QGC WPL 110'"),
        ("QGC WPL\n" + HOME, "line 1", "only 'QGC WPL 110'"),
        (HOME + "\n", "(file)", "not a mission file"),
        ("QGC WPL 110\n" + HOME.replace("\t", " "), "line 2", "tab-separated"),
        ("QGC WPL 110\n" + HOME + "\n1\t0\t3\t16\t0\t0\t0\t0\t47\t8", "line 3", "12"),
        ("QGC WPL 110\n" + HOME + "\n1\t0\t3\t16\tx\t0\t0\t0\t47\t8\t10\t1", "line 3", "number"),
        ("QGC WPL 110\n1" + HOME[1:], "line 2 (item 1)", "row 0"),
        ("QGC WPL 110\n", "line 2", "home"),
        (
            "QGC WPL 110\n" + HOME + "\n1\t0\t10\t16\t0\t0\t0\t0\t47.4\t8.5\t10\t1",
            "line 3 (item 1)",
            "terrain",
        ),
        (
            "QGC WPL 110\n" + HOME + "\n1\t0\t3\t16\t0\t0\t0\t0\t47.4\t8.5\tnan\t1",
            "line 3 (item 1)",
            "null",
        ),
        (
            "QGC WPL 110\n" + HOME + "\n1\t0\t3\t18\t0\t0\t0\t0\t47.4\t8.5\t10\t1",
            "line 3 (item 1)",
            "NAV_LOITER_TURNS",
        ),
    ],
)
def test_a_malformed_wpl_file_is_refused_naming_the_line(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    with pytest.raises(ScenarioError) as info:
        import_mission(write(tmp_path, text))
    assert info.value.field == field, str(info.value)
    assert words in str(info.value)


def test_export_writes_wpl_as_qgroundcontrol_does(tmp_path: Path) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text(import_mission(write(tmp_path, MISSION), speed=3.0).scenario.to_yaml())
    text = export_route(str(scenario), "wpl").text
    assert text.startswith("QGC WPL 110\r\n") and text.endswith("\r\n")
    rows = [line.split("\t") for line in text.split("\r\n")[1:] if line]
    assert all(len(row) == 12 for row in rows)
    assert rows[0][:4] == ["0", "1", "0", "16"] and rows[0][10] == "488"  # home, AMSL
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    assert rows[1][3] == "178" and rows[1][5] == "3"  # the mission speed, first
    assert rows[2][3] == "22" and rows[-1][3] == "21"
    assert float(rows[0][8]) == 47.3977419 and rows[0][8] == "47.3977418999999998"  # %.18g


def test_wpl_round_trip_keeps_waypoints_holds_and_speeds(tmp_path: Path) -> None:
    first = import_mission(write(tmp_path, MISSION), speed=3.0).scenario
    first = first.model_copy(update={"planning": PlanningSpec(enabled=False)})
    path = tmp_path / "first.yaml"
    path.write_text(first.to_yaml())
    again = import_mission(write(tmp_path, export_route(str(path), "wpl").text, "b.txt"))
    s = again.scenario
    assert np.abs(np.array(s.mission.waypoints) - np.array(first.mission.waypoints)).max() < 1e-6
    assert s.mission.holds_s == first.mission.holds_s
    speeds = [3.0 if v is None else v for v in first.mission.leg_speeds or []]
    again_speeds = [s.mission.speed if v is None else v for v in s.mission.leg_speeds or []]
    assert again_speeds == speeds  # the leading speed change carries the mission speed
