"""SIGINT and SIGTERM stop ``import``, ``inspect``, ``plan`` and ``export`` within a second
wherever their time goes (issue 25): real signals to a real process, on inputs within every
limit that still take minutes (footprints of 999 corners each, 100,000 hulls to build), and
nothing is written."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import PLANNED_SCENARIO_YAML, wait_for_sigterm_handler
from waypoint_mpc.missions.geodetic import GeodeticOrigin, enu_to_geodetic

HOME = GeodeticOrigin(47.3977419, 8.545594, 488.0)
STOP_WITHIN_S = 1.0
"""The promise (docs/cli.md, Option ranges); the tests allow a loaded machine twice that."""


def _console_script() -> str:
    here = Path(sys.executable).parent / "waypoint-mpc"
    found = str(here) if here.exists() else shutil.which("waypoint-mpc")
    if found is None:
        pytest.fail("the waypoint-mpc console script is not installed")
    return found


def slow_buildings(folder: Path) -> Path:
    """300 star-shaped footprints of 999 corners: each takes seconds to decompose."""
    features = []
    n = 999
    k = np.arange(n)
    radius = 30.0 + 5.0 * (k % 2)
    for b in range(300):
        cx, cy = 100.0 + 80.0 * (b % 20), 100.0 + 80.0 * (b // 20)
        xy = np.column_stack(
            [cx + radius * np.cos(2 * math.pi * k / n), cy + radius * np.sin(2 * math.pi * k / n)]
        )
        # enu_to_geodetic at z = 0: the ground point to well under a millimetre here, and
        # vectorised (ground_to_geodetic iterates per point).
        geodetic = enu_to_geodetic(HOME, np.column_stack([xy, np.zeros(n)]))
        ring = [[float(lon), float(lat)] for lat, lon, _ in geodetic]
        features.append(
            {
                "type": "Feature",
                "properties": {"name": f"star-{b}", "height": 10},
                "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
            }
        )
    path = folder / "stars.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def slow_scenario(folder: Path) -> Path:
    """The short planned mission beside 100,000 small hulls, far from it: loading builds
    each (tens of seconds in all)."""
    rng = np.random.default_rng(0)
    count = 100_000
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    centres = np.column_stack(
        [rng.uniform(2_000, 9_000, count), rng.uniform(2_000, 9_000, count), np.full(count, 5.0)]
    )
    angle = rng.uniform(0.1, 1.4, count)
    rotated = np.empty((count, 8, 3))
    rotated[:, :, 0] = (
        np.cos(angle)[:, None] * corners[:, 0] - np.sin(angle)[:, None] * corners[:, 1]
    )
    rotated[:, :, 1] = (
        np.sin(angle)[:, None] * corners[:, 0] + np.cos(angle)[:, None] * corners[:, 1]
    )
    rotated[:, :, 2] = corners[:, 2]
    points = (rotated + centres[:, None, :]).reshape(-1, 3)
    np.savez(folder / "city.npz", hull_points=points, hull_starts=np.arange(0, 8 * count + 1, 8))
    scenario = folder / "slow.yaml"
    scenario.write_text(PLANNED_SCENARIO_YAML + "obstacles_file: city.npz\n")
    return scenario


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("slow-inputs")
    return {"buildings": slow_buildings(folder), "scenario": slow_scenario(folder)}


def command_line(command: str, inputs: dict[str, Path], out: Path) -> list[str]:
    buildings, scenario = str(inputs["buildings"]), str(inputs["scenario"])
    return {
        "import": ["import", "example:block.plan", "--buildings", buildings, "--out", str(out)],
        "inspect": ["inspect", buildings, "--standoff", "3", "--out", str(out)],
        "plan": ["plan", scenario, "--out", str(out)],
        "export": [
            "export",
            scenario,
            "--format",
            "wpl",
            "--origin",
            "47.39,8.54,400",
            "--out",
            str(out),
        ],
    }[command]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
    ids=["SIGINT", "SIGTERM"],
)
@pytest.mark.parametrize("command", ["import", "inspect", "plan", "export"])
def test_a_signal_stops_a_long_interchange_command_within_a_second(
    tmp_path: Path, inputs: dict[str, Path], command: str, signum: int, code: int, word: str
) -> None:
    out = tmp_path / "out.file"
    process = subprocess.Popen(
        [_console_script(), *command_line(command, inputs, out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )
    wait_for_sigterm_handler(process.pid)  # the command's own handling is in place
    time.sleep(6.0)  # well into the work
    assert process.poll() is None, process.communicate()
    sent = time.monotonic()
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    stopped_in = time.monotonic() - sent
    assert process.returncode == code, stderr
    assert "Traceback" not in stderr and word in stderr
    assert stopped_in < 2 * STOP_WITHIN_S, f"{stopped_in:.2f} s"
    assert not out.exists()
    assert not list(tmp_path.glob(".*partial"))
