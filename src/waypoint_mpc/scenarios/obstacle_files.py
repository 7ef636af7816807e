"""Obstacles files: the many obstacles of a large world, kept beside the scenario
(``obstacles_file:``, docs/scenarios.md §4).

Two formats, both read here. A YAML file is a list of entries exactly like the items of
``obstacles:`` (validated as :class:`~waypoint_mpc.scenarios.obstacle_specs.ObstacleSpec`),
read under the scenario's limits (``scenarios.safe_yaml``). An NPZ file (``numpy.savez`` or
``savez_compressed``) holds arrays, read here:

- boxes: ``box_min``, ``box_max`` (n, 3) [m], optional ``box_names`` (n,) strings;
- convex hulls: ``hull_points`` (V, 3) [m] and ``hull_starts`` (m + 1,): hull ``k`` is the
  hull of ``hull_points[hull_starts[k]:hull_starts[k + 1]]``; optional ``hull_names`` (m,);
- H-forms: ``halfspace_normals`` (F, 3), ``halfspace_offsets`` (F,) [m] and
  ``halfspace_starts`` (h + 1,): polytope ``k`` is ``normals[s:e] @ r <= offsets[s:e]``,
  ``s, e = halfspace_starts[k], halfspace_starts[k + 1]``; optional ``halfspace_names`` (h,).

The obstacles come in that order: boxes, then hulls, then H-forms. Everything is checked
before an obstacle is built, and the archive's own description before anything is
decompressed: the file's size, its members' names and declared sizes (a zip bomb declares
more than :data:`MAX_NPZ_DATA_BYTES`), each array's ``.npy`` header (dtype, shape), then
the values (finite, in range, starts that run from 0 to the end without going back). The
first problem raises an :class:`ObstacleFileError` naming the file and the first bad entry;
nothing is returned half-built.
"""

from __future__ import annotations

import functools
import math
import struct
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import TypeAdapter, ValidationError

from waypoint_mpc.errors import ConfigError, GeometryError, short_repr
from waypoint_mpc.scenarios.field_types import (
    COORDINATE_LIMIT,
    MAX_NAME_LENGTH,
    NORMAL_LIMIT,
    OFFSET_LIMIT,
)
from waypoint_mpc.scenarios.obstacle_specs import ObstacleSpec, build_obstacle_specs
from waypoint_mpc.scenarios.problems import MISSING, ScenarioError
from waypoint_mpc.scenarios.safe_yaml import file_size_problem, mebibytes, read_text_file, safe_load
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import BOX_MIN_EXTENT, Polytope

MAX_OBSTACLES = 1_000_000
"""Obstacles an obstacles file may hold (boxes, hulls and H-forms together)."""
MAX_GENERAL_OBSTACLES = 100_000
"""Hulls and H-forms an obstacles file may hold: each is built on its own (about 0.3 ms a
hull and 1.5 ms an H-form), where boxes are built all at once."""
MAX_NPZ_BYTES = 256 * 1024 * 1024
"""An NPZ obstacles file is opened only if it holds at most this many bytes (256 MiB)."""
MAX_NPZ_DATA_BYTES = 1024 * 1024 * 1024
"""Its arrays may declare at most this many bytes uncompressed, together (1 GiB)."""
MAX_ZIP_DIRECTORY_BYTES = 64 * 1024
"""The archive's central directory (its list of members) may take at most this many bytes:
an NPZ obstacles file has at most 10 members, and a directory of millions of empty
members would cost gigabytes to list."""

FIELD = "obstacles_file"
"""The scenario field every error of an obstacles file names."""

BOX_KEYS = ("box_min", "box_max")
HULL_KEYS = ("hull_points", "hull_starts")
HALFSPACE_KEYS = ("halfspace_normals", "halfspace_offsets", "halfspace_starts")
NAME_KEYS = {"box": "box_names", "hull": "hull_names", "halfspace set": "halfspace_names"}
NPZ_KEYS = (*BOX_KEYS, *HULL_KEYS, *HALFSPACE_KEYS, *NAME_KEYS.values())
"""Every array an NPZ obstacles file may hold; any other is refused."""

