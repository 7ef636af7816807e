"""``serve``'s figures (docs/mavlink.md §12): how well a paced flight keeps to the wall
clock at 1x and 20x, and how long a ground station's 100-item mission upload takes.

The pacing figures fly roof-inspection's waypoints (planned, on the quadrotor) through the
served vehicle's flight engine, as a mission start does: ``rate_error`` is simulated over
wall time x speed-up, minus 1, over the flight; ``max_lag_s`` the worst lag of a period's
end behind its wall-clock instant. The upload is MAVSDK's ``MissionRaw.upload_mission``
(a test extra; the figure is left out without it), median of 5. Without pymavlink (the
extra ``mavlink``) there are no figures.
"""

from __future__ import annotations

import math
import socket
import statistics
import threading
import time
from typing import Any

import numpy as np

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mavlink.codec import dialect
from waypoint_mpc.mavlink.endpoint import EndpointAddress
from waypoint_mpc.mavlink.flight import Flight
from waypoint_mpc.mavlink.vehicle import ServerSettings, VehicleServer
from waypoint_mpc.missions.geodetic import enu_to_geodetic
from waypoint_mpc.scenarios.loading import load_scenario

FLIGHT_TIMEOUT_S = 120.0
UPLOAD_ITEMS = 100
UPLOAD_REPEATS = 5


def mavlink_benchmarks() -> dict[str, Any]:
    """The figures (an empty dict without pymavlink)."""
    try:
        dialect()
    except ConfigError:
        return {}
    figures: dict[str, Any] = {}
    # real time: a 4 m hop (about 5 s); 20x: the whole inspection (about 80 s simulated)
    for speed_up, overrides, key in (
        (1.0, ["mission.waypoints=[[0, 0, 0], [0, 0, 3], [0, 4, 3]]"], "1x"),
        (20.0, [], "20x"),
    ):
        stats = _paced_flight(speed_up, overrides)
        figures[f"mavlink_rate_error_{key}"] = stats.rate_error
        figures[f"mavlink_max_lag_s_{key}"] = stats.max_lag_s
        figures[f"mavlink_periods_{key}"] = stats.periods
    upload = _mavsdk_upload_s()
    if upload is not None:
        figures["mavlink_upload_100_items_s"] = upload
    return figures


def _server(speed_up: float, overrides: list[str], link: str) -> VehicleServer:
    scenario = load_scenario("roof-inspection", overrides)
    server = VehicleServer(scenario, ServerSettings(EndpointAddress.parse(link), speed_up))
    server.warm_up()
    return server


def _paced_flight(speed_up: float, overrides: list[str]) -> Any:
    server = _server(speed_up, overrides, "udpin:127.0.0.1:0")
    targets = [np.array(w, dtype=float) for w in server.scenario.mission.waypoints[1:]]
    done = threading.Event()
    server.engine.start()
    try:
        server.engine.fly(
            Flight(
                lambda pos: server.builder.goto(pos, targets),
                lambda reached, current: None,
                lambda outcome, detail: done.set(),
            )
        )
        if not done.wait(FLIGHT_TIMEOUT_S):
            raise ConfigError("benchmark", speed_up, "the paced flight did not end in time")
        return server.engine.stats
    finally:
        server.engine.stop()
        server.endpoint.close()


def _mavsdk_upload_s() -> float | None:
    try:
        from mavsdk.component_type import ComponentType
        from mavsdk.mavsdk import Configuration, Mavsdk
        from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw
    except ImportError:
        return None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    server = _server(1.0, [], f"udpout:127.0.0.1:{port}").start_thread()
    try:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(10.0)
        if system is None:
            return None
        # a 10 x 10 grid of waypoints 0.5 m apart, 12 m up, north of the buildings
        grid = [(-4.0 + 0.5 * (k % 10), 12.0 + 0.5 * (k // 10), 12.0) for k in range(UPLOAD_ITEMS)]
        geo = enu_to_geodetic(server.origin, grid)
        items = [
            MissionItem(
                k,
                6,
                16,
                int(k == 0),
                1,
                0.0,
                0.0,
                0.0,
                math.nan,
                round(lat * 1e7),
                round(lon * 1e7),
                12.0,
                0,
            )
            for k, (lat, lon, _) in enumerate(geo)
        ]
        mission = MissionRaw(system)
        times = []
        for _ in range(UPLOAD_REPEATS):
            started = time.perf_counter()
            mission.upload_mission(items)
            times.append(time.perf_counter() - started)
        return float(statistics.median(times))
    finally:
        server.close()
