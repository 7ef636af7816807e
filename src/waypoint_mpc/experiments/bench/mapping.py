"""Benchmarks of range sensing and the online map (figures, never assertions;
docs/unknown.md §5).

- ``raycast_rays_per_s``: the compiled caster (``world.raycast``) with the full
  ``velodyne-vlp16`` pattern (28,800 beams, 100 m) from each waypoint of the synthetic
  1,000-building city (``world.city_worlds``, seed 1), after one warm-up scan: beams per
  second of the median scan; ``raycast_hit_fraction`` the share of beams that returned.
- ``mapped_*``: roof-inspection on the point mass with ``map.mode: unknown`` and the
  VLP-16, flown after a warm-up flight (which compiles the kernels): with the map's
  defaults (``mapped_default_*``: 2 Hz, one beam per 2 deg), with every beam of every scan
  (``mapped_every_beam_*``: 10 Hz, 28,800 beams) and with the braking rule
  (``mapped_braking_*``: the defaults and ``unknown_space: occupied_beyond_range``):
  sensing, mapping and replanning seconds per second of flight, their share of the closed
  loop's wall time, the controller's seconds per flight second, the time braking for the
  unknown and the verdict.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mapping.range_sensors import RangePreset, preset_model
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.world.city_worlds import CITY_WAYPOINTS, city_world
from waypoint_mpc.world.raycast import RayCaster


def raycast_benchmark() -> dict[str, Any]:
    city = city_world(1000, seed=1)
    caster = RayCaster(city.obstacles)
    model = preset_model(RangePreset.VELODYNE_VLP16)
    directions = model.directions()
    caster.cast(CITY_WAYPOINTS[0], directions, model.max_range_m)  # warm-up
    times, hits = [], 0
    for w in CITY_WAYPOINTS:
        started = time.perf_counter()
        ranges, _ = caster.cast(w, directions, model.max_range_m)
        times.append(time.perf_counter() - started)
        hits += int(np.isfinite(ranges).sum())
    return {
        "raycast_rays_per_s": directions.shape[0] / float(np.median(times)),
        "raycast_hit_fraction": hits / (len(CITY_WAYPOINTS) * directions.shape[0]),
        "raycast_city_obstacles": len(city.obstacles),
    }


def mapped_flight_benchmark() -> dict[str, Any]:
    base = ["plant=point-mass", "map.mode=unknown", "sensors.range.preset=velodyne-vlp16"]
    run_scenario(load_scenario("roof-inspection", [*base, "simulation.max_time=2"]))
    out: dict[str, Any] = {}
    variants: tuple[tuple[str, list[str]], ...] = (
        ("default", []),
        ("every_beam", ["map.scan_rate_hz=10", "map.angular_step_deg=0"]),
        ("braking", ["map.unknown_space=occupied_beyond_range"]),
    )
    for label, extra in variants:
        outcome = run_scenario(load_scenario("roof-inspection", [*base, *extra]))
        m = outcome.summary.map or {}
        out[f"mapped_{label}_sensing_s_per_flight_s"] = m.get("sensing_cpu_s_per_flight_s")
        out[f"mapped_{label}_mapping_s_per_flight_s"] = m.get("mapping_cpu_s_per_flight_s")
        out[f"mapped_{label}_replanning_s_per_flight_s"] = m.get("replanning_cpu_s_per_flight_s")
        out[f"mapped_{label}_controller_s_per_flight_s"] = m.get("controller_cpu_s_per_flight_s")
        out[f"mapped_{label}_share"] = m.get("sensing_mapping_share")
        out[f"mapped_{label}_braking_for_unknown_s"] = m.get("braking_for_unknown_s")
        out[f"mapped_{label}_verdict"] = outcome.summary.verdict.value
    return out


def mapping_benchmarks() -> dict[str, Any]:
    return {**raycast_benchmark(), **mapped_flight_benchmark()}
