"""What the controller hands the compiled step (``step_kernel``): named slots and records.

Two small arrays change during a flight and are read by index in the kernels: the step's
settings (float) and its progress codes (int). Their slots are named here once, by the field
order of :class:`StepSettings`, :class:`StepProgress` and :class:`CommandSettings`; the
controller fills them through those types and the kernels read them through the slot
constants below (``tests/test_kernel_state.py`` checks that both sides agree).

Every other array the step reads or writes is allocated once per controller and grouped in
a record (a numba ``StructRef``): :class:`ObstacleArrays`, :class:`GridArrays`,
:class:`ModelArrays`, :class:`CorridorArrays`, and per kernel :class:`FaceStepArrays`,
:class:`AvoidingStepArrays` and :class:`CommandArrays`, and :class:`MovingArrays` (the
stage obstacles of ``guidance.moving``, handed to the separating step beside its record).
A record holds references to the controller's own numpy arrays (writes on either side are
seen by the other), is built once at construction by a ``make_*`` function here, and is
cheaper to pass than its arrays one by one (one object to unbox per record: ~1.3 us a call
for the step's 30 arrays, where numba's ``NamedTuple`` of arrays costs ~8 us more; measured
with numba 0.68). The field types are exact (C-contiguous, writable), so a record is built
from :func:`own` arrays.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba.core.types
import numba.experimental.structref
import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.compilation import compiled

# numba's own annotations are partial: the record machinery is used untyped.
types: Any = numba.core.types
structref: Any = numba.experimental.structref


def own(a: ArrayLike, dtype: type = np.float64) -> NDArray[Any]:
    """A private, writable, C-contiguous copy of ``a`` (the records' field types)."""
    return np.array(a, dtype=dtype, order="C")


# --- slots of the arrays read by index --------------------------------------------------


class StepSettings(NamedTuple):
    """The float settings of one step, in slot order (``FaceStepArrays.settings``,
    ``AvoidingStepArrays.settings``). The face mode reads the first five."""

    speed: float
    """``v`` [m/s], the reference speed (a timed mission's leg speed, set each step)."""
    detection_radius: float
    """``lambda`` [m], waypoint switching ([4.27])."""
    period: float
    """``T`` [s]."""
    perception_radius: float
    """``beta`` [m]; 0 switches avoidance off."""
    face_margin: float
    """[m] added to every imposed face offset (``ControllerConfig.face_margin``)."""
    braking_fraction: float
    """``f`` in (0, 1], the braking reference's share of the acceleration box."""
    braking_buffer: float
    """[m] ``avoidance.BRAKING_BUFFER``, kept beyond the margin when braking."""
    mode: float
    """``step_kernel.MODE_SEPARATING`` or ``MODE_CORRIDOR`` (a float slot)."""
    max_obstacles: float
    """``K``, the nearest perceived obstacles that get separating rows (a float slot)."""
    max_moving_obstacles: float
    """``K_m``, the nearest perceived stage obstacles (``guidance.moving``) that get
    separating rows (a float slot)."""
    pyramid_slope: float = 0.0
    """``k = tan(phi) / sqrt(2)`` of the tilt pyramid (docs/method.md §8.2); 0: a box, no
    pyramid rows."""
    pyramid_bound: float = 0.0
    """``k g``: the pyramid rows' bound at zero input (apex ``-g e3``)."""

    def array(self) -> NDArray[np.float64]:
        return own(self)


class StepProgress(NamedTuple):
    """The int progress codes carried between steps, in slot order."""

    target: int
    """0-based index of the target waypoint."""
    finished: int
    """1 once the last waypoint is reached (or while holding: the hover reference)."""
    perceived_before: int
    """Face mode: obstacles perceived at the last step (their rows of ``perceived``)."""
    leg: int
    """Avoiding modes: the corridor leg flown."""
    has_plan: int
    """Avoiding modes: 1 once ``plan`` holds the last step's predicted positions."""
    rows_before: int
    """Avoiding modes: separating rows at the last step (-1 before the first)."""

    def array(self) -> NDArray[np.int64]:
        return own(self, np.int64)


class CommandSettings(NamedTuple):
    """The float settings of ``step_kernel.finish_step``, in slot order."""

    period: float
    """``T`` [s] (the braking fallback ``-v / T``)."""
    mass: float
    """[kg]."""
    heading: float
    """``psi`` [rad]."""
    gravity: float
    """[m/s^2]."""
    clip_slope: float = 0.0
    """``k`` of the tilt pyramid (the clip of x, y; apex ``-g e3``); 0: a box."""

    def array(self) -> NDArray[np.float64]:
        return own(self)


SPEED, DETECTION_RADIUS, PERIOD, PERCEPTION_RADIUS, FACE_MARGIN = range(5)
BRAKING_FRACTION, BRAKING_BUFFER, MODE, MAX_OBSTACLES, MAX_MOVING_OBSTACLES = range(5, 10)
TARGET, FINISHED, PERCEIVED_BEFORE, LEG, HAS_PLAN, ROWS_BEFORE = range(6)
COMMAND_PERIOD, MASS, HEADING, GRAVITY = range(4)
PYRAMID_SLOPE, PYRAMID_BOUND = range(10, 12)
CLIP_SLOPE = 4
"""Slot indices, by the field order above (``tests/test_kernel_state.py`` checks it)."""


# --- records of arrays --------------------------------------------------------------------

_F1, _F2, _F3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
_I1, _I2, _B1 = types.int64[::1], types.int64[:, ::1], types.boolean[::1]


@structref.register
class _ObstacleArraysType(types.StructRef):  # type: ignore[misc]
    pass


class ObstacleArrays(structref.StructRefProxy):  # type: ignore[misc]
    """All obstacles' faces stacked (``world.ObstacleSet``): ``normals`` (n_faces, 3),
    ``offsets`` (n_faces,), obstacle ``i`` owning faces ``starts[i]:starts[i + 1]``;
    ``boxes`` ``[lower; upper]`` corners (p, 2, 3), exact where ``is_box`` (p,);
    ``face_axis`` ``step_kernel.face_axis_codes(normals)``; ``centres`` (p, 3) strictly
    interior points (where projections start); ``spheres`` (p, 4) a centre and the radius of
    a ball holding the obstacle (a quick distance bound)."""

    __slots__ = ()


OBSTACLE_ARRAYS = _ObstacleArraysType(
    [
        ("normals", _F2),
        ("offsets", _F1),
        ("starts", _I1),
        ("boxes", _F3),
        ("is_box", _B1),
        ("face_axis", _I1),
        ("centres", _F2),
        ("spheres", _F2),
    ],
)
structref.define_boxing(_ObstacleArraysType, ObstacleArrays)


@compiled
def make_obstacle_arrays(
    normals: Any,
    offsets: Any,
    starts: Any,
    boxes: Any,
    is_box: Any,
    face_axis: Any,
    centres: Any,
    spheres: Any,
) -> ObstacleArrays:
    record = structref.new(OBSTACLE_ARRAYS)
    record.normals = normals
    record.offsets = offsets
    record.starts = starts
    record.boxes = boxes
    record.is_box = is_box
    record.face_axis = face_axis
    record.centres = centres
    record.spheres = spheres
    return record


@structref.register
class _GridArraysType(types.StructRef):  # type: ignore[misc]
    pass


class GridArrays(structref.StructRefProxy):  # type: ignore[misc]
    """The obstacles' spatial index (``world.spatial_index.ObstacleGrid``: ``params``,
    ``starts``, ``items``, padded boxes ``lower``, ``upper``) and this controller's query
    ``stamps`` (p + 1,), the arguments of ``grid_query`` in its order."""

    __slots__ = ()


GRID_ARRAYS = _GridArraysType(
    [
        ("params", _F1),
        ("starts", _I1),
        ("items", _I1),
        ("lower", _F2),
        ("upper", _F2),
        ("stamps", _I1),
    ],
)
structref.define_boxing(_GridArraysType, GridArrays)


@compiled
def make_grid_arrays(
    params: Any, starts: Any, items: Any, lower: Any, upper: Any, stamps: Any
) -> GridArrays:
    record = structref.new(GRID_ARRAYS)
    record.params = params
    record.starts = starts
    record.items = items
    record.lower = lower
    record.upper = upper
    record.stamps = stamps
    return record


@structref.register
class _ModelArraysType(types.StructRef):  # type: ignore[misc]
    pass


class ModelArrays(structref.StructRefProxy):  # type: ignore[misc]
    """The prediction matrices ``F`` (3N, 9), ``G`` (3N, 3M) (docs/method.md §2); ``Linv``
    ``L^-1`` (3M, 3M) with ``L L' = 2 H`` and ``GL`` ``G L^-T`` (3N, 3M), the QP in ``w = L'
    dU`` (``solver``; empty (0, 0) in face mode); ``limits`` rows ``r_min, r_max, u_min,
    u_max`` (4, 3); in the per-stage modes four more rows: the braking box's lower and upper
    bounds [m/s^2] and its pyramid's apex: the acceleration limits shifted by the known
    steady disturbance, and an eighth, the acceleration limits' own apex (8, 3). Under the
    tilt pyramid the x, y acceleration bounds are -+inf (``AccelerationBox.rows_lower``):
    its rows bound them."""

    __slots__ = ()


MODEL_ARRAYS = _ModelArraysType(
    [("F", _F2), ("G", _F2), ("Linv", _F2), ("GL", _F2), ("limits", _F2)],
)
structref.define_boxing(_ModelArraysType, ModelArrays)


@compiled
def make_model_arrays(F: Any, G: Any, Linv: Any, GL: Any, limits: Any) -> ModelArrays:
    record = structref.new(MODEL_ARRAYS)
    record.F = F
    record.G = G
    record.Linv = Linv
    record.GL = GL
    record.limits = limits
    return record


@structref.register
class _CorridorArraysType(types.StructRef):  # type: ignore[misc]
    pass


class CorridorArrays(structref.StructRefProxy):  # type: ignore[misc]
    """Every leg's corridor ``A y <= b`` (unit rows) stacked: ``normals`` (m, 3),
    ``offsets`` (m,); leg ``j`` owns rows ``starts[j]:starts[j + 1]``."""

    __slots__ = ()


CORRIDOR_ARRAYS = _CorridorArraysType([("normals", _F2), ("offsets", _F1), ("starts", _I1)])
structref.define_boxing(_CorridorArraysType, CorridorArrays)


@compiled
def make_corridor_arrays(normals: Any, offsets: Any, starts: Any) -> CorridorArrays:
    record = structref.new(CORRIDOR_ARRAYS)
    record.normals = normals
    record.offsets = offsets
    record.starts = starts
    return record


@structref.register
class _FaceStepArraysType(types.StructRef):  # type: ignore[misc]
    pass


class FaceStepArrays(structref.StructRefProxy):  # type: ignore[misc]
    """What ``step_kernel.prepare_step`` (face mode) reads and writes besides the measured
    state, the waypoints and the reference.

    Fields: ``settings`` (:class:`StepSettings`), ``progress`` (:class:`StepProgress`,
    updated), ``memory`` ``[x_{k-1} (6); u_{k-1} (3)]`` (read), ``kept`` the face chosen per
    obstacle at the last step, -1 if not perceived (p,) (updated); ``model``, ``obstacles``,
    ``grid``; ``candidates`` (p,) scratch; outputs ``free_response`` ``f_k`` (3N,),
    ``linear`` ``-2 b_k`` (3M,), ``upper``, ``lower`` (the row bounds), ``perceived`` rows
    ``[obstacle, face, rule code, general]`` (p, 4) and ``distances`` [m] (p,)."""

    __slots__ = ()


FACE_STEP_ARRAYS = _FaceStepArraysType(
    [
        ("settings", _F1),
        ("progress", _I1),
        ("memory", _F1),
        ("kept", _I1),
        ("model", MODEL_ARRAYS),
        ("obstacles", OBSTACLE_ARRAYS),
        ("grid", GRID_ARRAYS),
        ("candidates", _I1),
        ("free_response", _F1),
        ("linear", _F1),
        ("upper", _F1),
        ("lower", _F1),
        ("perceived", _I2),
        ("distances", _F1),
    ],
)
structref.define_boxing(_FaceStepArraysType, FaceStepArrays)


@compiled
def make_face_step_arrays(
    settings: Any,
    progress: Any,
    memory: Any,
    kept: Any,
    model: Any,
    obstacles: Any,
    grid: Any,
    candidates: Any,
    free_response: Any,
    linear: Any,
    upper: Any,
    lower: Any,
    perceived: Any,
    distances: Any,
) -> FaceStepArrays:
    record = structref.new(FACE_STEP_ARRAYS)
    record.settings = settings
    record.progress = progress
    record.memory = memory
    record.kept = kept
    record.model = model
    record.obstacles = obstacles
    record.grid = grid
    record.candidates = candidates
    record.free_response = free_response
    record.linear = linear
    record.upper = upper
    record.lower = lower
    record.perceived = perceived
    record.distances = distances
    return record


@structref.register
class _AvoidingStepArraysType(types.StructRef):  # type: ignore[misc]
    pass


class AvoidingStepArrays(structref.StructRefProxy):  # type: ignore[misc]
    """What ``step_kernel.prepare_avoiding_step`` (separating, corridor) reads and writes
    besides the measured state, the waypoints and the reference.

    Fields: ``settings``, ``progress``, ``memory``, ``model``, ``obstacles``, ``grid``,
    ``candidates`` as in :class:`FaceStepArrays`; ``plan`` the last step's predicted
    positions (N, 3) (read if ``progress[HAS_PLAN]``); ``corridors``; outputs
    ``free_response`` (3N,), ``linear`` the linear term in ``w`` (3M,), ``upper``, ``lower``
    (the row bounds), ``rows`` the separating rows in ``w`` (2KN, 3M), ``stage_normals`` (N,
    2K, 3) and ``stage_offsets`` (N, 2K) of those rows, ``selected`` the obstacles with rows
    (K,), ``perceived`` the perceived obstacles (p,) and ``distances`` [m] (p,) theirs,
    ``speeds`` ``[reference speed of the first stage, speed cap]``."""

    __slots__ = ()


AVOIDING_STEP_ARRAYS = _AvoidingStepArraysType(
    [
        ("settings", _F1),
        ("progress", _I1),
        ("memory", _F1),
        ("model", MODEL_ARRAYS),
        ("obstacles", OBSTACLE_ARRAYS),
        ("grid", GRID_ARRAYS),
        ("candidates", _I1),
        ("plan", _F2),
        ("corridors", CORRIDOR_ARRAYS),
        ("free_response", _F1),
        ("linear", _F1),
        ("upper", _F1),
        ("lower", _F1),
        ("rows", _F2),
        ("stage_normals", _F3),
        ("stage_offsets", _F2),
        ("selected", _I1),
        ("perceived", _I1),
        ("distances", _F1),
        ("speeds", _F1),
    ],
)
structref.define_boxing(_AvoidingStepArraysType, AvoidingStepArrays)


# 20 positional parameters: a record's constructor takes each of its fields once, in order.
@compiled
def make_avoiding_step_arrays(
    settings: Any,
    progress: Any,
    memory: Any,
    model: Any,
    obstacles: Any,
    grid: Any,
    candidates: Any,
    plan: Any,
    corridors: Any,
    free_response: Any,
    linear: Any,
    upper: Any,
    lower: Any,
    rows: Any,
    stage_normals: Any,
    stage_offsets: Any,
    selected: Any,
    perceived: Any,
    distances: Any,
    speeds: Any,
) -> AvoidingStepArrays:
    record = structref.new(AVOIDING_STEP_ARRAYS)
    record.settings = settings
    record.progress = progress
    record.memory = memory
    record.model = model
    record.obstacles = obstacles
    record.grid = grid
    record.candidates = candidates
    record.plan = plan
    record.corridors = corridors
    record.free_response = free_response
    record.linear = linear
    record.upper = upper
    record.lower = lower
    record.rows = rows
    record.stage_normals = stage_normals
    record.stage_offsets = stage_offsets
    record.selected = selected
    record.perceived = perceived
    record.distances = distances
    record.speeds = speeds
    return record


@structref.register
class _MovingArraysType(types.StructRef):  # type: ignore[misc]
    pass


class MovingArrays(structref.StructRefProxy):  # type: ignore[misc]
    """The stage obstacles (``guidance.moving.StageObstacles``) of one separating step:
    ``shapes`` an :class:`ObstacleArrays` of the n shapes about their reference points;
    ``poses`` their translations [m] (n, N + 1, 3), now then at every stage; ``relative``
    scratch (N + 1, 3) (a path seen from one shape); outputs ``perceived`` (n,) the
    perceived shapes (index order) and ``distances`` [m] (n,) theirs, ``selected`` (K_m,)
    the shapes with rows (index order)."""

    __slots__ = ()


MOVING_ARRAYS = _MovingArraysType(
    [
        ("shapes", OBSTACLE_ARRAYS),
        ("poses", _F3),
        ("relative", _F2),
        ("perceived", _I1),
        ("distances", _F1),
        ("selected", _I1),
    ],
)
structref.define_boxing(_MovingArraysType, MovingArrays)


@compiled
def make_moving_arrays(
    shapes: Any, poses: Any, relative: Any, perceived: Any, distances: Any, selected: Any
) -> MovingArrays:
    record = structref.new(MOVING_ARRAYS)
    record.shapes = shapes
    record.poses = poses
    record.relative = relative
    record.perceived = perceived
    record.distances = distances
    record.selected = selected
    return record


@structref.register
class _CommandArraysType(types.StructRef):  # type: ignore[misc]
    pass


class CommandArrays(structref.StructRefProxy):  # type: ignore[misc]
    """What ``step_kernel.finish_step`` reads and writes besides the step's own outputs:
    ``memory`` (written: ``[x_k; u_k]``), ``limits`` (4, 3) (as in :class:`ModelArrays`),
    ``settings`` (:class:`CommandSettings`), ``free_response`` (3N,) and ``G`` (3N, 3M)."""

    __slots__ = ()


COMMAND_ARRAYS = _CommandArraysType(
    [("memory", _F1), ("limits", _F2), ("settings", _F1), ("free_response", _F1), ("G", _F2)],
)
structref.define_boxing(_CommandArraysType, CommandArrays)


@compiled
def make_command_arrays(
    memory: Any, limits: Any, settings: Any, free_response: Any, G: Any
) -> CommandArrays:
    record = structref.new(COMMAND_ARRAYS)
    record.memory = memory
    record.limits = limits
    record.settings = settings
    record.free_response = free_response
    record.G = G
    return record
