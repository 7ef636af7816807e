"""MAVSDK (the native ``mavsdk`` binding) as the ground station of a served vehicle: it
uploads a mission through the city, arms, starts it and follows it to the end; the flown
path is the path ``waypoint-mpc run`` flies for the same mission."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pymap3d
import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mavlink.endpoint import EndpointAddress
from waypoint_mpc.mavlink.vehicle import DEFAULT_ORIGIN, ServerSettings, VehicleServer
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import ExitStatus

mavsdk = pytest.importorskip("mavsdk", reason="the test extra installs mavsdk")
from mavsdk.component_type import ComponentType  # noqa: E402
from mavsdk.mavsdk import Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402

ORIGIN = DEFAULT_ORIGIN
STREETS = [(4, 4, 10), (26, 26, 10), (26, 48, 10), (48, 48, 25), (37, 59, 35)]
"""Five waypoints through the city: up, along two streets, over the block-12 tower."""
WAIT_S = 30.0

FLOAT32_TOLERANCE_M = 1e-4
"""LOCAL_POSITION_NED carries float32: at <= 120 m from the origin its rounding is below
120 * 2^-24 ~ 7e-6 m. Every sample the vehicle sends is the state at the end of one of the
flight's controller periods (or the hover at rest before and after), so, whatever the
timing jitter picked, each must lie on ``run``'s path to that rounding: the pacing decides
only *which* states are sent, never what they are."""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _quantized(e: float, n: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, ORIGIN.alt, ORIGIN.lat, ORIGIN.lon, ORIGIN.alt)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


@pytest.mark.slow
def test_mavsdk_flies_a_mission_through_the_city_as_run_flies_it() -> None:
    scenario = load_scenario("city-inspection", ["plant=point-mass"])
    port = _free_udp_port()
    address = EndpointAddress.parse(f"udpout:127.0.0.1:{port}")
    server = VehicleServer(scenario, ServerSettings(address, speed_up=40.0)).start_thread()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        quantized = [(*_quantized(e, n), float(u)) for e, n, u in STREETS]
        items = [
            MissionItem(k, 6, 16, int(k == 0), 1, 0.0, 0.0, 0.0, math.nan, x, y, z, 0)
            for k, (x, y, z) in enumerate(quantized)
        ]
        mission, action, telemetry = MissionRaw(system), Action(system), Telemetry(system)
        lock = threading.Lock()
        samples: list[tuple[float, float, float]] = []
        progress: list[tuple[int, int]] = []

        def on_position(d: object, _: object) -> None:
            p = d.position  # type: ignore[attr-defined]
            with lock:
                samples.append((p.north_m, p.east_m, p.down_m))

        def on_progress(p: object, _: object) -> None:
            with lock:
                progress.append((p.current, p.total))  # type: ignore[attr-defined]

        telemetry.subscribe_position_velocity_ned(on_position)
        mission.subscribe_mission_progress(on_progress)
        mission.upload_mission(items)
        action.arm()
        mission.start_mission()
        deadline = time.monotonic() + WAIT_S
        while not mission.is_mission_finished():
            assert time.monotonic() < deadline, f"not finished in {WAIT_S} s: {progress}"
            time.sleep(0.05)
        time.sleep(0.3)  # a few hover samples at the end
    finally:
        del sdk  # MAVSDK's threads end with it
        server.close()

    with lock:
        flown = np.array([(e, n, -d) for n, e, d in samples])  # NED -> ENU
        seen = list(progress)
    # MAVSDK saw every item become current in order and the mission end (5 of 5)
    currents = [c for c, _ in seen]
    assert currents == sorted(currents) and seen[-1] == (5, 5)

    # The same mission as `run` flies it: the ENU points of the same quantized positions,
    # their altitudes relative to home (frame 6), converted here by pymap3d on its own.
    points = [[4.0, 4.0, 1.0]]
    for x, y, z in quantized:
        e, n, u = pymap3d.geodetic2enu(
            x * 1e-7, y * 1e-7, ORIGIN.alt + z, ORIGIN.lat, ORIGIN.lon, ORIGIN.alt
        )
        points.append([float(e), float(n), float(u)])
    expected = load_scenario(
        "city-inspection",
        ["plant=point-mass", f"mission.waypoints={points}", "planning.enabled=true"],
    )
    outcome = run_scenario(expected)
    assert outcome.result.exit_status is ExitStatus.COMPLETED
    path = outcome.result.positions
    gaps = np.min(np.linalg.norm(flown[:, None, :] - path[None, :, :], axis=2), axis=1)
    assert gaps.max() < FLOAT32_TOLERANCE_M, f"a sample {gaps.max():.2e} m off run's path"
    # ... and it flew the whole path: from its start to its end, through the middle
    assert np.linalg.norm(flown[-1] - path[-1]) < FLOAT32_TOLERANCE_M
    assert len(flown) > 20