_FLOAT_KINDS = "fiu"
_INT_KINDS = "iu"


class ObstacleFileError(ConfigError):
    """An obstacles file cannot be used: ``field`` is ``obstacles_file``, ``value`` the
    file's absolute path, ``reason`` what is wrong, starting with the first bad entry
    (``box 17: ...``, ``entry 3: ...``) or array (``box_min: ...``)."""

    def __init__(self, path: str, reason: str) -> None:
        super().__init__(FIELD, path, reason)


@dataclass(frozen=True, slots=True)
class EntryRanges:
    """The ranges of an obstacle's numbers, those of the scenario's inline obstacles
    (``scenarios.field_types``: docs/scenarios.md §3, Ranges).

    Attributes:
        coordinate: [m] the largest |x|, |y|, |z| of a box corner or hull point.
        normal: the largest |entry| of an H-form normal.
        offset: [m] the largest |offset| of an H-form face.
        name_length: [characters] the longest name.
    """

    coordinate: float
    normal: float
    offset: float
    name_length: int


def read_npz_obstacles(path: Path, ranges: EntryRanges) -> ObstacleSet:
    """The obstacles of the NPZ file ``path`` (see the module docstring), in its order:
    boxes, hulls, H-forms. Any problem raises :class:`ObstacleFileError`."""
    label = str(path)

    def refuse(reason: str) -> ObstacleFileError:
        return ObstacleFileError(label, reason)

    problem = file_size_problem(path, MAX_NPZ_BYTES, "an NPZ obstacles file")
    if problem is not None:
        raise refuse(problem)
    try:
        directory = _directory_bytes(path)
        if directory is not None and directory > MAX_ZIP_DIRECTORY_BYTES:
            raise refuse(
                f"its zip directory takes {directory} bytes; an NPZ obstacles file's takes at "
                f"most {MAX_ZIP_DIRECTORY_BYTES} (it lists at most {len(NPZ_KEYS)} arrays)"
            )
        with zipfile.ZipFile(path) as archive:
            arrays = _read_arrays(archive, refuse)
    except ObstacleFileError:
        raise
    except zipfile.BadZipFile as exc:
        raise refuse(
            f"is not an NPZ file (a zip archive of .npy arrays, as numpy.savez writes): {exc}"
        ) from None
    except (OSError, EOFError, zlib.error, ValueError, NotImplementedError) as exc:
        raise refuse(f"cannot be read: {type(exc).__name__}: {exc}") from None
    return _build(arrays, ranges, refuse)


def save_obstacles_npz(path: Path, obstacles: ObstacleSet, compressed: bool = True) -> None:
    """Write ``obstacles`` as an NPZ obstacles file that reads back in the same order: the
    leading boxes as ``box_min``/``box_max``, every obstacle from the first other one on as
    a hull of its vertices (a box among them reads back as the same box, its faces in the
    hull's order), names kept."""
    others = np.flatnonzero(~obstacles.is_box)
    leading = int(others[0]) if others.size else len(obstacles)
    names = np.array(obstacles.names, dtype=str).reshape(-1)
    arrays: dict[str, Any] = {
        "box_min": obstacles.lower[:leading],
        "box_max": obstacles.upper[:leading],
        "box_names": names[:leading],
    }
    if leading < len(obstacles):
        first = int(obstacles.vertex_starts[leading])
        arrays.update(
            hull_points=obstacles.vertices[first:],
            hull_starts=obstacles.vertex_starts[leading:] - first,
            hull_names=names[leading:],
        )
    save = np.savez_compressed if compressed else np.savez
    with Path(path).open("wb") as handle:
        save(handle, **arrays)


# --- the archive and its arrays --------------------------------------------------------

_END_OF_DIRECTORY = b"PK\x05\x06"
_ZIP64_LOCATOR = b"PK\x06\x07"
_ZIP64_END_OF_DIRECTORY = b"PK\x06\x06"


