"""Hostile input to ``import``, ``export`` and ``inspect`` (issue 25): each class refused
with exit 2, a message naming the item, the value and the limit, in well under 2 s, and
nothing written or lost (docs/bad-input.md, "Mission and building files")."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.missions.geodetic import GeodeticOrigin, enu_to_geodetic, ground_to_geodetic
from waypoint_mpc.missions.interchange_limits import (
    MAX_FOOTPRINT_CORNERS,
    MAX_FOOTPRINTS,
    MAX_GEOJSON_FILE_BYTES,
    MAX_MISSION_FILE_BYTES,
    MAX_MISSION_ITEMS,
    MIN_FOOTPRINT_AREA_M2,
    MIN_FOOTPRINT_WIDTH_M,
)

runner = CliRunner()
HOME = (47.3977419, 8.545594, 488.0)
ORIGIN = GeodeticOrigin(*HOME)


def flat(text: str) -> str:
    return " ".join(text.split())


def invoke(*args: str) -> tuple[int, str, float]:
    """Exit code, output and the CPU time the command took: this process's, all its threads
    (the interchange work runs in one), which a loaded machine does not stretch."""
    started = time.process_time()
    result = runner.invoke(app, list(args))
    elapsed = time.process_time() - started
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, flat(result.output), elapsed


def refused(*args: str, within_s: float = 2.0) -> str:
    code, output, elapsed = invoke(*args)
    assert code == EXIT_BAD_INPUT, output
    assert "error:" in output
    assert elapsed < within_s, f"{elapsed:.2f} s of CPU: {output}"
    return output


def item(command: int, frame: int, params: list[Any]) -> dict[str, Any]:
    return {
        "type": "SimpleItem",
        "command": command,
        "frame": frame,
        "params": params,
        "autoContinue": True,
        "doJumpId": 1,
    }


def plan(items: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "fileType": "Plan",
        "version": 1,
        "mission": {"plannedHomePosition": list(HOME), "hoverSpeed": 3, "items": items},
    }


def write(tmp_path: Path, name: str, data: Any) -> str:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


def north(metres: float) -> tuple[float, float]:
    lat, lon = ground_to_geodetic(ORIGIN, [[0.0, metres]])[0]
    return float(lat), float(lon)


TAKEOFF = item(22, 3, [0, 0, 0, None, HOME[0], HOME[1], 10])


def waypoint(metres: float) -> dict[str, Any]:
    lat, lon = north(metres)
    return item(16, 3, [0, 0, 0, None, lat, lon, 10])


# --- 1. unknown commands that carry a position -------------------------------------------


@pytest.mark.parametrize(
    ("command", "frame"),
    [(31000, 3), (31004, 0), (31005, 3), (40000, 3), (40000, 0), (150, 6), (5000, 5)],
)
def test_an_unknown_command_with_a_position_is_refused_by_item(
    tmp_path: Path, command: int, frame: int
) -> None:
    lat, lon = north(20.0)
    items = [
        TAKEOFF,
        waypoint(10.0),
        item(command, frame, [0, 0, 0, 0, lat, lon, 12]),
        waypoint(30),
    ]
    out = tmp_path / "s.yaml"
    output = refused("import", write(tmp_path, "m.plan", plan(items)), "--out", str(out))
    assert "mission.items.2" in output and str(command) in output
    assert f"{lat}" in output and "position" in output and "waypoint (16)" in output
    assert not out.exists()


def test_a_wpl_user_waypoint_is_refused_by_line(tmp_path: Path) -> None:
    lat, lon = north(20.0)
    text = (
        "QGC WPL 110\n"
        f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t{HOME[2]}\t1\n"
        f"1\t0\t3\t22\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t10\t1\n"
        f"2\t0\t3\t31000\t0\t0\t0\t0\t{lat}\t{lon}\t10\t1\n"
    )
    output = refused("import", write(tmp_path, "m.waypoints", text))
    assert "line 4" in output and "31000" in output and "position" in output


def test_position_free_unknown_commands_are_still_skipped_with_a_warning(tmp_path: Path) -> None:
    # A user command without a position (31010), a camera command in the mission frame, and
    # an unknown command in a global frame whose latitude and longitude are unset (0, 0).
    items = [
        TAKEOFF,
        item(31010, 3, [1, 0, 0, 0, 47.1, 8.1, 5]),
        item(2000, 2, [0, 0, 0, 0, 0, 0, 0]),
        item(40000, 3, [0, 0, 0, 0, 0, 0, 0]),
        waypoint(20.0),
    ]
    code, output, _ = invoke("import", write(tmp_path, "m.plan", plan(items)))
    assert code == 0, output
    for k in (1, 2, 3):
        assert f"mission.items.{k}" in output and "does not change the path" in output


# --- 2. complexity limits, checked before the expensive step -------------------------------


def test_a_mission_of_400000_waypoints_is_refused_quickly_by_its_item_count(
    tmp_path: Path,
) -> None:
    # Short numbers, so that 400,000 rows fit under the file size limit (12 MB): the item
    # count refuses it. (The 91 MB plan of the issue is refused by its size, unread.)
    rows = [f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t{HOME[2]}\t1"]
    rows += [f"{k}\t0\t3\t16\t0\t0\t0\t0\t47\t8\t{k % 50}\t1" for k in range(1, 400_001)]
    path = write(tmp_path, "huge.waypoints", "QGC WPL 110\n" + "\n".join(rows) + "\n")
    assert Path(path).stat().st_size < MAX_MISSION_FILE_BYTES
    output = refused("import", path, within_s=4.0)
    assert "400000 items" in output and f"at most {MAX_MISSION_ITEMS} items" in output
    assert "max_time" not in output


def test_a_plan_with_too_many_items_is_refused_by_its_item_count(tmp_path: Path) -> None:
    items = [TAKEOFF] + [waypoint(5.0)] * MAX_MISSION_ITEMS
    output = refused("import", write(tmp_path, "many.plan", plan(items)))
    assert "mission.items" in output and f"{MAX_MISSION_ITEMS + 1} items" in output
    assert f"at most {MAX_MISSION_ITEMS}" in output


@pytest.mark.parametrize(
    ("option", "name", "limit"),
    [
        ("FILE", "big.plan", MAX_MISSION_FILE_BYTES),
        ("--buildings", "big.geojson", MAX_GEOJSON_FILE_BYTES),
    ],
)
def test_an_oversized_file_is_refused_before_it_is_read(
    tmp_path: Path, option: str, name: str, limit: int
) -> None:
    big = tmp_path / name
    with big.open("wb") as f:  # sparse: its size is there, its bytes are never read
        f.truncate(limit + 1)
    mission = str(big) if option == "FILE" else "example:block.plan"
    args = ["import", mission] + (["--buildings", str(big)] if option != "FILE" else [])
    output = refused(*args)
    assert f"{limit + 1} bytes" in output and f"at most {limit} bytes" in output


def polygon_feature(corners: list[tuple[float, float]], name: str = "b") -> dict[str, Any]:
    ring = [[lon, lat] for lat, lon in corners]
    return {
        "type": "Feature",
        "properties": {"name": name, "height": 10},
        "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
    }


def ring_corners(
    n: int, radius_m: float, centre_m: tuple[float, float]
) -> list[tuple[float, float]]:
    xy = [
        (
            centre_m[0] + radius_m * (1 + 0.3 * (k % 2)) * math.cos(2 * math.pi * k / n),
            centre_m[1] + radius_m * (1 + 0.3 * (k % 2)) * math.sin(2 * math.pi * k / n),
        )
        for k in range(n)
    ]
    # enu_to_geodetic at z = 0 (vectorised; ground_to_geodetic iterates per point): the
    # ground point to well under a millimetre over these distances.
    geodetic = enu_to_geodetic(ORIGIN, [(x, y, 0.0) for x, y in xy])
    return [(float(lat), float(lon)) for lat, lon, _ in geodetic]


def collection(features: list[dict[str, Any]]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": features}


def test_a_footprint_of_100000_corners_is_refused_at_once(tmp_path: Path) -> None:
    corners = ring_corners(100_000, 20.0, (40.0, 40.0))
    buildings = write(tmp_path, "b.geojson", collection([polygon_feature(corners)]))
    output = refused("import", "example:block.plan", "--buildings", buildings)
    assert "features.0" in output and "100000 corners" in output
    assert f"at most {MAX_FOOTPRINT_CORNERS} corners" in output


def test_a_file_of_too_many_footprints_is_refused_before_any_is_decomposed(
    tmp_path: Path,
) -> None:
    one = polygon_feature(ring_corners(4, 3.0, (60.0, 60.0)))
    buildings = write(tmp_path, "b.geojson", collection([one] * (MAX_FOOTPRINTS + 1)))
    # 4 s, not 2: parsing the 3 MB file takes most of it on a loaded two-core machine.
    output = refused(
        "inspect", buildings, "--standoff", "3", "--out", str(tmp_path / "i.yaml"), within_s=4.0
    )
    assert f"{MAX_FOOTPRINTS + 1} footprints" in output and f"at most {MAX_FOOTPRINTS}" in output
    assert not (tmp_path / "i.yaml").exists()


# --- 3. numeric options out of range ------------------------------------------------------


@pytest.mark.parametrize("value", ["1e308", "-1", "nan", "inf", "100.5"])
@pytest.mark.parametrize("command", ["import", "inspect"])
def test_buffer_out_of_range_is_refused_with_its_range(
    tmp_path: Path, command: str, value: str
) -> None:
    out = tmp_path / "s.yaml"
    args = (
        ["import", "example:block.plan", "--buildings", "example:block.geojson"]
        if command == "import"
        else ["inspect", "example:block.geojson", "--standoff", "3"]
    )
    output = refused(*args, "--out", str(out), f"--buffer={value}")
    assert "--buffer" in output and "[0, 100] m" in output
    assert not out.exists()


@pytest.mark.parametrize("alt", ["1e308", "1e30", "-1e30", "200000"])
def test_export_origin_altitude_out_of_range_is_refused(tmp_path: Path, alt: str) -> None:
    out = tmp_path / "r.plan"
    output = refused(
        "export", "thesis-a1", "--format", "plan", f"--origin=47.39,8.54,{alt}", "--out", str(out)
    )
    assert "--origin" in output and "[-11000, 100000] m" in output
    assert not out.exists()


@pytest.mark.parametrize("alt", ["1e308", "1e7"])
def test_inspect_origin_altitude_out_of_range_is_refused(tmp_path: Path, alt: str) -> None:
    out = tmp_path / "i.yaml"
    output = refused(
        "inspect",
        "example:block.geojson",
        "--standoff",
        "3",
        f"--origin=47.3975,8.5453,{alt}",
        "--out",
        str(out),
    )
    assert "--origin" in output and "altitude" in output and "100000" in output
    assert not out.exists()


def test_a_plan_home_altitude_out_of_range_is_refused(tmp_path: Path) -> None:
    data = plan([TAKEOFF, waypoint(10.0)])
    data["mission"]["plannedHomePosition"] = [HOME[0], HOME[1], 1e30]
    output = refused("import", write(tmp_path, "m.plan", data))
    assert "mission.plannedHomePosition" in output and "100000" in output


# --- 4. degenerate footprints -------------------------------------------------------------


def test_a_zero_area_footprint_is_refused(tmp_path: Path) -> None:
    # Three corners collinear in latitude and longitude: the projection bends them by
    # micrometres, and the footprint became a 14 m long, 4.5 um wide obstacle.
    lat0, lon0 = 47.3978, 8.5457
    corners = [(lat0, lon0), (lat0 + 0.00006, lon0), (lat0 + 0.00012, lon0)]
    buildings = write(tmp_path, "b.geojson", collection([polygon_feature(corners, "sliver")]))
    out = tmp_path / "s.yaml"
    output = refused("import", "example:block.plan", "--buildings", buildings, "--out", str(out))
    assert "features.0 (sliver)" in output
    assert f"minimum {MIN_FOOTPRINT_AREA_M2:g} m^2" in output
    assert not out.exists()


def test_a_sliver_footprint_is_refused_by_its_width(tmp_path: Path) -> None:
    # 100 m long and 5 cm wide: 5 m^2 of area, but nowhere wider than 5 cm.
    xy = [(30.0, 30.0), (130.0, 30.0), (130.0, 30.05), (30.0, 30.05)]
    corners = [(float(a), float(b)) for a, b in ground_to_geodetic(ORIGIN, xy)]
    buildings = write(tmp_path, "b.geojson", collection([polygon_feature(corners, "wall")]))
    output = refused("inspect", buildings, "--standoff", "3", "--out", str(tmp_path / "i.yaml"))
    assert "features.0 (wall)" in output and "sliver" in output
    assert f"minimum width {MIN_FOOTPRINT_WIDTH_M:g} m" in output
    assert "0.05" in output


def test_a_narrow_but_real_footprint_is_accepted(tmp_path: Path) -> None:
    xy = [(30.0, 30.0), (60.0, 30.0), (60.0, 30.5), (30.0, 30.5)]  # a 50 cm wall
    corners = [(float(a), float(b)) for a, b in ground_to_geodetic(ORIGIN, xy)]
    buildings = write(tmp_path, "b.geojson", collection([polygon_feature(corners, "wall")]))
    code, output, _ = invoke(
        "inspect", buildings, "--standoff", "3", "--out", str(tmp_path / "i.yaml")
    )
    assert code == 0, output


def test_a_fence_polygon_of_too_many_corners_is_refused(tmp_path: Path) -> None:
    data = plan([TAKEOFF, waypoint(10.0)])
    corners = [list(c) for c in ring_corners(MAX_FOOTPRINT_CORNERS + 1, 80.0, (0.0, 0.0))]
    data["geoFence"] = {"polygons": [{"inclusion": False, "polygon": corners, "version": 1}]}
    output = refused("import", write(tmp_path, "m.plan", data))
    assert (
        "geoFence.polygons.0.polygon" in output and f"{MAX_FOOTPRINT_CORNERS + 1} corners" in output
    )


def test_a_roof_kilometres_wide_is_refused_before_its_cells_are_cut(tmp_path: Path) -> None:
    xy = [(20.0, 20.0), (5020.0, 20.0), (5020.0, 5020.0), (20.0, 5020.0)]
    corners = [(float(a), float(b)) for a, b in ground_to_geodetic(ORIGIN, xy)]
    buildings = write(tmp_path, "b.geojson", collection([polygon_feature(corners, "hangar")]))
    out = tmp_path / "i.yaml"
    output = refused("inspect", buildings, "--standoff", "3", "--out", str(out))
    assert "40000 roof cells" in output and "at most 1000 roof points" in output
    assert not out.exists()


def test_a_run_folder_with_a_garbled_summary_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "scenario.yaml").write_text(
        runner.invoke(app, ["scenarios", "--show", "thesis-a1"]).output
    )
    (folder / "summary.json").write_text(json.dumps({"planning": {"planned_waypoints": ["x"]}}))
    out = tmp_path / "r.wpl"
    output = refused(
        "export", str(folder), "--format", "wpl", "--origin", "47.39,8.54,400", "--out", str(out)
    )
    assert "planned_waypoints" in output and not out.exists()
