"""Range sensors: a spinning lidar and a depth camera, as beam patterns cast against the true
world (docs/unknown.md §1).

A sensor is a set of unit beam directions in its own frame (x forward, y left, z up), a
range window ``[min_range_m, max_range_m]``, a scan rate and a range noise. A
beam's return is the exact first contact with a true obstacle
(:mod:`waypoint_mpc.world.raycast`) plus seeded Gaussian noise; a contact nearer than
``min_range_m`` or farther than ``max_range_m`` gives no return. How it is mounted (level
and yawed to the horizontal velocity, or on a gimbal pointed along the path) is
:mod:`waypoint_mpc.mapping.pointing`.

The presets carry the manufacturers' published figures (docs/unknown.md §1 names each
datasheet): ``velodyne-vlp16`` and ``realsense-d435``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mapping.pointing import point_beams
from waypoint_mpc.world.raycast import RayCaster

FloatArray = NDArray[np.float64]


class RangeSensorKind(enum.Enum):
    LIDAR = "lidar"
    DEPTH_CAMERA = "depth-camera"


@dataclass(frozen=True, slots=True)
class RangeSensorModel:
    """A range sensor's pattern and figures.

    Attributes:
        kind: lidar (channels in elevation x azimuth steps over ``horizontal_fov_deg``) or
            depth camera (a pinhole grid of ``columns x rows`` pixels over the two fields
            of view).
        columns: azimuth steps (lidar) or pixel columns (camera), >= 1.
        rows: channels (lidar) or pixel rows (camera), >= 1.
        horizontal_fov_deg: (0, 360] for a lidar, (0, 180) for a camera [deg].
        vertical_fov_deg: (0, 180) [deg]: a lidar's channels span it evenly, centred on the
            horizon (``vertical_offset_deg`` shifts them); a camera's rows likewise.
        vertical_offset_deg: elevation of the pattern's centre [deg].
        min_range_m, max_range_m: the range window [m], ``0 <= min < max``.
        rate_hz: scans per second (> 0).
        range_noise_m: standard deviation of the range noise [m].
        range_noise_fraction: and a part proportional to the range (a stereo camera's).
    """

    kind: RangeSensorKind
    columns: int
    rows: int
    horizontal_fov_deg: float
    vertical_fov_deg: float
    min_range_m: float
    max_range_m: float
    rate_hz: float
    range_noise_m: float = 0.0
    range_noise_fraction: float = 0.0
    vertical_offset_deg: float = 0.0

    def __post_init__(self) -> None:
        f = "sensors.range"
        for name in ("columns", "rows"):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and value >= 1):
                raise ConfigError(f"{f}.{name}", value, "a range sensor needs at least one beam")
        if self.columns * self.rows > 4_000_000:
            raise ConfigError(
                f"{f}.columns", self.columns * self.rows, "more than 4,000,000 beams per scan"
            )
        fov_limit = 360.0 if self.kind is RangeSensorKind.LIDAR else 179.0
        if not (0.0 < self.horizontal_fov_deg <= fov_limit):
            raise ConfigError(
                f"{f}.horizontal_fov_deg",
                self.horizontal_fov_deg,
                f"a {self.kind.value}'s field of view must be in (0, {fov_limit:g}] deg",
            )
        if not (0.0 < self.vertical_fov_deg < 180.0):
            raise ConfigError(
                f"{f}.vertical_fov_deg", self.vertical_fov_deg, "must be in (0, 180) deg"
            )
        if not (math.isfinite(self.max_range_m) and self.max_range_m > 0.0):
            raise ConfigError(f"{f}.max_range_m", self.max_range_m, "must be a range > 0 [m]")
        if not (0.0 <= self.min_range_m < self.max_range_m):
            raise ConfigError(
                f"{f}.min_range_m", self.min_range_m, "must be >= 0 and below max_range_m"
            )
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ConfigError(f"{f}.rate_hz", self.rate_hz, "must be a rate > 0 [Hz]")
        for name in ("range_noise_m", "range_noise_fraction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{f}.{name}", value, "must be a finite number >= 0")

    @property
    def n_beams(self) -> int:
        return int(self.columns * self.rows)

    def directions(self) -> FloatArray:
        """Unit beam directions (n_beams, 3) in the sensor frame, row by row."""
        if self.kind is RangeSensorKind.LIDAR:
            h = math.radians(self.horizontal_fov_deg)
            # A full turn has no seam beam twice; a sector includes both edges.
            full = self.horizontal_fov_deg >= 360.0
            az = (
                np.arange(self.columns) * (h / self.columns)
                if full
                else np.linspace(-h / 2, h / 2, self.columns)
            )
            el = self._spread(self.vertical_fov_deg, self.rows) + math.radians(
                self.vertical_offset_deg
            )
            e, a = np.meshgrid(el, az, indexing="ij")
            out = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
            return np.ascontiguousarray(out.reshape(-1, 3))
        # A pinhole camera: pixel centres on the image plane x = 1.
        half_w = math.tan(math.radians(self.horizontal_fov_deg) / 2)
        half_h = math.tan(math.radians(self.vertical_fov_deg) / 2)
        u = (np.arange(self.columns) + 0.5) / self.columns * 2.0 - 1.0
        v = (np.arange(self.rows) + 0.5) / self.rows * 2.0 - 1.0
        vv, uu = np.meshgrid(v, u, indexing="ij")
        rays = np.stack([np.ones_like(uu), -uu * half_w, -vv * half_h], axis=-1).reshape(-1, 3)
        tilt = math.radians(self.vertical_offset_deg)
        c, s = math.cos(tilt), math.sin(tilt)
        rays = rays @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        return np.ascontiguousarray(rays / np.linalg.norm(rays, axis=1)[:, None])

    def thinned(self, angular_step_deg: float) -> RangeSensorModel:
        """The same sensor with its pattern resampled to at most one beam per
        ``angular_step_deg`` on each axis (the same fields of view, fewer columns and rows;
        the map's scan, docs/unknown.md §5)."""
        full = self.kind is RangeSensorKind.LIDAR and self.horizontal_fov_deg >= 360.0
        edges = 0 if full else 1  # a sector's beams include both edges
        columns = math.ceil(self.horizontal_fov_deg / angular_step_deg - 1e-9) + edges
        rows = math.ceil(self.vertical_fov_deg / angular_step_deg - 1e-9) + 1
        return dataclasses.replace(
            self, columns=max(1, min(self.columns, columns)), rows=max(1, min(self.rows, rows))
        )

    @staticmethod
    def _spread(fov_deg: float, count: int) -> FloatArray:
        half = math.radians(fov_deg) / 2
        return np.zeros(1) if count == 1 else np.linspace(-half, half, count)


class RangePreset(enum.Enum):
    VELODYNE_VLP16 = "velodyne-vlp16"
    REALSENSE_D435 = "realsense-d435"


def preset_model(preset: RangePreset) -> RangeSensorModel:
    """The preset's published figures (docs/unknown.md §1 cites each datasheet)."""
    if preset is RangePreset.VELODYNE_VLP16:
        # Velodyne VLP-16 (Puck) datasheet: 16 channels, +-15 deg vertical (2 deg apart),
        # 360 deg horizontal at 0.2 deg azimuth resolution at 10 Hz (0.1-0.4 at 5-20 Hz),
        # range up to 100 m, accuracy +-3 cm typical.
        return RangeSensorModel(
            kind=RangeSensorKind.LIDAR,
            columns=1800,
            rows=16,
            horizontal_fov_deg=360.0,
            vertical_fov_deg=30.0,
            min_range_m=0.0,
            max_range_m=100.0,
            rate_hz=10.0,
            range_noise_m=0.03,
        )
    # Intel RealSense D435 (D400 series datasheet): depth field of view 87 x 58 deg, depth
    # range about 0.3 m to 10 m, depth accuracy within 2 % at 2 m; 424 x 240 is one of its
    # depth modes (up to 1280 x 720), here at 15 frames per second.
    return RangeSensorModel(
        kind=RangeSensorKind.DEPTH_CAMERA,
        columns=424,
        rows=240,
        horizontal_fov_deg=87.0,
        vertical_fov_deg=58.0,
        min_range_m=0.3,
        max_range_m=10.0,
        rate_hz=15.0,
        range_noise_fraction=0.01,
    )


@compiled
def noisy_scan(
    exact: np.ndarray,
    normals: np.ndarray,
    noise_m: float,
    noise_fraction: float,
    min_range: float,
    max_range: float,
    ranges: np.ndarray,
    free_to: np.ndarray,
) -> int:
    """The scan's ranges from the exact contacts ``exact`` (inf: none) and standard normal
    draws ``normals`` (one a beam): a return ``exact + sigma n`` (sigma = ``noise_m +
    noise_fraction exact``, clipped at 0), none nearer than ``min_range`` (and nothing
    seen: ``free_to`` 0), none without a contact (free up to ``max_range``); returns the
    number of returns."""
    hits = 0
    for b in range(exact.shape[0]):
        t = exact[b]
        if math.isfinite(t):
            noisy = max(t + (noise_m + noise_fraction * t) * normals[b], 0.0)
            if noisy < min_range:
                ranges[b] = math.inf
                free_to[b] = 0.0
            else:
                ranges[b] = noisy
                free_to[b] = noisy
                hits += 1
        else:
            ranges[b] = math.inf
            free_to[b] = max_range
    return hits


@compiled
def yaw_beams(local: np.ndarray, yaw: float, world: np.ndarray) -> None:
    """``world`` = the sensor-frame beams ``local`` turned by ``yaw`` [rad] about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    for b in range(local.shape[0]):
        world[b, 0] = c * local[b, 0] - s * local[b, 1]
        world[b, 1] = s * local[b, 0] + c * local[b, 1]
        world[b, 2] = local[b, 2]


@dataclass(frozen=True, slots=True, eq=False)
class Scan:
    """One scan: the sensor's origin [m] (3,), its beams' world directions (m, 3), their
    ranges [m] (m,) (inf: no return) and how far each beam was seen to be free [m] (m,):
    the noisy range of a return, ``max_range_m`` without one, 0 for a return nearer than
    ``min_range_m`` (an invalid pixel tells nothing)."""

    origin: FloatArray
    directions: FloatArray
    ranges: FloatArray
    free_to: FloatArray

    @property
    def hit_mask(self) -> NDArray[np.bool_]:
        return np.isfinite(self.ranges)

    @property
    def points(self) -> FloatArray:
        """The returns [m] (hits, 3)."""
        m = self.hit_mask
        return np.asarray(self.origin + self.ranges[m, None] * self.directions[m])


class RangeSensor:
    """A sensor flying in ``world``: :meth:`scan` from a position and heading."""

    def __init__(self, model: RangeSensorModel, caster: RayCaster, seed: int) -> None:
        self.model = model
        self.caster = caster
        self._local = model.directions()
        self._rng = np.random.default_rng(seed)

    def scan(self, origin: FloatArray, yaw: float) -> Scan:
        """Cast every beam from ``origin`` (3,) with the sensor level, yawed by ``yaw`` [rad]
        (the ``level`` mount)."""
        world = np.empty_like(self._local)
        yaw_beams(self._local, yaw, world)
        return self._cast(origin, world)

    def scan_pointed(self, origin: FloatArray, rotation: FloatArray) -> Scan:
        """Cast every beam from ``origin`` (3,) with the sensor turned by ``rotation`` (3, 3),
        sensor frame to ground (a gimbal, :mod:`waypoint_mpc.mapping.pointing`)."""
        world = np.empty_like(self._local)
        point_beams(self._local, np.ascontiguousarray(rotation, dtype=float), world)
        return self._cast(origin, world)

    def _cast(self, origin: FloatArray, world: FloatArray) -> Scan:
        """The scan along the ground-frame beams ``world``: exact contacts, then noise."""
        m = self.model
        exact, _ = self.caster.cast(origin, world, m.max_range_m)
        ranges = np.empty_like(exact)
        free_to = np.empty_like(exact)
        normals = self._rng.standard_normal(exact.shape)
        noisy_scan(
            exact,
            normals,
            m.range_noise_m,
            m.range_noise_fraction,
            m.min_range_m,
            m.max_range_m,
            ranges,
            free_to,
        )
        return Scan(np.asarray(origin, dtype=float).copy(), world, ranges, free_to)