def _directory_bytes(path: Path) -> int | None:
    """The size of the zip's central directory as its end record states it (zip64 too),
    read from the file's last bytes before ``zipfile`` reads the directory itself; None
    when there is no end record (``zipfile`` then says the file is not a zip)."""
    with path.open("rb") as handle:
        size = handle.seek(0, 2)
        tail_size = min(size, 22 + 65535 + 20)  # the end record, its comment, the locator
        handle.seek(size - tail_size)
        tail = handle.read(tail_size)
        at = tail.rfind(_END_OF_DIRECTORY)
        if at < 0 or len(tail) - at < 22:
            return None
        entries, directory = struct.unpack("<HI", tail[at + 10 : at + 16])
        if entries != 0xFFFF and directory != 0xFFFFFFFF:
            return int(directory)
        locator = tail[at - 20 : at] if at >= 20 else b""
        if not locator.startswith(_ZIP64_LOCATOR):
            return int(directory)
        (offset,) = struct.unpack("<Q", locator[8:16])
        handle.seek(offset)
        record = handle.read(56)
        if len(record) < 56 or not record.startswith(_ZIP64_END_OF_DIRECTORY):
            return None
        (directory64,) = struct.unpack("<Q", record[40:48])
        return int(directory64)


def _read_arrays(
    archive: zipfile.ZipFile, refuse: Callable[[str], ObstacleFileError]
) -> dict[str, NDArray[Any]]:
    """Every array of ``archive``, once its names, sizes and headers have passed."""
    members: dict[str, zipfile.ZipInfo] = {}
    unknown: list[str] = []
    for info in archive.infolist():
        key = info.filename.removesuffix(".npy")
        if not info.filename.endswith(".npy") or key not in NPZ_KEYS:
            unknown.append(info.filename)
        elif key in members:
            raise refuse(f"{key}: the archive holds it twice")
        else:
            members[key] = info
    if unknown:
        raise refuse(
            f"holds unknown arrays {sorted(unknown)}; an obstacles file holds only {list(NPZ_KEYS)}"
        )
    for group in (BOX_KEYS, HULL_KEYS, HALFSPACE_KEYS):
        given = [k for k in group if k in members]
        if given and len(given) != len(group):
            missing = [k for k in group if k not in members]
            raise refuse(f"{given[0]}: given without {missing}; give {list(group)} together")
    for kind, key in NAME_KEYS.items():
        owner = {"box": BOX_KEYS, "hull": HULL_KEYS, "halfspace set": HALFSPACE_KEYS}[kind]
        if key in members and owner[0] not in members:
            raise refuse(f"{key}: names without {list(owner)}")
    if not members:
        raise refuse(
            "holds no obstacle arrays: give box_min and box_max, hull_points and hull_starts, "
            "or halfspace_normals, halfspace_offsets and halfspace_starts"
        )
    for key, info in members.items():
        if info.flag_bits & 0x1:
            raise refuse(f"{key}: the member is encrypted")
    declared = sum(info.file_size for info in members.values())
    if declared > MAX_NPZ_DATA_BYTES:
        raise refuse(
            f"its arrays declare {declared} bytes uncompressed; an obstacles file may declare "
            f"at most {MAX_NPZ_DATA_BYTES} bytes ({mebibytes(MAX_NPZ_DATA_BYTES)}) in all"
        )
    headers = {key: _header(archive, info, key, refuse) for key, info in members.items()}
    _check_headers(headers, refuse)
    out: dict[str, NDArray[Any]] = {}
    for key, info in members.items():
        try:
            with archive.open(info) as handle:
                out[key] = np.lib.format.read_array(handle, allow_pickle=False)
        except (OSError, EOFError, ValueError, zlib.error, zipfile.BadZipFile) as exc:
            raise refuse(f"{key}: cannot be read: {exc}") from None  # e.g. cut short, bad CRC
    return out


