"""The controller's per-step arithmetic, compiled: one call before the QP solve, one after.

:func:`prepare_step` does for one sample what ``mission.advance_target`` [4.27],
``mission.reference_horizon`` [4.24-4.25], ``avoidance.ObstacleField.choose_faces`` (eq. 4.20
and the face rule) and the filling of the QP vectors of ``solver`` (docs/method.md §3, §6) do;
:func:`finish_step` applies the first increment and does what
``commands.command_from_acceleration`` does (docs/method.md §6-§7). Those Python functions stay
the readable reference; ``tests/test_step_kernel.py`` checks this mirror against them on
random data and on every step of real runs. In Python each of those small-array steps
costs more in interpreter overhead than in arithmetic, which is why the two are fused here.

Faces whose normal is a coordinate axis (``+-e_a``: every face of a box) are folded into the
environment rows: ``e_a . y >= c`` is the row ``r_min,a <= y_a`` with a tighter bound, so the
QP keeps the same rows whichever of those faces is chosen, and DAQP never re-factors for
them (see ``solver``). Other faces ("general") get rows of their own, after the thrust rows.
Under the tilt pyramid (docs/method.md §8.2) the thrust rows are the box's (z bounds only)
followed by the pyramid's four rows per stage; both step kernels write their bounds
(``_box_and_thrust_bounds``), :func:`finish_step` clips into it and the braking rule uses
its authority (:func:`pyramid_authority`).

The ``separating`` and ``corridor`` modes have their own :func:`prepare_avoiding_step` (and
share :func:`finish_step`): perception in a tube about the previous plan, the exact
projection onto a polytope (:func:`project_polytope`), the separating or corridor rows (no
folding), the braking reference, and the QP's vectors in ``w = L' dU`` (``solver``).

The controller hands each kernel its arrays as records built once (``kernel_state``), and
reads and fills the settings and progress arrays through the slot names defined there; each
stage of a kernel is a named helper inlined into it (``compilation.inlined``).

Two compiled helpers come from the world layer (the projection
``world.polytope_kernels.project_polytope`` and the grid query
``world.spatial_index.grid_query``, shared with the analysis and the planner); the compile
module's cache key covers the sources a kernel inlines or calls (``compilation``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.guidance.kernel_state import (
    BRAKING_BUFFER,
    BRAKING_FRACTION,
    CLIP_SLOPE,
    COMMAND_PERIOD,
    DETECTION_RADIUS,
    FACE_MARGIN,
    FINISHED,
    GRAVITY,
    HAS_PLAN,
    HEADING,
    LEG,
    MASS,
    MAX_MOVING_OBSTACLES,
    MAX_OBSTACLES,
    MODE,
    PERCEIVED_BEFORE,
    PERCEPTION_RADIUS,
    PERIOD,
    PYRAMID_BOUND,
    PYRAMID_SLOPE,
    ROWS_BEFORE,
    SPEED,
    TARGET,
)
from waypoint_mpc.world.polytope_kernels import point_distance, project_polytope
from waypoint_mpc.world.raycast import polytope_ray_entry
from waypoint_mpc.world.spatial_index import grid_query

ON_FACE_TOLERANCE = 1e-9
"""[m] as ``avoidance._ON_FACE_TOLERANCE`` (a test keeps the two equal)."""

RULE_POSITION_AND_TARGET, RULE_POSITION_ONLY, RULE_INSIDE = 0, 1, 2
"""Codes of ``avoidance.FaceRule``, in the order of its members."""

GENERAL_FACE = -1
"""``face_axis`` code of a face whose normal is not a coordinate axis."""


@inlined
def _switch(
    waypoints: np.ndarray, position: np.ndarray, detection: float, progress: np.ndarray
) -> tuple[int, bool]:
    """Waypoint switching (docs/method.md §5, [4.27]): pass every waypoint whose ball of
    radius ``detection`` holds the position; ``progress[TARGET]``, ``progress[FINISHED]``
    (``kernel_state.StepProgress``) updated and returned."""
    target = progress[TARGET]
    finished = progress[FINISHED] != 0
    if not finished:
        last = waypoints.shape[0] - 1
        while True:
            dx = waypoints[target, 0] - position[0]
            dy = waypoints[target, 1] - position[1]
            dz = waypoints[target, 2] - position[2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) > detection:
                break
            if target == last:
                finished = True
                break
            target += 1
        progress[TARGET] = target
        progress[FINISHED] = 1 if finished else 0
    return target, finished


def face_axis_codes(normals: np.ndarray) -> np.ndarray:
    """Per face (n_faces, 3) unit normal: ``2a`` for ``+e_a``, ``2a + 1`` for ``-e_a``, else
    :data:`GENERAL_FACE`. Only exact axes fold: then the folded row is the same row."""
    codes = np.full(normals.shape[0], GENERAL_FACE, dtype=np.int64)
    if normals.shape[0] == 0:
        return codes
    nonzero = normals != 0.0
    axis = np.argmax(nonzero, axis=1)
    value = normals[np.arange(normals.shape[0]), axis]
    folds = (nonzero.sum(axis=1) == 1) & (np.abs(value) == 1.0)
    codes[folds] = 2 * axis[folds] + np.where(value[folds] > 0.0, 0, 1)
    return codes


@compiled
def choose_face(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    position: np.ndarray,
    target: np.ndarray,
    previous: int,
) -> tuple[int, int]:
    """``avoidance.choose_face`` for the faces ``start:stop`` of the stacked ``normals``:
    (face index within the obstacle, rule code). ``previous < 0``: no previous face."""
    any_both = False
    any_outside = False
    previous_ok = False
    best_margin, best_margin_face = -math.inf, -1
    best_target, best_target_face = -math.inf, -1
    best_position, best_position_face = -math.inf, -1
    for k in range(start, stop):
        sd_p = (
            normals[k, 0] * position[0] + normals[k, 1] * position[1] + normals[k, 2] * position[2]
        ) - offsets[k]
        sd_w = (
            normals[k, 0] * target[0] + normals[k, 1] * target[1] + normals[k, 2] * target[2]
        ) - offsets[k]
        face = k - start
        if best_position_face < 0 or sd_p > best_position:
            best_position, best_position_face = sd_p, face
        if sd_p >= -ON_FACE_TOLERANCE:
            if not any_outside or sd_w > best_target:
                best_target, best_target_face = sd_w, face
            any_outside = True
            if sd_w >= -ON_FACE_TOLERANCE:
                margin = min(sd_p, sd_w)
                if not any_both or margin > best_margin:
                    best_margin, best_margin_face = margin, face
                any_both = True
                if face == previous:
                    previous_ok = True
    if any_both:
        if previous_ok:
            return previous, RULE_POSITION_AND_TARGET
        return best_margin_face, RULE_POSITION_AND_TARGET
    if any_outside:
        return best_target_face, RULE_POSITION_ONLY
    return best_position_face, RULE_INSIDE


# --- helpers shared by the two step kernels ---------------------------------------------


@inlined
def _free_response(
    F: np.ndarray, position: np.ndarray, velocity: np.ndarray, memory: np.ndarray, out: np.ndarray
) -> None:
    """``out = f = F z``, ``z = [x - x_prev; y]`` (docs/method.md §2) (3N,)."""
    z = np.empty(9)
    for a in range(3):
        z[a] = position[a] - memory[a]
        z[3 + a] = velocity[a] - memory[3 + a]
        z[6 + a] = position[a]
    for r in range(out.shape[0]):
        acc = 0.0
        for c in range(9):
            acc += F[r, c] * z[c]
        out[r] = acc


@inlined
def _tracking_term(
    G: np.ndarray, reference: np.ndarray, free_response: np.ndarray, out: np.ndarray
) -> None:
    """``out = b = G'(Yref - f)`` (docs/method.md §6) (3M,); ``G`` is block lower
    triangular, so row ``r`` meets only the first ``3 (r // 3 + 1)`` inputs."""
    n_inputs = out.shape[0]
    for j in range(n_inputs):
        out[j] = 0.0
    for r in range(3 * reference.shape[0]):
        e = reference[r // 3, r % 3] - free_response[r]
        for j in range(min(3 * (r // 3 + 1), n_inputs)):
            out[j] += G[r, j] * e


@inlined
def _box_and_thrust_bounds(
    env_lower: np.ndarray,
    env_upper: np.ndarray,
    free_response: np.ndarray,
    limits: np.ndarray,
    memory: np.ndarray,
    n_inputs: int,
    upper: np.ndarray,
    lower: np.ndarray,
    slope: float,
    bound: float,
) -> int:
    """Bounds of the rows ``[G; T_M; P]`` (docs/method.md §3 ``xi``, §8.2): the environment
    box ``env_lower, env_upper`` (3,) less ``f``, the acceleration box less ``u_{k-1}`` and,
    with the tilt pyramid's ``slope`` ``k > 0``, its four rows per stage ``s u_a - k u_z <=
    k g`` (``bound``) over the cumulative input ``u_j = u_{k-1} + T_j dU``, in the order of
    ``constraints.PYRAMID_FACES``. Returns the first row after them."""
    n_positions = free_response.shape[0]
    for r in range(n_positions):
        upper[r] = env_upper[r % 3] - free_response[r]
        lower[r] = env_lower[r % 3] - free_response[r]
    for j in range(n_inputs):
        a = j % 3
        upper[n_positions + j] = limits[3, a] - memory[6 + a]
        lower[n_positions + j] = limits[2, a] - memory[6 + a]
    row = n_positions + n_inputs
    if slope > 0.0:
        ux, uy, uz = memory[6], memory[7], memory[8]
        for _ in range(n_inputs // 3):
            upper[row] = bound - (ux - slope * uz)
            upper[row + 1] = bound - (-ux - slope * uz)
            upper[row + 2] = bound - (uy - slope * uz)
            upper[row + 3] = bound - (-uy - slope * uz)
            for i in range(4):
                lower[row + i] = -math.inf
            row += 4
    return row


@inlined
def _largest_face_distance(
    normals: np.ndarray, offsets: np.ndarray, start: int, stop: int, p0: float, p1: float, p2: float
) -> float:
    """The largest signed distance [m] of the point ``(p0, p1, p2)`` to the faces
    ``start:stop``: a lower bound of its distance to their polytope (<= 0: inside)."""
    bound = -math.inf
    for k in range(start, stop):
        sd = (normals[k, 0] * p0 + normals[k, 1] * p1 + normals[k, 2] * p2) - offsets[k]
        bound = max(bound, sd)
    return bound


@inlined
def _box_distance(boxes: np.ndarray, i: int, p0: float, p1: float, p2: float) -> float:
    """Distance [m] of the point ``(p0, p1, p2)`` to the box ``boxes[i]`` (closed form)."""
    total = 0.0
    for a in range(3):
        p = p0 if a == 0 else (p1 if a == 1 else p2)
        excess = max(boxes[i, 0, a] - p, p - boxes[i, 1, a], 0.0)
        total += excess * excess
    return math.sqrt(total)


@inlined
def _query_grid(
    grid: Any, query_lower: np.ndarray, query_upper: np.ndarray, candidates: np.ndarray
) -> int:
    """The obstacles whose box meets the box ``query_lower, query_upper`` (``grid_query``)."""
    return grid_query(
        grid.params, grid.starts, grid.items, grid.lower, grid.upper, query_lower, query_upper,
        grid.stamps, candidates,
    )  # fmt: skip


# --- the face mode ---------------------------------------------------------------------


@inlined
def _reference_horizon(
    position: np.ndarray,
    w: np.ndarray,
    finished: bool,
    speed: float,
    period: float,
    reference: np.ndarray,
) -> None:
    """[4.24-4.25]: ``N`` points (N, 3) along the line to ``w`` at ``speed``, stopping
    there; all at ``w`` once finished."""
    N = reference.shape[0]
    ox, oy, oz = w[0] - position[0], w[1] - position[1], w[2] - position[2]
    distance = math.sqrt(ox * ox + oy * oy + oz * oz)
    if finished or distance == 0.0:
        for i in range(N):
            reference[i, 0], reference[i, 1], reference[i, 2] = w[0], w[1], w[2]
    else:
        stride = speed * period
        for i in range(N):
            s = min(float(i + 1) * stride, distance) / distance
            reference[i, 0] = position[0] + s * ox
            reference[i, 1] = position[1] + s * oy
            reference[i, 2] = position[2] + s * oz


@inlined
def _perception_distance(obstacles: Any, i: int, position: np.ndarray, radius: float) -> float:
    """Obstacle ``i``'s distance [m] from the position if it may be within ``radius``
    (eq. 4.20), else inf (a box farther than its largest face distance says)."""
    starts = obstacles.starts
    if obstacles.is_box[i]:
        # The largest face distance bounds the distance from below: skip far boxes.
        bound = _largest_face_distance(
            obstacles.normals, obstacles.offsets, starts[i], starts[i + 1],
            position[0], position[1], position[2],
        )  # fmt: skip
        if bound <= radius:
            return _box_distance(obstacles.boxes, i, position[0], position[1], position[2])
        return math.inf
    return point_distance(
        obstacles.normals, obstacles.offsets, starts[i], starts[i + 1], obstacles.centres[i],
        position,
    )  # fmt: skip


@inlined
def _forget_unperceived(
    kept: np.ndarray,
    before: np.ndarray,
    perceived: np.ndarray,
    n_perceived: int,
) -> None:
    """Clear the kept face of each obstacle perceived before (``before``) but not now
    (``perceived[:n_perceived, 0]``); both ascending."""
    now = 0
    for n in range(before.shape[0]):
        j = before[n]
        while now < n_perceived and perceived[now, 0] < j:
            now += 1
        if now >= n_perceived or perceived[now, 0] != j:
            kept[j] = -1


@inlined
def _perceive_faces(
    state: Any,
    position: np.ndarray,
    w: np.ndarray,
    radius: float,
    margin: float,
    env_lower: np.ndarray,
    env_upper: np.ndarray,
) -> tuple[int, int]:
    """Perception (eq. 4.20) and the face rule for every obstacle within ``radius``, in
    index order: rows of ``state.perceived`` and ``state.distances``, ``state.kept``
    updated; each chosen axis face folded into the environment bounds ``env_lower,
    env_upper`` (3,) (module docstring). Returns (number perceived, general faces)."""
    obstacles, progress, kept = state.obstacles, state.progress, state.kept
    perceived, distances, candidates = state.perceived, state.distances, state.candidates
    offsets, starts, face_axis = obstacles.offsets, obstacles.starts, obstacles.face_axis
    # The last step's perceived obstacles: their kept faces are cleared below unless they
    # are perceived again (every other obstacle's kept face is -1 already).
    n_before = progress[PERCEIVED_BEFORE]
    before = np.empty(n_before, dtype=np.int64)
    for n in range(n_before):
        before[n] = perceived[n, 0]
    n_candidates = 0
    if radius > 0.0:
        query_lower = np.empty(3)
        query_upper = np.empty(3)
        for a in range(3):
            query_lower[a] = position[a] - radius
            query_upper[a] = position[a] + radius
        n_candidates = _query_grid(state.grid, query_lower, query_upper, candidates)
    n_perceived = 0
    n_general = 0
    for c_index in range(n_candidates):
        i = candidates[c_index]
        d = _perception_distance(obstacles, i, position, radius)
        if not d <= radius:
            kept[i] = -1
            continue
        face, rule = choose_face(
            obstacles.normals, offsets, starts[i], starts[i + 1], position, w, kept[i]
        )
        kept[i] = face
        k = starts[i] + face
        code = face_axis[k]
        perceived[n_perceived, 0] = i
        perceived[n_perceived, 1] = face
        perceived[n_perceived, 2] = rule
        perceived[n_perceived, 3] = 1 if code == GENERAL_FACE else 0
        distances[n_perceived] = d
        n_perceived += 1
        c = offsets[k] + margin
        if code == GENERAL_FACE:
            n_general += 1
        elif code % 2 == 0:  # +e_a . y >= c: a lower bound on y_a
            env_lower[code // 2] = max(env_lower[code // 2], c)
        else:  # -e_a . y >= c: y_a <= -c
            env_upper[code // 2] = min(env_upper[code // 2], -c)
    _forget_unperceived(kept, before, perceived, n_perceived)
    progress[PERCEIVED_BEFORE] = n_perceived
    return n_perceived, n_general


@inlined
def _general_face_bounds(
    state: Any, n_perceived: int, n_general: int, margin: float, base: int, N: int
) -> None:
    """Upper bounds of the general faces' rows ``-n . (f_t + G_t dU) <= -c`` (step-major,
    from row ``base``; docs/method.md §3)."""
    obstacles, perceived = state.obstacles, state.perceived
    normals, offsets, starts = obstacles.normals, obstacles.offsets, obstacles.starts
    free_response, upper, lower = state.free_response, state.upper, state.lower
    g = 0
    for n in range(n_perceived):
        if perceived[n, 3] == 0:
            continue
        k = starts[perceived[n, 0]] + perceived[n, 1]
        c = offsets[k] + margin
        for t in range(N):
            row = base + t * n_general + g
            upper[row] = (
                free_response[3 * t] * normals[k, 0]
                + free_response[3 * t + 1] * normals[k, 1]
                + free_response[3 * t + 2] * normals[k, 2]
            ) - c
            lower[row] = -math.inf
        g += 1


@compiled
def prepare_step(
    position: np.ndarray,
    velocity: np.ndarray,
    waypoints: np.ndarray,
    reference: np.ndarray,
    state: Any,
) -> tuple[int, int, bool]:
    """Everything of one face-mode step before the solve, from the measured state.

    Args:
        position, velocity: ``y_k`` [m], ``r'_k`` [m/s] (3,).
        waypoints: (q, 3) [m] (a timed mission's: up to the waypoint the reference stops at).
        reference: (N, 3) [m], written.
        state: ``kernel_state.FaceStepArrays``: the settings, progress (switching, [4.27]),
            the faces kept per obstacle (updated), the model, obstacles and grid (only the
            obstacles whose box meets the ball of radius ``beta`` about the position are
            visited) and the outputs.

    Outputs (written): ``reference``; in ``state``: ``free_response`` ``f_k``; ``linear``
    ``-2 b_k``; ``upper``, ``lower`` bounds of the rows ``[G (env + folded faces); T_M;
    general faces (step-major)]`` (prefix of length 3N + 3M + N n_general); ``perceived``
    rows ``[obstacle, face, rule code, general]`` and ``distances`` [m], one per perceived
    obstacle in index order (read at the next step: the last step's rows).

    Returns:
        (number perceived, number of general faces, whether the folded bounds cross, i.e.
        two chosen faces or a face and the environment leave no room on one axis: then the
        hard QP is infeasible).
    """
    settings, model, memory = state.settings, state.model, state.memory
    free_response, linear = state.free_response, state.linear
    N = reference.shape[0]
    n_inputs = linear.shape[0]
    margin = settings[FACE_MARGIN]

    target, finished = _switch(waypoints, position, settings[DETECTION_RADIUS], state.progress)
    w = waypoints[target]
    _reference_horizon(position, w, finished, settings[SPEED], settings[PERIOD], reference)
    _free_response(model.F, position, velocity, memory, free_response)
    _tracking_term(model.G, reference, free_response, linear)
    for j in range(n_inputs):
        linear[j] *= -2.0

    limits = model.limits
    env_lower = np.empty(3)
    env_upper = np.empty(3)
    for a in range(3):
        env_lower[a] = limits[0, a]
        env_upper[a] = limits[1, a]
    n_perceived, n_general = _perceive_faces(
        state, position, w, settings[PERCEPTION_RADIUS], margin, env_lower, env_upper
    )

    crossing = False
    for a in range(3):
        if env_lower[a] > env_upper[a]:
            crossing = True
    base = _box_and_thrust_bounds(
        env_lower, env_upper, free_response, limits, memory, n_inputs, state.upper, state.lower,
        settings[PYRAMID_SLOPE], settings[PYRAMID_BOUND],
    )  # fmt: skip
    if n_general:
        _general_face_bounds(state, n_perceived, n_general, margin, base, N)
    return n_perceived, n_general, crossing


@compiled
def finish_step(
    position: np.ndarray,
    velocity: np.ndarray,
    dU: np.ndarray,
    fallback: bool,
    state: Any,
    predicted: np.ndarray,
    acceleration: np.ndarray,
    thrust_vector: np.ndarray,
    tilt_axis: np.ndarray,
    attitude: np.ndarray,
) -> tuple[float, float]:
    """Apply ``u_k = u_{k-1} + du_k`` (or the braking fallback ``-v / T``), clipped to the
    acceleration box, and turn it into thrust and attitude commands (docs/method.md §6-§7).

    ``state`` is a ``kernel_state.CommandArrays``. Writes its ``memory`` (now ``[x_k;
    u_k]``), ``predicted`` ``Y_k = f + G dU`` (N, 3) and the command arrays (3,), (3,), (3,),
    (3, 3); returns (thrust magnitude [N], tilt [rad]).
    """
    memory, limits, settings = state.memory, state.limits, state.settings
    free_response, G = state.free_response, state.G
    period, mass = settings[COMMAND_PERIOD], settings[MASS]
    heading, gravity = settings[HEADING], settings[GRAVITY]
    for a in range(3):
        u = -velocity[a] / period if fallback else memory[6 + a] + dU[a]
        acceleration[a] = min(max(u, limits[2, a]), limits[3, a])
    slope = settings[CLIP_SLOPE]
    if slope > 0.0:  # the tilt pyramid about -g e3 at the clipped u_z (AccelerationBox.clip)
        h = slope * (acceleration[2] - (-gravity))
        for a in range(2):
            acceleration[a] = min(max(acceleration[a], 0.0 - h), 0.0 + h)
    for a in range(3):
        memory[a] = position[a]
        memory[3 + a] = velocity[a]
        memory[6 + a] = acceleration[a]

    N = predicted.shape[0]
    n_inputs = dU.shape[0]
    for r in range(3 * N):
        acc = free_response[r]
        for j in range(min(3 * (r // 3 + 1), n_inputs)):
            acc += G[r, j] * dU[j]
        predicted[r // 3, r % 3] = acc

    # docs/method.md §7, written out as in commands.command_from_acceleration.
    fx, fy, fz = (
        mass * acceleration[0],
        mass * acceleration[1],
        mass * (acceleration[2] + gravity),
    )
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    if thrust > 0.0:
        nx, ny, nz = fx / thrust, fy / thrust, fz / thrust
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    tilt = math.acos(min(1.0, max(-1.0, nz)))
    horizontal = math.hypot(nx, ny)
    if horizontal > 1e-12:
        ax, ay = -ny / horizontal, nx / horizontal
    else:
        ax, ay = 1.0, 0.0
    c, s, k = nz, horizontal, 1.0 - nz
    r00, r01, r02 = c + k * ax * ax, k * ax * ay, -s * ay
    r10, r11, r12 = k * ax * ay, c + k * ay * ay, s * ax
    cp, sp = math.cos(heading), math.sin(heading)
    attitude[0, 0] = cp * r00 + sp * r10
    attitude[0, 1] = cp * r01 + sp * r11
    attitude[0, 2] = cp * r02 + sp * r12
    attitude[1, 0] = cp * r10 - sp * r00
    attitude[1, 1] = cp * r11 - sp * r01
    attitude[1, 2] = cp * r12 - sp * r02
    attitude[2, 0] = s * ay
    attitude[2, 1] = -s * ax
    attitude[2, 2] = c
    thrust_vector[0], thrust_vector[1], thrust_vector[2] = fx, fy, fz
    tilt_axis[0], tilt_axis[1], tilt_axis[2] = ax, ay, 0.0
    return thrust, tilt


@compiled
def all_finite(x: np.ndarray) -> bool:
    """True if no entry of ``x`` is NaN or infinite."""
    for value in x:  # noqa: SIM110 (a plain loop compiles to the tightest code)
        if not math.isfinite(value):
            return False
    return True


# --- the separating and corridor modes (``avoidance``, ``mission.braking_reference``) ---

INSIDE_TOLERANCE = 1e-9
"""[m] a point whose largest face signed distance is at most this counts as inside (or on)
an obstacle; its separating half-space is then the nearest face's (``avoidance``)."""

AIM_TOLERANCE = 0.05
"""[m] as ``avoidance.AIM_TOLERANCE``."""

MODE_SEPARATING, MODE_CORRIDOR, MODE_FACE = 0, 1, 2
"""Codes of ``avoidance.AvoidanceMode`` in the settings' ``MODE`` slot (``kernel_state``):
:func:`prepare_avoiding_step` runs the first two; :func:`prepare_step` ignores the slot."""


@compiled
def ray_entry(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    origin: np.ndarray,
    direction: np.ndarray,
) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` to the polytope of faces
    ``start:stop`` (Cyrus-Beck): 0 if ``origin`` is inside, inf if the ray misses it (the
    range sensors' clip, ``world.raycast``, without a range limit)."""
    return polytope_ray_entry(normals, offsets, start, stop, origin, direction, math.inf)


@compiled
def ray_exit(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    origin: np.ndarray,
    direction: np.ndarray,
) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` to the boundary of the
    convex region of faces ``start:stop`` it lies in: 0 if ``origin`` is outside, inf if the
    ray never leaves."""
    t = math.inf
    for k in range(start, stop):
        room = offsets[k] - (
            normals[k, 0] * origin[0] + normals[k, 1] * origin[1] + normals[k, 2] * origin[2]
        )
        if room < 0.0:
            return 0.0
        rate = normals[k, 0] * direction[0] + normals[k, 1] * direction[1]
        rate += normals[k, 2] * direction[2]
        if rate > 0.0:
            t = min(t, room / rate)
    return t


@compiled
def authority(lower: np.ndarray, upper: np.ndarray, d0: float, d1: float, d2: float) -> float:
    """Largest ``t >= 0`` with ``t d`` inside the box ``[lower, upper]`` (which holds 0):
    the acceleration [m/s^2] the box allows along the unit direction ``d``."""
    t = math.inf
    for a in range(3):
        da = d0 if a == 0 else (d1 if a == 1 else d2)
        if da > 1e-12:
            t = min(t, upper[a] / da)
        elif da < -1e-12:
            t = min(t, lower[a] / da)
    return max(t, 0.0)


@compiled
def pyramid_authority(
    lower: np.ndarray,
    upper: np.ndarray,
    apex: np.ndarray,
    slope: float,
    d0: float,
    d1: float,
    d2: float,
) -> float:
    """``AccelerationBox.authority``: :func:`authority` of the box ``[lower, upper]`` and,
    with ``slope`` ``k > 0``, the tilt pyramid's rows ``t (s d_a - k d_z) <= s c_a - k c_z``
    about its ``apex`` ``c`` (3,) (docs/method.md §8.2)."""
    t = authority(lower, upper, d0, d1, d2)
    if slope > 0.0:
        cz = apex[2]
        for face in range(4):
            a = face // 2
            sign = 1.0 if face % 2 == 0 else -1.0
            da = d0 if a == 0 else d1
            rate = sign * da - slope * d2
            if rate > 1e-12:
                t = min(t, (sign * apex[a] - slope * cz) / rate)
    return max(t, 0.0)


@compiled
def corner_speed(
    waypoints: np.ndarray,
    target: int,
    lower: np.ndarray,
    upper: np.ndarray,
    apex: np.ndarray,
    slope: float,
    fraction: float,
    tolerance: float,
) -> float:
    """Speed [m/s] at which the turn at waypoint ``target`` can be taken: the velocity part
    that the outgoing leg does not keep, ``v (e_in - max(0, e_in . e_out) e_out)``, must be
    cancelled within ``tolerance`` [m] at ``fraction`` of the box's authority against it
    (``mission.braking_reference``). inf for a straight continuation."""
    i0 = waypoints[target, 0] - waypoints[target - 1, 0]
    i1 = waypoints[target, 1] - waypoints[target - 1, 1]
    i2 = waypoints[target, 2] - waypoints[target - 1, 2]
    o0 = waypoints[target + 1, 0] - waypoints[target, 0]
    o1 = waypoints[target + 1, 1] - waypoints[target, 1]
    o2 = waypoints[target + 1, 2] - waypoints[target, 2]
    ni = math.sqrt(i0 * i0 + i1 * i1 + i2 * i2)
    no = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    i0, i1, i2 = i0 / ni, i1 / ni, i2 / ni
    o0, o1, o2 = o0 / no, o1 / no, o2 / no
    kept = max(i0 * o0 + i1 * o1 + i2 * o2, 0.0)
    u0, u1, u2 = i0 - kept * o0, i1 - kept * o1, i2 - kept * o2
    lost = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if lost < 1e-9:
        return math.inf
    a = fraction * pyramid_authority(lower, upper, apex, slope, -u0 / lost, -u1 / lost, -u2 / lost)
    return math.sqrt(2.0 * a * tolerance) / lost


@inlined
def _separating_halfspace(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    box: np.ndarray,
    is_box: bool,
    point: np.ndarray,
    x: np.ndarray,
    active: np.ndarray,
    n_active: int,
    out: np.ndarray,
) -> tuple[float, int]:
    """The half-space ``out[:3] . y >= c`` through the obstacle's point closest to ``point``,
    normal from the obstacle towards it; the nearest face's if the projection hit its
    iteration limit (that face's exterior holds ``point`` too). Returns (c without margin,
    n_active for a warm start of the next call), n_active -1 when ``x`` is no longer a valid
    start, -2 when ``point`` is inside or on the obstacle (``out`` and c are then the nearest
    face's: the caller decides, see ``avoidance``)."""
    if is_box:  # the clamp, unless inside or within the tolerance of the boundary
        g0 = point[0] - min(max(point[0], box[0, 0]), box[1, 0])
        g1 = point[1] - min(max(point[1], box[0, 1]), box[1, 1])
        g2 = point[2] - min(max(point[2], box[0, 2]), box[1, 2])
        if max(abs(g0), abs(g1), abs(g2)) > INSIDE_TOLERANCE:
            gap = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            out[0], out[1], out[2] = g0 / gap, g1 / gap, g2 / gap
            x0, x1, x2 = point[0] - g0, point[1] - g1, point[2] - g2
            return out[0] * x0 + out[1] * x1 + out[2] * x2, 0
    best, best_face = -math.inf, start
    for k in range(start, stop):
        sd = (
            normals[k, 0] * point[0] + normals[k, 1] * point[1] + normals[k, 2] * point[2]
        ) - offsets[k]
        if sd > best:
            best, best_face = sd, k
    if best > INSIDE_TOLERANCE and not is_box:
        n_w = project_polytope(normals, offsets, start, stop, point, x, active, n_active)
        if n_w >= 0:
            g0, g1, g2 = point[0] - x[0], point[1] - x[1], point[2] - x[2]
            gap = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            if gap > 0.0:
                out[0], out[1], out[2] = g0 / gap, g1 / gap, g2 / gap
                return out[0] * x[0] + out[1] * x[1] + out[2] * x[2], n_w
    out[0] = normals[best_face, 0]
    out[1] = normals[best_face, 1]
    out[2] = normals[best_face, 2]
    return offsets[best_face], (-1 if best > INSIDE_TOLERANCE else -2)


@compiled
def _line_blocked(
    normals: np.ndarray,
    offsets: np.ndarray,
    starts: np.ndarray,
    perceived: np.ndarray,
    n_perceived: int,
    origin: np.ndarray,
    point: np.ndarray,
) -> bool:
    """A perceived obstacle (``perceived[:n_perceived]``) stands on the segment ``origin ->
    point``."""
    dx, dy, dz = point[0] - origin[0], point[1] - origin[1], point[2] - origin[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if length == 0.0:
        return False
    e = np.empty(3)
    e[0], e[1], e[2] = dx / length, dy / length, dz / length
    for n in range(n_perceived):
        i = perceived[n]
        if ray_entry(normals, offsets, starts[i], starts[i + 1], origin, e) < length:
            return True
    return False


@inlined
def _corridor_leg(corridors: Any, flown: int, leg: int, position: np.ndarray) -> int:
    """The corridor of the leg flown (``avoidance.active_corridor``): the latest leg after
    ``leg`` up to ``flown`` whose corridor holds the position, else ``leg``."""
    normals, offsets, starts = corridors.normals, corridors.offsets, corridors.starts
    candidate = flown
    while candidate > leg:
        inside = True
        for k in range(starts[candidate], starts[candidate + 1]):
            sd = (
                normals[k, 0] * position[0]
                + normals[k, 1] * position[1]
                + normals[k, 2] * position[2]
            ) - offsets[k]
            if sd > INSIDE_TOLERANCE:
                inside = False
                break
        if inside:
            return candidate
        candidate -= 1
    return leg


@inlined
def _perception_tube(
    position: np.ndarray,
    plan: np.ndarray,
    has_plan: bool,
    free_response: np.ndarray,
    points: np.ndarray,
) -> float:
    """``points`` (N + 1, 3): the position, then the previous plan shifted one step (or
    ``f`` without one; ``avoidance.shifted_plan``). Returns the longest chord [m]."""
    N = plan.shape[0]
    for a in range(3):
        points[0, a] = position[a]
    for t in range(N):
        source = min(t + 1, N - 1)
        for a in range(3):
            points[t + 1, a] = plan[source, a] if has_plan else free_response[3 * t + a]
    longest = 0.0
    for t in range(N):
        dx = points[t + 1, 0] - points[t, 0]
        dy = points[t + 1, 1] - points[t, 1]
        dz = points[t + 1, 2] - points[t, 2]
        longest = max(longest, math.sqrt(dx * dx + dy * dy + dz * dz))
    return longest


@inlined
def _tube_distance(
    obstacles: Any, i: int, points: np.ndarray, reach: float, x: np.ndarray, active: np.ndarray
) -> float:
    """Obstacle ``i``'s exact distance [m] from the tube's points (inf if farther than
    ``reach``, judged by its bounding sphere); ``x``, ``active`` projection scratch."""
    normals, offsets, starts, spheres = (
        obstacles.normals,
        obstacles.offsets,
        obstacles.starts,
        obstacles.spheres,
    )
    n_points = points.shape[0]
    near = math.inf  # the bounding sphere first: most obstacles are far
    for t in range(n_points):
        dx = points[t, 0] - spheres[i, 0]
        dy = points[t, 1] - spheres[i, 1]
        dz = points[t, 2] - spheres[i, 2]
        near = min(near, dx * dx + dy * dy + dz * dz)
    if math.sqrt(near) - spheres[i, 3] > reach:
        return math.inf
    best = math.inf
    for a in range(3):
        x[a] = spheres[i, a]
    n_w = 0
    for t in range(n_points):
        # The largest face distance bounds the distance from below.
        bound = _largest_face_distance(
            normals, offsets, starts[i], starts[i + 1], points[t, 0], points[t, 1], points[t, 2]
        )
        if bound > min(best, reach):
            continue
        if bound <= 0.0:
            best = 0.0
            break
        if obstacles.is_box[i]:
            d = _box_distance(obstacles.boxes, i, points[t, 0], points[t, 1], points[t, 2])
        else:
            n_w = project_polytope(
                normals, offsets, starts[i], starts[i + 1], points[t], x, active, n_w
            )
            if n_w > 0:
                dx, dy, dz = points[t, 0] - x[0], points[t, 1] - x[1], points[t, 2] - x[2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
            else:  # the iteration limit: the lower bound, and restart from inside
                d = bound
                for a in range(3):
                    x[a] = spheres[i, a]
                n_w = 0
        best = min(best, d)
    return best


@inlined
def _perceive_along(
    state: Any, points: np.ndarray, reach: float, x: np.ndarray, active: np.ndarray
) -> int:
    """Every obstacle within ``reach`` of the tube ``points`` (``avoidance.perceive_along``),
    in index order, into ``state.perceived`` and ``state.distances``; returns how many."""
    candidates, perceived, distances = state.candidates, state.perceived, state.distances
    n_candidates = 0
    if reach > 0.0:
        query_lower = np.empty(3)
        query_upper = np.empty(3)
        for a in range(3):
            low, high = points[0, a], points[0, a]
            for t in range(1, points.shape[0]):
                low = min(low, points[t, a])
                high = max(high, points[t, a])
            query_lower[a] = low - reach
            query_upper[a] = high + reach
        n_candidates = _query_grid(state.grid, query_lower, query_upper, candidates)
    n_perceived = 0
    for c_index in range(n_candidates):
        i = candidates[c_index]
        best = _tube_distance(state.obstacles, i, points, reach, x, active)
        if best <= reach:
            perceived[n_perceived] = i
            distances[n_perceived] = best
            n_perceived += 1
    return n_perceived


@inlined
def _select_nearest(
    perceived: np.ndarray,
    distances: np.ndarray,
    n_perceived: int,
    capacity: int,
    selected: np.ndarray,
) -> int:
    """The ``capacity`` nearest perceived obstacles, in index order (ties: the lower index;
    ``avoidance.nearest_obstacles``), into ``selected``; returns how many."""
    n_selected = min(n_perceived, capacity)
    taken = np.zeros(n_perceived, dtype=np.bool_)
    for _ in range(n_selected):
        nearest, nearest_n = math.inf, -1
        for n in range(n_perceived):
            if not taken[n] and (nearest_n < 0 or distances[n] < nearest):
                nearest, nearest_n = distances[n], n
        taken[nearest_n] = True
    slot = 0
    for n in range(n_perceived):
        if taken[n]:
            selected[slot] = perceived[n]
            slot += 1
    return n_selected


@inlined
def _store_halfspace(
    stage_normals: np.ndarray,
    stage_offsets: np.ndarray,
    t: int,
    slot: int,
    normal: np.ndarray,
    offset: float,
) -> bool:
    """Write the half-space ``normal . y >= offset`` into stage ``t``'s ``slot``; True if
    the normal differs from the one there (the rows must be rebuilt)."""
    changed = False
    for a in range(3):
        if stage_normals[t, slot, a] != normal[a]:
            changed = True
        stage_normals[t, slot, a] = normal[a]
    stage_offsets[t, slot] = offset
    return changed


@inlined
def _obstacle_halfspaces(
    obstacles: Any,
    i: int,
    j: int,
    n_selected: int,
    position: np.ndarray,
    points: np.ndarray,
    margin: float,
    x: np.ndarray,
    active: np.ndarray,
    halfspace: np.ndarray,
    stage_normals: np.ndarray,
    stage_offsets: np.ndarray,
) -> bool:
    """Selected obstacle ``j`` (index ``i``)'s separating half-spaces
    (``avoidance.separating_halfspaces``): slot ``j`` of stage ``t`` at stage point ``t``,
    slot ``n_selected + j`` the one of stage ``t - 1`` (at the position for ``t = 0``).
    Returns whether any normal changed."""
    normals, offsets, starts, spheres = (
        obstacles.normals,
        obstacles.offsets,
        obstacles.starts,
        obstacles.spheres,
    )
    N = stage_normals.shape[0]
    changed = False
    for a in range(3):
        x[a] = spheres[i, a]
    through, n_w = _separating_halfspace(
        normals, offsets, starts[i], starts[i + 1], obstacles.boxes[i], obstacles.is_box[i],
        position, x, active, 0, halfspace,
    )  # fmt: skip
    n_w = max(n_w, 0)
    if n_w == 0:
        for a in range(3):
            x[a] = spheres[i, a]
    slot = n_selected + j
    if _store_halfspace(stage_normals, stage_offsets, 0, slot, halfspace, through + margin):
        changed = True
    # The half-space in force: an inside stage point keeps the one before it.
    c_prev = through
    n_prev0, n_prev1, n_prev2 = halfspace[0], halfspace[1], halfspace[2]
    for t in range(N):
        through, n_w = _separating_halfspace(
            normals, offsets, starts[i], starts[i + 1], obstacles.boxes[i], obstacles.is_box[i],
            points[t + 1], x, active, n_w, halfspace,
        )  # fmt: skip
        if n_w == -2:  # inside or on the obstacle: keep the previous stage's
            through = c_prev
            halfspace[0], halfspace[1], halfspace[2] = n_prev0, n_prev1, n_prev2
        if n_w <= 0:  # restart the next projection from inside
            for a in range(3):
                x[a] = spheres[i, a]
            n_w = 0
        c_prev = through
        n_prev0, n_prev1, n_prev2 = halfspace[0], halfspace[1], halfspace[2]
        if _store_halfspace(stage_normals, stage_offsets, t, j, halfspace, through + margin):
            changed = True
        if t + 1 < N and _store_halfspace(
            stage_normals, stage_offsets, t + 1, slot, halfspace, through + margin
        ):
            changed = True
    return changed


# --- stage obstacles (``guidance.moving``): the separating rows in the moving frame ------


@inlined
def _relative_path(points: np.ndarray, poses: np.ndarray, i: int, out: np.ndarray) -> float:
    """``out`` (N + 1, 3): ``points`` (the position, then the stage points) less shape
    ``i``'s translation at each time, ``poses[i]``: the path seen from the shape
    (``moving.relative_points``). Returns its longest chord [m]."""
    longest = 0.0
    for t in range(points.shape[0]):
        for a in range(3):
            out[t, a] = points[t, a] - poses[i, t, a]
        if t > 0:
            dx = out[t, 0] - out[t - 1, 0]
            dy = out[t, 1] - out[t - 1, 1]
            dz = out[t, 2] - out[t - 1, 2]
            longest = max(longest, math.sqrt(dx * dx + dy * dy + dz * dz))
    return longest


@inlined
def _perceive_moving(
    moving: Any, points: np.ndarray, radius: float, x: np.ndarray, active: np.ndarray
) -> int:
    """Every stage obstacle within ``beta + l_i / 2`` of its relative path
    (``moving.perceive_stage_obstacles``), in index order, into ``moving.perceived`` and
    ``moving.distances``; returns how many (none when ``beta = 0``)."""
    perceived, distances, relative = moving.perceived, moving.distances, moving.relative
    count = 0
    if radius > 0.0:
        for i in range(moving.poses.shape[0]):
            longest = _relative_path(points, moving.poses, i, relative)
            reach = radius + 0.5 * longest
            best = _tube_distance(moving.shapes, i, relative, reach, x, active)
            if best <= reach:
                perceived[count] = i
                distances[count] = best
                count += 1
    return count


@inlined
def _select_moving(
    moving: Any, mode: int, settings: np.ndarray, points: np.ndarray, x: np.ndarray,
    active: np.ndarray,
) -> tuple[int, int]:  # fmt: skip
    """Separating mode: perceive the stage obstacles and select the ``K_m`` nearest into
    ``moving.selected``; returns (number perceived, number selected)."""
    if mode != MODE_SEPARATING or moving.poses.shape[0] == 0:
        return 0, 0
    n_perceived = _perceive_moving(moving, points, settings[PERCEPTION_RADIUS], x, active)
    n_selected = _select_nearest(
        moving.perceived, moving.distances, n_perceived, int(settings[MAX_MOVING_OBSTACLES]),
        moving.selected,
    )  # fmt: skip
    return n_perceived, n_selected


@inlined
def _moving_halfspaces(
    moving: Any,
    i: int,
    own_slot: int,
    previous_slot: int,
    points: np.ndarray,
    margin: float,
    x: np.ndarray,
    active: np.ndarray,
    halfspace: np.ndarray,
    stage_normals: np.ndarray,
    stage_offsets: np.ndarray,
    limits: np.ndarray,
    slope: float,
    period: float,
) -> bool:
    """Stage obstacle ``i``'s separating half-spaces (``moving.stage_halfspaces``): in the
    frame of the shape, as ``_obstacle_halfspaces`` does for a static one, each offset by
    ``n . o_t`` for the stage it binds; when a stage point is inside, every stage takes the
    exit face of the deepest (``_exit_face``, with the acceleration limits of ``limits``
    and ``slope``). Returns whether any normal changed."""
    shapes, poses, relative = moving.shapes, moving.poses, moving.relative
    normals, offsets, starts, spheres = (
        shapes.normals,
        shapes.offsets,
        shapes.starts,
        shapes.spheres,
    )
    N = stage_normals.shape[0]
    _relative_path(points, poses, i, relative)
    changed = False
    for a in range(3):
        x[a] = spheres[i, a]
    through, n_w = _separating_halfspace(
        normals, offsets, starts[i], starts[i + 1], shapes.boxes[i], shapes.is_box[i],
        relative[0], x, active, 0, halfspace,
    )  # fmt: skip
    n_w = max(n_w, 0)
    if n_w == 0:
        for a in range(3):
            x[a] = spheres[i, a]
    shift = halfspace[0] * poses[i, 1, 0] + halfspace[1] * poses[i, 1, 1]
    shift += halfspace[2] * poses[i, 1, 2]
    if _store_halfspace(
        stage_normals, stage_offsets, 0, previous_slot, halfspace, (through + margin) + shift
    ):
        changed = True
    n0 = np.empty(3)  # the half-space at the position, the one the static rule chains
    n0[0], n0[1], n0[2], c0 = halfspace[0], halfspace[1], halfspace[2], through
    deepest, deepest_t = 0.0, -1  # the plan's deepest point in the shape (ties: earliest)
    for t in range(N):
        sd = _largest_face_distance(
            normals, offsets, starts[i], starts[i + 1], relative[t + 1, 0], relative[t + 1, 1],
            relative[t + 1, 2],
        )  # fmt: skip
        if sd <= INSIDE_TOLERANCE and (deepest_t < 0 or sd < deepest):
            deepest, deepest_t = sd, t
    k = -1
    if deepest_t >= 0:  # every stage takes the face the deepest point leaves by soonest
        k = _exit_face(
            normals, offsets, starts[i], starts[i + 1], relative[deepest_t + 1], margin,
            limits, slope, n0, c0, (deepest_t + 1) * period,
        )  # fmt: skip
    c_prev = c0
    n_prev0, n_prev1, n_prev2 = n0[0], n0[1], n0[2]
    for t in range(N):
        if k >= 0:
            through, n_w = offsets[k], 0
            halfspace[0], halfspace[1], halfspace[2] = normals[k, 0], normals[k, 1], normals[k, 2]
        else:
            through, n_w = _separating_halfspace(
                normals, offsets, starts[i], starts[i + 1], shapes.boxes[i], shapes.is_box[i],
                relative[t + 1], x, active, n_w, halfspace,
            )  # fmt: skip
            if n_w == -2:  # inside: keep the previous stage's (the static rule)
                through = c_prev
                halfspace[0], halfspace[1], halfspace[2] = n_prev0, n_prev1, n_prev2
        c_prev = through
        n_prev0, n_prev1, n_prev2 = halfspace[0], halfspace[1], halfspace[2]
        if n_w <= 0:  # restart the next projection from inside
            for a in range(3):
                x[a] = spheres[i, a]
            n_w = 0
        shift = halfspace[0] * poses[i, t + 1, 0] + halfspace[1] * poses[i, t + 1, 1]
        shift += halfspace[2] * poses[i, t + 1, 2]
        if _store_halfspace(
            stage_normals, stage_offsets, t, own_slot, halfspace, (through + margin) + shift
        ):
            changed = True
        if t + 1 < N:
            shift = halfspace[0] * poses[i, t + 2, 0] + halfspace[1] * poses[i, t + 2, 1]
            shift += halfspace[2] * poses[i, t + 2, 2]
            if _store_halfspace(
                stage_normals, stage_offsets, t + 1, previous_slot, halfspace,
                (through + margin) + shift,
            ):  # fmt: skip
                changed = True
    return changed


@inlined
def _exit_face(
    normals: np.ndarray, offsets: np.ndarray, start: int, stop: int, point: np.ndarray,
    margin: float, limits: np.ndarray, slope: float, natural: np.ndarray,
    natural_offset: float, reach_time: float,
) -> int:  # fmt: skip
    """``moving.exit_face``: -1 when the ``natural`` half-space ``natural . y >=
    natural_offset + margin`` can be reached within ``reach_time`` [s] at the acceleration
    limits' authority along it, else the face (stacked index) of least ``(margin - sd_k) /
    a(n_k)`` for a ``point`` inside. The limits: the box's rows 2, 3 of ``limits`` and, with
    ``slope`` > 0, the tilt pyramid about its apex, row 7 (``pyramid_authority``)."""
    lower, upper, apex = limits[2], limits[3], limits[7]
    depth = (natural_offset + margin) - (
        natural[0] * point[0] + natural[1] * point[1] + natural[2] * point[2]
    )
    a = pyramid_authority(lower, upper, apex, slope, natural[0], natural[1], natural[2])
    if depth <= 0.5 * a * reach_time * reach_time:
        return -1
    best, best_face = math.inf, start
    for k in range(start, stop):
        sd = (
            normals[k, 0] * point[0] + normals[k, 1] * point[1] + normals[k, 2] * point[2]
        ) - offsets[k]
        n0, n1, n2 = normals[k, 0], normals[k, 1], normals[k, 2]
        a = pyramid_authority(lower, upper, apex, slope, n0, n1, n2)
        cost = (margin - sd) / a if a > 0.0 else math.inf
        if cost < best:
            best, best_face = cost, k
    return best_face


@inlined
def _swept_entry(
    shapes: Any, poses: np.ndarray, i: int, origin: np.ndarray, direction: np.ndarray,
    shifted: np.ndarray,
) -> float:  # fmt: skip
    """Distance [m] along ``direction`` from ``origin`` to the first of shape ``i``'s poses
    the ray meets; inf if none, or if one covers ``origin`` (``moving.swept_entry``)."""
    entry = math.inf
    for t in range(poses.shape[1]):
        for a in range(3):
            shifted[a] = origin[a] - poses[i, t, a]
        d = ray_entry(
            shapes.normals, shapes.offsets, shapes.starts[i], shapes.starts[i + 1], shifted,
            direction,
        )  # fmt: skip
        if d == 0.0:
            return math.inf
        entry = min(entry, d)
    return entry


@inlined
def _moving_runs(
    moving: Any,
    n_perceived: int,
    position: np.ndarray,
    e: np.ndarray,
    distance: float,
    ev: np.ndarray,
    v_norm: float,
    stop: float,
    along: float,
) -> tuple[float, float]:
    """``_free_runs`` for the perceived stage obstacles' predicted paths
    (``moving.stage_braking_runs``): how far along ``e`` and along ``ev`` [m], at most
    ``stop`` and ``along`` (the static obstacles')."""
    shifted = np.empty(3)
    for n in range(n_perceived):
        i = moving.perceived[n]
        if distance > 0.0:
            stop = min(stop, _swept_entry(moving.shapes, moving.poses, i, position, e, shifted))
        if v_norm > 1e-6:
            along = min(along, _swept_entry(moving.shapes, moving.poses, i, position, ev, shifted))
    return stop, along


@inlined
def _reference_aim(
    obstacles: Any,
    perceived: np.ndarray,
    n_perceived: int,
    position: np.ndarray,
    waypoints: np.ndarray,
    target: int,
) -> int:
    """The waypoint the reference heads for (``avoidance.reference_aim``): the previous one
    while a perceived obstacle blocks the line to the target and not the way back."""
    normals, offsets, starts = obstacles.normals, obstacles.offsets, obstacles.starts
    if not _line_blocked(
        normals, offsets, starts, perceived, n_perceived, position, waypoints[target]
    ):
        return target
    back = waypoints[target - 1]
    bx, by, bz = back[0] - position[0], back[1] - position[1], back[2] - position[2]
    if (
        math.sqrt(bx * bx + by * by + bz * bz) > AIM_TOLERANCE
        and not _line_blocked(normals, offsets, starts, perceived, n_perceived, position, back)
        and not _line_blocked(
            normals, offsets, starts, perceived, n_perceived, back, waypoints[target]
        )
    ):
        return target - 1
    return target


@inlined
def _line_braking(
    position: np.ndarray,
    w: np.ndarray,
    waypoints: np.ndarray,
    target: int,
    aim: int,
    u_lower: np.ndarray,
    u_upper: np.ndarray,
    apex: np.ndarray,
    slope: float,
    fraction: float,
    detection: float,
    e: np.ndarray,
) -> tuple[float, float, float, float]:
    """The braking rule along the line to the aimed waypoint ``w`` (``mission``): ``e``
    (3,) its unit direction (0 at ``w``). Returns (distance [m], where along the line the
    waypoint's speed holds [m], that speed [m/s], the deceleration along it [m/s^2])."""
    ox, oy, oz = w[0] - position[0], w[1] - position[1], w[2] - position[2]
    distance = math.sqrt(ox * ox + oy * oy + oz * oz)
    waypoint_at, waypoint_speed = math.inf, 0.0
    a_line = 0.0
    if distance > 0.0:
        e[0], e[1], e[2] = ox / distance, oy / distance, oz / distance
        a_line = fraction * pyramid_authority(u_lower, u_upper, apex, slope, -e[0], -e[1], -e[2])
        if target == waypoints.shape[0] - 1 or aim != target:
            waypoint_at, waypoint_speed = distance, 0.0
        else:
            waypoint_at = distance - detection
            waypoint_speed = corner_speed(
                waypoints, target, u_lower, u_upper, apex, slope, fraction, detection
            )
    return distance, waypoint_at, waypoint_speed, a_line


@inlined
def _free_runs(
    state: Any,
    mode: int,
    reach: float,
    radius: float,
    leg: int,
    n_perceived: int,
    position: np.ndarray,
    e: np.ndarray,
    distance: float,
    ev: np.ndarray,
    v_norm: float,
) -> tuple[float, float]:
    """How far [m] the vehicle may go from the position along the reference line ``e``
    before a perceived obstacle, and along its velocity ``ev`` before an obstacle
    (separating) or its corridor's boundary (corridor); inf where nothing is in the way."""
    stop = math.inf
    along_velocity = math.inf
    if mode == MODE_SEPARATING and reach > 0.0:
        obstacles, perceived = state.obstacles, state.perceived
        normals, offsets, starts = obstacles.normals, obstacles.offsets, obstacles.starts
        for n in range(n_perceived):
            i = perceived[n]
            if distance > 0.0:
                stop = min(stop, ray_entry(normals, offsets, starts[i], starts[i + 1], position, e))
            if v_norm > 1e-6:
                along_velocity = min(
                    along_velocity,
                    ray_entry(normals, offsets, starts[i], starts[i + 1], position, ev),
                )
    elif mode == MODE_CORRIDOR and radius > 0.0 and v_norm > 1e-6:
        corridors = state.corridors
        along_velocity = ray_exit(
            corridors.normals,
            corridors.offsets,
            corridors.starts[leg],
            corridors.starts[leg + 1],
            position,
            ev,
        )
    return stop, along_velocity


@inlined
def _speed_cap(
    along_velocity: float,
    clearance: float,
    fraction: float,
    u_lower: np.ndarray,
    u_upper: np.ndarray,
    apex: np.ndarray,
    slope: float,
    ev: np.ndarray,
) -> float:
    """The speed [m/s] from which the box's ``fraction`` stops the vehicle along its
    velocity ``ev`` within ``along_velocity - clearance`` [m]; inf with nothing ahead."""
    if along_velocity < math.inf:
        a_v = fraction * pyramid_authority(u_lower, u_upper, apex, slope, -ev[0], -ev[1], -ev[2])
        return math.sqrt(2.0 * a_v * max(along_velocity - clearance, 0.0))
    return math.inf


@inlined
def _braking_reference(
    position: np.ndarray,
    w: np.ndarray,
    e: np.ndarray,
    finished: bool,
    distance: float,
    speed: float,
    cap: float,
    waypoint_at: float,
    waypoint_speed: float,
    stop: float,
    a_line: float,
    period: float,
    reference: np.ndarray,
    speeds: np.ndarray,
) -> None:
    """The reference horizon along ``e`` at the braking speeds (``mission.braking_reference``):
    never above ``speed`` or ``cap``, able to slow to ``waypoint_speed`` at ``waypoint_at``
    and to stop at ``stop`` [m] with ``a_line``; ``speeds[0]`` its first stage's speed."""
    N = reference.shape[0]
    if finished or distance == 0.0:
        for t in range(N):
            reference[t, 0], reference[t, 1], reference[t, 2] = w[0], w[1], w[2]
        speeds[0] = 0.0
        return
    along = 0.0
    for t in range(N):
        v_t = min(speed, cap)
        if waypoint_at < math.inf:
            v_t = min(
                v_t,
                math.sqrt(waypoint_speed**2 + 2.0 * a_line * max(waypoint_at - along, 0.0)),
            )
        if stop < math.inf:
            v_t = min(v_t, math.sqrt(2.0 * a_line * max(stop - along, 0.0)))
        if t == 0:
            speeds[0] = v_t
        advanced = along + period * v_t
        if advanced > stop:
            advanced = max(along, stop)
        along = min(advanced, distance)
        reference[t, 0] = position[0] + along * e[0]
        reference[t, 1] = position[1] + along * e[1]
        reference[t, 2] = position[2] + along * e[2]


@inlined
def _linear_term_in_w(Linv: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = L^-1 (-2 b)`` (3M,), the linear term of the QP in ``w = L' dU`` (``solver``);
    ``L^-1`` is lower triangular."""
    for i in range(out.shape[0]):
        acc = 0.0
        for j in range(i + 1):
            acc += Linv[i, j] * b[j]
        out[i] = -2.0 * acc


@inlined
def _separating_bounds(state: Any, width: int, changed: bool, base: int, n_inputs: int) -> None:
    """Bounds of the separating rows (stage-major, from row ``base``), and the rows
    ``-n' GL_t`` in ``w`` themselves when their normals ``changed``."""
    stage_normals, stage_offsets = state.stage_normals, state.stage_offsets
    free_response, upper, lower = state.free_response, state.upper, state.lower
    rows, GL = state.rows, state.model.GL
    for t in range(stage_normals.shape[0]):
        for j in range(width):
            row = t * width + j
            n0, n1, n2 = stage_normals[t, j, 0], stage_normals[t, j, 1], stage_normals[t, j, 2]
            upper[base + row] = (
                n0 * free_response[3 * t]
                + n1 * free_response[3 * t + 1]
                + n2 * free_response[3 * t + 2]
            ) - stage_offsets[t, j]
            lower[base + row] = -math.inf
            if changed:
                for c in range(n_inputs):
                    rows[row, c] = -(
                        n0 * GL[3 * t, c] + n1 * GL[3 * t + 1, c] + n2 * GL[3 * t + 2, c]
                    )


@inlined
def _corridor_bounds(state: Any, leg: int, margin: float, base: int, N: int) -> int:
    """Bounds of the active corridor's rows ``A y_t <= b - margin`` (stage-major, from row
    ``base``); returns their number."""
    corridors = state.corridors
    normals, offsets = corridors.normals, corridors.offsets
    free_response, upper, lower = state.free_response, state.upper, state.lower
    first, after = corridors.starts[leg], corridors.starts[leg + 1]
    m = after - first
    for t in range(N):
        for k in range(first, after):
            row = base + t * m + (k - first)
            upper[row] = (offsets[k] - margin) - (
                normals[k, 0] * free_response[3 * t]
                + normals[k, 1] * free_response[3 * t + 1]
                + normals[k, 2] * free_response[3 * t + 2]
            )
            lower[row] = -math.inf
    return N * m


# About 150 lines, most of them this docstring and the calls of its inlined stages: one
# compiled entry point per step keeps the per-step call from Python to one.
@compiled
def prepare_avoiding_step(
    position: np.ndarray,
    velocity: np.ndarray,
    waypoints: np.ndarray,
    reference: np.ndarray,
    state: Any,
    moving: Any,
) -> tuple[int, int, bool, int, int, int]:
    """Everything of a ``separating`` or ``corridor`` step before the solve (the readable
    twin is ``GuidanceController._prepare_avoiding``: ``mission.advance_target``,
    ``avoidance.active_corridor``, ``avoidance.shifted_plan``, ``perception_reach``,
    ``perceive_along``, ``nearest_obstacles``, ``separating_halfspaces``,
    ``corridor_halfspaces``, ``braking_limits``, ``mission.braking_reference``, and
    ``solver.PrioritySoftenedSolver.rows_of``).

    Args:
        position, velocity, waypoints, reference: as in :func:`prepare_step`.
        state: ``kernel_state.AvoidingStepArrays``: the settings (mode, ``K``, braking),
            the progress (target, finished, corridor leg, has a plan, rows of the last step;
            updated), the model (the QP is solved in ``w = L' dU``, where its Hessian is the
            identity, see ``solver``), the obstacles and grid (only the obstacles whose box
            meets the perception tube's bounding box are visited), the previous plan (without
            one the stage points are the free response ``f``), the corridors and the outputs.
        moving: ``kernel_state.MovingArrays``, the stage obstacles (``guidance.moving``).

    Outputs (written): ``reference`` (N, 3); in ``state``: ``free_response`` (3N,);
    ``linear`` the QP's linear term in ``w``, ``L^-1 (-2 b)`` (3M,); ``upper``, ``lower``
    the bounds of the rows ``[G; T_M; avoidance rows]`` (env and thrust two-sided, no
    folding; the environment box pulled in by the face margin, as the obstacles are pushed
    out); ``rows`` the separating rows in ``w``, ``-n' GL_t`` (stage-major: row ``2 K' t +
    j``, ``K'`` the obstacles with rows); ``stage_normals`` ``(N, 2K, 3)`` and
    ``stage_offsets`` (N, 2K) [m] (margin included) of those rows: slot ``j < K'`` obstacle
    ``j``'s half-space at stage point ``t``, slot ``K' + j`` the one of stage ``t - 1`` (at
    the position for ``t = 0``); ``selected`` the obstacles with rows (index order);
    ``perceived`` the perceived obstacles (index order) and ``distances`` [m] theirs;
    ``speeds`` ``[reference speed of the first stage, speed cap]``.

    Returns:
        (obstacles with rows, avoidance rows, whether the separating rows' normals changed
        since the last step, obstacles perceived, stage obstacles with rows, perceived).
    """
    settings, progress, model = state.settings, state.progress, state.model
    free_response, linear, limits = state.free_response, state.linear, model.limits
    N = reference.shape[0]
    n_inputs = linear.shape[0]
    speed, detection = settings[SPEED], settings[DETECTION_RADIUS]
    period, radius = settings[PERIOD], settings[PERCEPTION_RADIUS]
    margin, fraction = settings[FACE_MARGIN], settings[BRAKING_FRACTION]
    buffer = settings[BRAKING_BUFFER]
    mode = int(settings[MODE])
    capacity = int(settings[MAX_OBSTACLES])
    # The braking rule's limits (rows 4, 5 and the apex, 6): the acceleration limits shifted
    # by the known steady disturbance (controller.ControllerConfig.braking_box); rows 2, 3
    # bound the QP, row 7 is their pyramid's apex (the exit face's authority).
    u_lower = limits[4]
    u_upper = limits[5]
    apex = limits[6]  # the braking pyramid's apex (read only under the pyramid)
    slope = settings[PYRAMID_SLOPE]

    target, finished = _switch(waypoints, position, detection, progress)
    leg = progress[LEG]
    if mode == MODE_CORRIDOR:  # the next leg's corridor once the position is inside it
        leg = _corridor_leg(state.corridors, target - 1, leg, position)
        progress[LEG] = leg
    _free_response(model.F, position, velocity, state.memory, free_response)

    points = np.empty((N + 1, 3))  # the position, then the stage points
    longest = _perception_tube(position, state.plan, progress[HAS_PLAN] != 0, free_response, points)
    reach = 0.0
    if radius > 0.0 and mode == MODE_SEPARATING:
        reach = radius + 0.5 * longest
    x = np.empty(3)
    active = np.zeros(3, dtype=np.int64)
    halfspace = np.empty(3)
    n_perceived = _perceive_along(state, points, reach, x, active)
    selected = state.selected
    n_selected = _select_nearest(state.perceived, state.distances, n_perceived, capacity, selected)
    n_moving_perceived, n_moving = _select_moving(moving, mode, settings, points, x, active)

    # Slot j: obstacle j's half-space at stage point t; slot K' + j: the one of stage t - 1
    # (at the position for t = 0), so that each chord y_(t-1) -> y_t lies in one half-space;
    # the stage obstacles' slots follow the static ones' in each half (K' counts both).
    n_slots = n_selected + n_moving
    width = 2 * n_slots
    n_rows = N * width
    changed = n_rows != progress[ROWS_BEFORE]
    progress[ROWS_BEFORE] = n_rows
    for j in range(n_selected):
        if _obstacle_halfspaces(
            state.obstacles, selected[j], j, n_slots, position, points, margin, x, active,
            halfspace, state.stage_normals, state.stage_offsets,
        ):  # fmt: skip
            changed = True
    for j in range(n_moving):
        if _moving_halfspaces(
            moving, moving.selected[j], n_selected + j, n_slots + n_selected + j, points,
            margin, x, active, halfspace, state.stage_normals, state.stage_offsets,
            limits, slope, period,
        ):  # fmt: skip
            changed = True

    aim = target
    if mode == MODE_SEPARATING and reach > 0.0 and target > 0 and not finished:
        aim = _reference_aim(
            state.obstacles, state.perceived, n_perceived, position, waypoints, target
        )
    w = waypoints[aim]
    e = np.zeros(3)
    distance, waypoint_at, waypoint_speed, a_line = _line_braking(
        position, w, waypoints, target, aim, u_lower, u_upper, apex, slope, fraction, detection,
        e,
    )  # fmt: skip
    v_norm = math.sqrt(velocity[0] ** 2 + velocity[1] ** 2 + velocity[2] ** 2)
    ev = np.zeros(3)
    if v_norm > 1e-6:
        ev[0], ev[1], ev[2] = velocity[0] / v_norm, velocity[1] / v_norm, velocity[2] / v_norm
    stop, along_velocity = _free_runs(
        state, mode, reach, radius, leg, n_perceived, position, e, distance, ev, v_norm
    )
    if n_moving_perceived:  # the stage obstacles' predicted paths (``guidance.moving``)
        stop, along_velocity = _moving_runs(
            moving, n_moving_perceived, position, e, distance, ev, v_norm, stop, along_velocity
        )
    clearance = margin + buffer
    stop -= clearance
    cap = _speed_cap(along_velocity, clearance, fraction, u_lower, u_upper, apex, slope, ev)
    speeds = state.speeds
    speeds[1] = cap
    _braking_reference(
        position, w, e, finished, distance, speed, cap, waypoint_at, waypoint_speed, stop,
        a_line, period, reference, speeds,
    )  # fmt: skip

    b = np.empty(n_inputs)
    _tracking_term(model.G, reference, free_response, b)
    _linear_term_in_w(model.Linv, b, linear)

    # The environment box is pulled in by the margin too (the path bends between samples).
    env_lower = np.empty(3)
    env_upper = np.empty(3)
    for a in range(3):
        env_lower[a] = limits[0, a] + margin
        env_upper[a] = limits[1, a] - margin
    base = _box_and_thrust_bounds(
        env_lower, env_upper, free_response, limits, state.memory, n_inputs, state.upper,
        state.lower, settings[PYRAMID_SLOPE], settings[PYRAMID_BOUND],
    )  # fmt: skip
    if mode == MODE_SEPARATING:
        _separating_bounds(state, width, changed, base, n_inputs)
    elif radius > 0.0:
        n_rows = _corridor_bounds(state, leg, margin, base, N)
    else:
        n_rows = 0
    return n_selected, n_rows, changed, n_perceived, n_moving, n_moving_perceived
