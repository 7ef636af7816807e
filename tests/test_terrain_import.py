"""``import --terrain flat`` (docs/missions.md): items above terrain (QGroundControl
``AltitudeMode`` 3 without an AMSL altitude, MAV frames 10 and 11) read as heights above a
flat ground at the planned home's altitude; refused without the option (naming it), with
another model, or without a home. Tested on QGroundControl's shipped PX4 multirotor test
plan (``test/plans/PX4SITL-PX4-MultiRotor.plan``, its items re-typed as QGC writes them)
against ENU values derived by hand from WGS84."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from waypoint_mpc.cli import app
from waypoint_mpc.missions.mavlink_mission import interpret_items
from waypoint_mpc.missions.mission_import import import_mission
from waypoint_mpc.missions.qgc_plan import parse_plan
from waypoint_mpc.scenarios.problems import ScenarioError

PLAN = Path(__file__).parent / "data" / "PX4SITL-PX4-MultiRotor.plan"
HOME = (47.397, 8.5455, 488.056)  # the plan's plannedHomePosition
A, F = 6378137.0, 1 / 298.257223563
E2 = F * (2 - F)


def ecef(lat: float, lon: float, h: float) -> np.ndarray:
    phi, lam = math.radians(lat), math.radians(lon)
    n = A / math.sqrt(1 - E2 * math.sin(phi) ** 2)
    return np.array(
        [
            (n + h) * math.cos(phi) * math.cos(lam),
            (n + h) * math.cos(phi) * math.sin(lam),
            (n * (1 - E2) + h) * math.sin(phi),
        ]
    )


def hand_enu(lat: float, lon: float, h: float) -> np.ndarray:
    """ENU about HOME by hand: the ECEF difference turned into the home's east, north, up."""
    phi, lam = math.radians(HOME[0]), math.radians(HOME[1])
    d = ecef(lat, lon, h) - ecef(*HOME)
    east = np.array([-math.sin(lam), math.cos(lam), 0.0])
    north = np.array(
        [-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)]
    )
    up = np.array([math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)])
    return np.array([d @ east, d @ north, d @ up])


def test_the_shipped_plan_reads_its_terrain_items_above_a_flat_ground_at_home() -> None:
    plan = parse_plan(PLAN.read_text())
    mission = interpret_items(plan.items, plan.origin, 5.0, terrain="flat")
    points = dict(zip(mission.sources, mission.waypoints, strict=True))
    # Items 5 and 7: AltitudeMode 3, 80 m and 40 m above terrain, AMSL null; the flat
    # ground lies at the home's 488.056 m, so h = 568.056 m and 528.056 m.
    np.testing.assert_allclose(
        points["mission.items.5"], hand_enu(47.3700507, 8.585312, 488.056 + 80.0), atol=1e-3
    )
    np.testing.assert_allclose(
        points["mission.items.7"], hand_enu(47.3700507, 8.505688, 488.056 + 40.0), atol=1e-3
    )
    # The rest as before: relative (frame 3) and AMSL (frame 0, AltitudeMode 2) items.
    np.testing.assert_allclose(
        points["mission.items.1"], hand_enu(47.4104747, 8.565406, 488.056 + 60.0), atol=1e-3
    )
    np.testing.assert_allclose(
        points["mission.items.3"], hand_enu(47.397, 8.585312, 638.056), atol=1e-3
    )
    # About 3 km south-east of home, 80 m up less the Earth's curvature there (~1 m).
    e, n, u = points["mission.items.5"]
    assert 2990 < e < 3030 and -3000 < n < -2990 and 78.5 < u < 79.5


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.output


def test_import_with_terrain_flat_writes_a_scenario_and_says_which_items(tmp_path: Path) -> None:
    out = tmp_path / "px4.yaml"
    code, output = run("import", str(PLAN), "--terrain", "flat", "--out", str(out))
    assert code == 0, output
    flat = " ".join(output.split())
    assert "--terrain flat: 2 item(s) above terrain (mission.items.5, mission.items.7)" in flat
    assert out.exists()


def test_without_the_option_the_refusal_names_it() -> None:
    code, output = run("import", str(PLAN))
    assert code == 2
    flat = " ".join(output.split())
    assert "mission.items.5" in flat
    assert "AltitudeMode 3" in flat
    assert "--terrain flat" in flat


def test_a_terrain_model_other_than_flat_is_refused() -> None:
    code, output = run("import", str(PLAN), "--terrain", "srtm")
    assert code == 2
    flat = " ".join(output.split())
    assert "--terrain = 'srtm'" in flat and "unknown terrain model" in flat
    with pytest.raises(ScenarioError, match="unknown terrain model"):
        import_mission(str(PLAN), terrain="srtm")


def _plan_without_home(tmp_path: Path, frame: int, mode: int) -> Path:
    data: dict[str, Any] = json.loads(PLAN.read_text())
    del data["mission"]["plannedHomePosition"]
    item = data["mission"]["items"][1]
    item["frame"], item["AltitudeMode"] = frame, mode
    path = tmp_path / "no-home.plan"
    path.write_text(json.dumps(data, indent=4))
    return path


@pytest.mark.parametrize(("frame", "mode", "first"), [(10, 1, 1), (0, 1, 5), (11, 1, 1)])
def test_terrain_items_without_a_home_are_refused_naming_the_item(
    tmp_path: Path, frame: int, mode: int, first: int
) -> None:
    code, output = run(
        "import", str(_plan_without_home(tmp_path, frame, mode)), "--terrain", "flat"
    )
    assert code == 2
    flat = " ".join(output.split())
    assert f"mission.items.{first}" in flat
    assert "plannedHomePosition" in flat and "above terrain" in flat


def test_a_terrain_frame_item_reads_its_altitude_above_the_flat_ground() -> None:
    # MAV frame 10 (and 11) carry the height above terrain in params[6] themselves.
    data: dict[str, Any] = json.loads(PLAN.read_text())
    data["mission"]["items"][1]["frame"] = 10
    plan = parse_plan(json.dumps(data))
    mission = interpret_items(plan.items, plan.origin, 5.0, terrain="flat")
    points = dict(zip(mission.sources, mission.waypoints, strict=True))
    np.testing.assert_allclose(
        points["mission.items.1"], hand_enu(47.4104747, 8.565406, 488.056 + 60.0), atol=1e-3
    )
    with pytest.raises(Exception, match="--terrain flat"):
        interpret_items(plan.items, plan.origin, 5.0)