def _header(
    archive: zipfile.ZipFile,
    info: zipfile.ZipInfo,
    key: str,
    refuse: Callable[[str], ObstacleFileError],
) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """Shape and dtype of a member, from its ``.npy`` header only; also that the member
    declares room for the data its header promises."""
    with archive.open(info) as handle:
        try:
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
            else:
                raise refuse(f"{key}: .npy format version {version} is not supported (1.0, 2.0)")
            header_bytes = handle.tell()
        except ObstacleFileError:
            raise
        except (zipfile.BadZipFile, zlib.error, OSError) as exc:
            raise refuse(f"{key}: cannot be read: {exc}") from None  # e.g. a bad CRC
        except (ValueError, EOFError, SyntaxError) as exc:
            raise refuse(f"{key}: not a .npy array: {exc}") from None
    if dtype.hasobject:
        raise refuse(
            f"{key}: holds Python objects (dtype {dtype}), which are never loaded; save "
            "numbers as numbers and names as strings, e.g. np.array(names, dtype=str)"
        )
    need = math.prod(int(n) for n in shape) * dtype.itemsize
    if header_bytes + need > info.file_size:
        raise refuse(f"{key}: its header promises {need} bytes of data the member does not hold")
    return tuple(int(n) for n in shape), dtype


def _check_headers(
    headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]],
    refuse: Callable[[str], ObstacleFileError],
) -> None:
    """Dtypes and shapes of the arrays, their lengths against each other, and the
    obstacle counts against their limits, before any data is read."""
    expected = {
        "box_min": ("(n, 3)", 2, _FLOAT_KINDS, "numbers"),
        "box_max": ("(n, 3)", 2, _FLOAT_KINDS, "numbers"),
        "hull_points": ("(V, 3)", 2, _FLOAT_KINDS, "numbers"),
        "hull_starts": ("(m + 1,)", 1, _INT_KINDS, "integers"),
        "halfspace_normals": ("(F, 3)", 2, _FLOAT_KINDS, "numbers"),
        "halfspace_offsets": ("(F,)", 1, _FLOAT_KINDS, "numbers"),
        "halfspace_starts": ("(h + 1,)", 1, _INT_KINDS, "integers"),
        **{key: ("(n,)", 1, "U", "strings") for key in NAME_KEYS.values()},
    }
    for key, (shape, dtype) in headers.items():
        form, ndim, kinds, what = expected[key]
        if dtype.kind not in kinds or dtype.kind == "b":
            raise refuse(f"{key}: dtype {dtype} is not {what}")
        if len(shape) != ndim or (ndim == 2 and shape[1] != 3):
            raise refuse(f"{key}: shape {shape}, expected {form}")
        if key.endswith("_starts") and shape[0] < 1:
            raise refuse(f"{key}: shape {shape}, expected {form}: at least the leading 0")

    def rows(key: str) -> int:
        return headers[key][0][0]

    counts = {"box": 0, "hull": 0, "halfspace set": 0}
    if "box_min" in headers:
        if headers["box_max"][0] != headers["box_min"][0]:
            raise refuse(
                f"box_max: shape {headers['box_max'][0]} differs from box_min's "
                f"{headers['box_min'][0]}: one row of each per box"
            )
        counts["box"] = rows("box_min")
    if "hull_starts" in headers:
        counts["hull"] = rows("hull_starts") - 1
    if "halfspace_starts" in headers:
        if rows("halfspace_offsets") != rows("halfspace_normals"):
            raise refuse(
                f"halfspace_offsets: {rows('halfspace_offsets')} offsets for "
                f"{rows('halfspace_normals')} rows of halfspace_normals: one offset per face"
            )
        counts["halfspace set"] = rows("halfspace_starts") - 1
    for kind, key in NAME_KEYS.items():
        if key in headers and rows(key) != counts[kind]:
            plural = {"box": "boxes"}.get(kind, f"{kind}s")
            raise refuse(f"{key}: {rows(key)} names for {counts[kind]} {plural}: one per {kind}")
    total = sum(counts.values())
    if total > MAX_OBSTACLES:
        raise refuse(f"holds {total} obstacles; an obstacles file may hold at most {MAX_OBSTACLES}")
    general = counts["hull"] + counts["halfspace set"]
    if general > MAX_GENERAL_OBSTACLES:
        raise refuse(
            f"holds {general} hulls and H-forms; an obstacles file may hold at most "
            f"{MAX_GENERAL_OBSTACLES} (boxes, built all at once, up to {MAX_OBSTACLES})"
        )


# --- values and obstacles --------------------------------------------------------------


def _build(
    arrays: dict[str, NDArray[Any]],
    ranges: EntryRanges,
    refuse: Callable[[str], ObstacleFileError],
) -> ObstacleSet:
    names = {
        kind: _names(arrays[key], key, ranges, refuse) if key in arrays else None
        for kind, key in NAME_KEYS.items()
    }
    parts: list[ObstacleSet] = []
    if "box_min" in arrays:
        parts.append(_boxes(arrays, names["box"], ranges, refuse))
    if "hull_points" in arrays:
        parts.append(_hulls(arrays, names["hull"], ranges, refuse))
    if "halfspace_normals" in arrays:
        parts.append(_halfspace_sets(arrays, names["halfspace set"], ranges, refuse))
    return ObstacleSet.concatenate(parts)


def _names(
    values: NDArray[Any],
    key: str,
    ranges: EntryRanges,
    refuse: Callable[[str], ObstacleFileError],
) -> list[str]:
    lengths = np.char.str_len(values) if values.size else np.zeros(0, dtype=int)
    long = np.flatnonzero(lengths > ranges.name_length)
    if long.size:
        k = int(long[0])
        raise refuse(
            f"{key}: entry {k} = {short_repr(str(values[k]))} has {int(lengths[k])} characters; "
            f"a name has at most {ranges.name_length}"
        )
    return [str(v) for v in values.tolist()]


def _labelled(names: list[str] | None, kind: str, count: int) -> list[str]:
    """Each obstacle's name: its own, else ``obstacles_file.<kind>.<k>``."""
    tag = {"box": "box", "hull": "hull", "halfspace set": "halfspaces"}[kind]
    return [
        names[k] if names is not None and names[k] else f"{FIELD}.{tag}.{k}" for k in range(count)
    ]


def _first_bad_row(values: NDArray[np.float64], limit: float) -> tuple[int, str] | None:
    """The first row of ``values`` (n, d) with a non-finite entry or one beyond ``limit``,
    and which, or None."""
    finite = np.asarray(np.isfinite(values).all(axis=1))
    inside = (np.abs(np.where(np.isfinite(values), values, 0.0)) <= limit).all(axis=1)
    bad = np.flatnonzero(~(finite & inside))
    if not bad.size:
        return None
    k = int(bad[0])
    return k, "must be finite numbers" if not finite[k] else f"must lie in [-{limit:g}, {limit:g}]"


def _boxes(
    arrays: dict[str, NDArray[Any]],
    names: list[str] | None,
    ranges: EntryRanges,
    refuse: Callable[[str], ObstacleFileError],
) -> ObstacleSet:
    lower = arrays["box_min"].astype(np.float64)
    upper = arrays["box_max"].astype(np.float64)
    corners = np.hstack([lower, upper])
    bad = _first_bad_row(corners, ranges.coordinate)
    if bad is not None:
        k, reason = bad
        raise refuse(
            f"box {k}: min = {lower[k].tolist()}, max = {upper[k].tolist()}: coordinates "
            f"[m] {reason}"
        )
    labels = _labelled(names, "box", lower.shape[0])
    thin = np.flatnonzero(np.any(upper - lower <= BOX_MIN_EXTENT, axis=1))
    if thin.size:
        k = int(thin[0])
        try:
            Polytope.from_box(lower[k], upper[k], name=labels[k])
        except GeometryError as exc:
            raise refuse(_geometry_reason(f"box {k}", labels[k], "max", exc)) from None
    return ObstacleSet.from_boxes(lower, upper, names=labels)


def _geometry_reason(entry: str, name: str, part: str, error: GeometryError) -> str:
    """``entry: part = value: reason`` of ``error``, raised by building the obstacle
    ``name``: the error's field is the obstacle's own part (``max``, ``Theta[2]``) after its
    name, or the name alone for the whole shape, which ``part`` then names."""
    where = error.field.removeprefix(name).lstrip(".") or part
    return f"{entry}: {where} = {short_repr(error.value)}: {error.reason}"


def _starts(
    starts: NDArray[Any], key: str, total: int, refuse: Callable[[str], ObstacleFileError]
) -> NDArray[np.int64]:
    """``starts`` checked: from 0 to ``total`` (the rows of the data), never decreasing."""
    out = starts.astype(np.int64)
    if int(starts[0]) != 0:
        raise refuse(f"{key}: entry 0 = {int(starts[0])}; the first start is 0")
    if int(starts[-1]) != total or out[-1] != starts[-1]:
        raise refuse(
            f"{key}: the last entry is {int(starts[-1])}; it must be the number of rows, {total}"
        )
    back = np.flatnonzero(np.diff(out) < 0)
    if back.size:
        k = int(back[0])
        raise refuse(
            f"{key}: entry {k + 1} = {int(out[k + 1])} is less than entry {k} = {int(out[k])}; "
            "starts never decrease"
        )
    return out


def _hulls(
    arrays: dict[str, NDArray[Any]],
    names: list[str] | None,
    ranges: EntryRanges,
    refuse: Callable[[str], ObstacleFileError],
) -> ObstacleSet:
    points = arrays["hull_points"].astype(np.float64)
    starts = _starts(arrays["hull_starts"], "hull_starts", points.shape[0], refuse)
    bad = _first_bad_row(points, ranges.coordinate)
    if bad is not None:
        row, reason = bad
        k = int(np.searchsorted(starts, row, side="right")) - 1
        raise refuse(
            f"hull {k}: point {row - int(starts[k])} (hull_points row {row}) = "
            f"{points[row].tolist()}: coordinates [m] {reason}"
        )
    labels = _labelled(names, "hull", starts.shape[0] - 1)
    hulls: list[Polytope] = []
    for k, label in enumerate(labels):
        pts = points[starts[k] : starts[k + 1]]
        try:
            hulls.append(Polytope.from_vertices(pts, name=label))
        except GeometryError as exc:
            raise refuse(_geometry_reason(f"hull {k}", label, "points", exc)) from None
    return ObstacleSet.from_polytopes(hulls)


def _halfspace_sets(
    arrays: dict[str, NDArray[Any]],
    names: list[str] | None,
    ranges: EntryRanges,
    refuse: Callable[[str], ObstacleFileError],
) -> ObstacleSet:
    normals = arrays["halfspace_normals"].astype(np.float64)
    offsets = arrays["halfspace_offsets"].astype(np.float64)
    starts = _starts(arrays["halfspace_starts"], "halfspace_starts", normals.shape[0], refuse)
    for values, key, limit in (
        (normals, "halfspace_normals", ranges.normal),
        (offsets[:, None], "halfspace_offsets", ranges.offset),
    ):
        bad = _first_bad_row(values, limit)
        if bad is not None:
            row, reason = bad
            k = int(np.searchsorted(starts, row, side="right")) - 1
            raise refuse(
                f"halfspace set {k}: face {row - int(starts[k])} ({key} row {row}) = "
                f"{values[row].tolist()}: {reason}"
            )
    labels = _labelled(names, "halfspace set", starts.shape[0] - 1)
    sets: list[Polytope] = []
    for k, label in enumerate(labels):
        rows = slice(int(starts[k]), int(starts[k + 1]))
        try:
            sets.append(Polytope.from_halfspaces(normals[rows], offsets[rows], name=label))
        except GeometryError as exc:
            raise refuse(_geometry_reason(f"halfspace set {k}", label, "offsets", exc)) from None
    return ObstacleSet.from_polytopes(sets)


# --- YAML obstacles files ----------------------------------------------------------------

ENTRY_RANGES = EntryRanges(
    coordinate=COORDINATE_LIMIT,
    normal=NORMAL_LIMIT,
    offset=OFFSET_LIMIT,
    name_length=MAX_NAME_LENGTH,
)
"""The ranges of an NPZ obstacles file's numbers: those of ``obstacles`` entries."""

_OBSTACLE_ENTRIES = TypeAdapter(list[ObstacleSpec])


def load_obstacles_file(path: Path) -> ObstacleSet:
    """The obstacles of an obstacles file, NPZ or YAML by its suffix (docs/scenarios.md
    §4), in its order; any problem raises an :class:`ObstacleFileError` naming the file
    and its first bad entry, and nothing is returned.

    The last few files read are kept, by path, size and modification time, so that the
    runs of a sweep (each its own scenario, in one worker) read a city once; an
    ObstacleSet is immutable, so they may share it."""
    try:
        info = path.stat()
    except (OSError, ValueError):
        return _read_obstacles_file(path)  # which says what is wrong
    return _kept_obstacles_file(str(path.absolute()), info.st_size, info.st_mtime_ns)


@functools.lru_cache(maxsize=2)
def _kept_obstacles_file(path: str, size: int, mtime_ns: int) -> ObstacleSet:
    return _read_obstacles_file(Path(path))


def _read_obstacles_file(path: Path) -> ObstacleSet:
    if path.suffix.lower() == ".npz":
        return read_npz_obstacles(path, ENTRY_RANGES)
    return read_yaml_obstacles(path)


def read_yaml_obstacles(path: Path) -> ObstacleSet:
    """The obstacles of a YAML obstacles file: a list of entries exactly like the items of
    ``obstacles`` (``{name, box}``, ``{name, vertices}``, ``{name, halfspaces}``), read
    under the scenario's limits (:func:`read_text_file`, :func:`safe_load`) and named
    ``name``, else ``obstacles_file.<index>``."""
    label = str(path)

    def refuse(reason: str) -> ObstacleFileError:
        return ObstacleFileError(label, reason)

    try:
        data = safe_load(read_text_file(path, FIELD, "a YAML obstacles file"), label)
    except ScenarioError as exc:
        raise refuse(exc.reason) from None
    if not isinstance(data, list):
        raise refuse(
            f"holds a {type(data).__name__} at its top level; a YAML obstacles file is a list "
            "of obstacle entries, each like an item of obstacles: ({name, box}, ...)"
        )
    if len(data) > MAX_OBSTACLES:
        raise refuse(
            f"holds {len(data)} obstacles; an obstacles file may hold at most {MAX_OBSTACLES}"
        )
    general = sum(1 for entry in data if not (isinstance(entry, dict) and "box" in entry))
    if general > MAX_GENERAL_OBSTACLES:
        raise refuse(
            f"holds {general} obstacles other than boxes; an obstacles file may hold at most "
            f"{MAX_GENERAL_OBSTACLES} (boxes, built all at once, up to {MAX_OBSTACLES})"
        )
    try:
        specs = _OBSTACLE_ENTRIES.validate_python(data)
    except ValidationError as exc:
        raise refuse(_first_entry_problem(exc)) from None
    except RecursionError:
        raise refuse("nested too deeply to be a list of obstacles") from None
    try:
        return build_obstacle_specs(specs, FIELD)
    except ConfigError as exc:
        index, _, part = exc.field.removeprefix(f"{FIELD}.").partition(".")
        raise refuse(f"entry {index}: {part} = {short_repr(exc.value)}: {exc.reason}") from None


def _first_entry_problem(error: ValidationError) -> str:
    """``entry 3: box.max = [1, 2]: reason``, the first problem of a list of entries."""
    item = error.errors()[0]
    index, *rest = item["loc"] or ("?",)
    value = item.get("input")
    if item["type"] == "missing" and isinstance(value, dict):
        value = MISSING
    where = ".".join(str(p) for p in rest)
    return f"entry {index}{': ' + where if where else ''} = {short_repr(value)}: {item['msg']}"
