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

The ``separating`` and ``corridor`` modes have their own :func:`prepare_avoiding_step` (and
share :func:`finish_step`): perception in a tube about the previous plan, the exact
projection onto a polytope (:func:`project_polytope`), the separating or corridor rows (no
folding), the braking reference, and the QP's vectors in ``w = L' dU`` (``solver``).

Numba caching: ``cache=True`` stores the machine code beside this file and invalidates it
when this file changes. Two compiled helpers come from the world layer (the projection
``world.polytope_kernels.project_polytope`` and the grid query
``world.spatial_index.grid_query``, shared with the analysis and the planner); numba does not
notice a change there, so touch this file after editing them (CI starts from no cache).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

from waypoint_mpc.world.polytope_kernels import point_distance, project_polytope
from waypoint_mpc.world.spatial_index import grid_query

_F = TypeVar("_F", bound=Callable[..., Any])

ON_FACE_TOLERANCE = 1e-9
"""[m] as ``avoidance._ON_FACE_TOLERANCE`` (a test keeps the two equal)."""

RULE_POSITION_AND_TARGET, RULE_POSITION_ONLY, RULE_INSIDE = 0, 1, 2
"""Codes of ``avoidance.FaceRule``, in the order of its members."""

GENERAL_FACE = -1
"""``face_axis`` code of a face whose normal is not a coordinate axis."""


def _compiled(function: _F) -> _F:
    """nopython, ``cache=True``, ``nogil=True``; no fastmath (results stay IEEE exact)."""
    return cast(_F, numba.njit(cache=True, nogil=True)(function))


def _inlined(function: _F) -> _F:
    """As :func:`_compiled`, inlined into its (compiled) callers."""
    return cast(_F, numba.njit(cache=True, nogil=True, inline="always")(function))


@_inlined
def _switch(
    waypoints: np.ndarray, position: np.ndarray, detection: float, progress: np.ndarray
) -> tuple[int, bool]:
    """Waypoint switching (docs/method.md §5, [4.27]): pass every waypoint whose ball of
    radius ``detection`` holds the position; ``progress[:2]`` = [target, finished] updated
    and returned."""
    target = progress[0]
    finished = progress[1] != 0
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
        progress[0] = target
        progress[1] = 1 if finished else 0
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


@_compiled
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


@_compiled
def prepare_step(
    position: np.ndarray,
    velocity: np.ndarray,
    memory: np.ndarray,
    progress: np.ndarray,
    kept: np.ndarray,
    waypoints: np.ndarray,
    scalars: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    limits: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    starts: np.ndarray,
    boxes: np.ndarray,
    is_box: np.ndarray,
    face_axis: np.ndarray,
    centres: np.ndarray,
    grid_params: np.ndarray,
    grid_starts: np.ndarray,
    grid_items: np.ndarray,
    grid_lower: np.ndarray,
    grid_upper: np.ndarray,
    grid_stamps: np.ndarray,
    candidates: np.ndarray,
    reference: np.ndarray,
    free_response: np.ndarray,
    linear: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    perceived: np.ndarray,
    distances: np.ndarray,
) -> tuple[int, int, bool]:
    """Everything of one step before the solve, from the measured state.

    Args:
        position, velocity: ``y_k`` [m], ``r'_k`` [m/s] (3,).
        memory: ``[x_{k-1} (6); u_{k-1} (3)]`` (9,), read only here.
        progress: ``[target index, finished, obstacles perceived at the last step]`` (3,)
            int, updated (switching, [4.27]).
        kept: face chosen per obstacle at the last step, -1 if not perceived (p,) int,
            updated (only the obstacles perceived at the last step or now are visited).
        waypoints: (q, 3) [m]. scalars: ``[v, lambda, T, beta, face margin]``.
        F, G: prediction matrices (3N, 9), (3N, 3M). limits: rows ``r_min, r_max, u_min,
            u_max`` (4, 3).
        normals, offsets, starts: all obstacles' faces stacked (n_faces, 3), (n_faces,);
            obstacle ``i`` owns faces ``starts[i]:starts[i + 1]``.
        boxes: ``[lower; upper]`` corners per obstacle (p, 2, 3), used where ``is_box``.
        face_axis: :func:`face_axis_codes` of ``normals``.
        centres: a point strictly inside each obstacle (p, 3): where the exact projection
            onto a general polytope starts (``polytope_kernels.project_polytope``).
        grid_*: the obstacles' spatial index (``world.spatial_index.ObstacleGrid``: params,
            starts, items, padded boxes, stamps); only the obstacles whose box meets the ball
            of radius ``beta`` about the position are visited. candidates: (p,) int scratch.

    Outputs (written): ``reference`` (N, 3); ``free_response`` ``f_k`` (3N,); ``linear``
    ``-2 b_k`` (3M,); ``upper``, ``lower`` bounds of the rows ``[G (env + folded faces);
    T_M; general faces (step-major)]`` (prefix of length 3N + 3M + N n_general);
    ``perceived`` rows ``[obstacle, face, rule code, general]`` and ``distances`` [m], one
    per perceived obstacle in index order (read at the next step: the last step's rows).

    Returns:
        (number perceived, number of general faces, whether the folded bounds cross, i.e.
        two chosen faces or a face and the environment leave no room on one axis: then the
        hard QP is infeasible).
    """
    N = reference.shape[0]
    n_inputs = linear.shape[0]
    speed, detection, period, radius, margin = (
        scalars[0],
        scalars[1],
        scalars[2],
        scalars[3],
        scalars[4],
    )

    # --- switching [4.27]: pass every waypoint whose ball holds the position ------------
    target, finished = _switch(waypoints, position, detection, progress)
    w = waypoints[target]

    # --- reference horizon [4.24-4.25] ---------------------------------------------------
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

    # --- free response f = F z, z = [x - x_prev; y] (docs/method.md §2) --------------------------
    z = np.empty(9)
    for a in range(3):
        z[a] = position[a] - memory[a]
        z[3 + a] = velocity[a] - memory[3 + a]
        z[6 + a] = position[a]
    for r in range(3 * N):
        acc = 0.0
        for c in range(9):
            acc += F[r, c] * z[c]
        free_response[r] = acc

    # --- linear term -2 b = -2 G'(Yref - f) (docs/method.md §6); G is block lower triangular ------
    for j in range(n_inputs):
        linear[j] = 0.0
    for r in range(3 * N):
        e = reference[r // 3, r % 3] - free_response[r]
        for j in range(min(3 * (r // 3 + 1), n_inputs)):
            linear[j] += G[r, j] * e
    for j in range(n_inputs):
        linear[j] *= -2.0

    # --- perception (eq. 4.20) and the face rule, folding axis faces ---------------------
    env_lo = np.empty(3)
    env_up = np.empty(3)
    for a in range(3):
        env_lo[a] = limits[0, a]
        env_up[a] = limits[1, a]
    # The last step's perceived obstacles: their kept faces are cleared below unless they
    # are perceived again (every other obstacle's kept face is -1 already).
    n_before = progress[2]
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
        n_candidates = grid_query(
            grid_params, grid_starts, grid_items, grid_lower, grid_upper, query_lower,
            query_upper, grid_stamps, candidates,
        )  # fmt: skip
    n_perceived = 0
    n_general = 0
    for c_index in range(n_candidates):
        i = candidates[c_index]
        d = math.inf
        if is_box[i]:
            # The largest face distance bounds the distance from below: skip far boxes.
            bound = -math.inf
            for k in range(starts[i], starts[i + 1]):
                sd = (
                    normals[k, 0] * position[0]
                    + normals[k, 1] * position[1]
                    + normals[k, 2] * position[2]
                ) - offsets[k]
                bound = max(bound, sd)
            if bound <= radius:
                total = 0.0
                for a in range(3):
                    excess = max(boxes[i, 0, a] - position[a], position[a] - boxes[i, 1, a], 0.0)
                    total += excess * excess
                d = math.sqrt(total)
        else:
            d = point_distance(normals, offsets, starts[i], starts[i + 1], centres[i], position)
        if not d <= radius:
            kept[i] = -1
            continue
        face, rule = choose_face(normals, offsets, starts[i], starts[i + 1], position, w, kept[i])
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
            env_lo[code // 2] = max(env_lo[code // 2], c)
        else:  # -e_a . y >= c: y_a <= -c
            env_up[code // 2] = min(env_up[code // 2], -c)
    # Clear the kept face of each obstacle perceived before but not now (both ascending).
    now = 0
    for n in range(n_before):
        j = before[n]
        while now < n_perceived and perceived[now, 0] < j:
            now += 1
        if now >= n_perceived or perceived[now, 0] != j:
            kept[j] = -1
    progress[2] = n_perceived

    # --- bounds of the rows [G; T_M; general faces] (docs/method.md §3 xi) -----------------------
    crossing = False
    for a in range(3):
        if env_lo[a] > env_up[a]:
            crossing = True
    for r in range(3 * N):
        upper[r] = env_up[r % 3] - free_response[r]
        lower[r] = env_lo[r % 3] - free_response[r]
    base = 3 * N
    for j in range(n_inputs):
        a = j % 3
        upper[base + j] = limits[3, a] - memory[6 + a]
        lower[base + j] = limits[2, a] - memory[6 + a]
    base += n_inputs
    if n_general:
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
    return n_perceived, n_general, crossing


@_compiled
def finish_step(
    position: np.ndarray,
    velocity: np.ndarray,
    dU: np.ndarray,
    fallback: bool,
    memory: np.ndarray,
    limits: np.ndarray,
    command_scalars: np.ndarray,
    free_response: np.ndarray,
    G: np.ndarray,
    predicted: np.ndarray,
    acceleration: np.ndarray,
    thrust_vector: np.ndarray,
    tilt_axis: np.ndarray,
    attitude: np.ndarray,
) -> tuple[float, float]:
    """Apply ``u_k = u_{k-1} + du_k`` (or the braking fallback ``-v / T``), clipped to the
    acceleration box, and turn it into thrust and attitude commands (docs/method.md §6-§7).

    ``command_scalars`` is ``[T, mass, heading, gravity]``. Writes ``memory`` (now ``[x_k;
    u_k]``), ``predicted`` ``Y_k = f + G dU`` (N, 3) and the command arrays (3,), (3,), (3,),
    (3, 3); returns (thrust magnitude [N], tilt [rad]).
    """
    period, mass, heading, gravity = (
        command_scalars[0],
        command_scalars[1],
        command_scalars[2],
        command_scalars[3],
    )
    for a in range(3):
        u = -velocity[a] / period if fallback else memory[6 + a] + dU[a]
        acceleration[a] = min(max(u, limits[2, a]), limits[3, a])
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


@_compiled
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

MODE_SEPARATING, MODE_CORRIDOR = 0, 1
"""Mode codes of :func:`prepare_avoiding_step` (``avoidance.AvoidanceMode``)."""


@_compiled
def ray_entry(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    origin: np.ndarray,
    direction: np.ndarray,
) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` to the polytope of faces
    ``start:stop`` (Cyrus-Beck): 0 if ``origin`` is inside, inf if the ray misses it."""
    lo, hi = 0.0, math.inf
    for k in range(start, stop):
        room = offsets[k] - (
            normals[k, 0] * origin[0] + normals[k, 1] * origin[1] + normals[k, 2] * origin[2]
        )
        rate = normals[k, 0] * direction[0] + normals[k, 1] * direction[1]
        rate += normals[k, 2] * direction[2]
        if rate > 0.0:
            hi = min(hi, room / rate)
        elif rate < 0.0:
            lo = max(lo, room / rate)
        elif room < 0.0:
            return math.inf  # parallel to a face, outside it
    return lo if lo <= hi else math.inf


@_compiled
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


@_compiled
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


@_compiled
def corner_speed(
    waypoints: np.ndarray,
    target: int,
    lower: np.ndarray,
    upper: np.ndarray,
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
    a = fraction * authority(lower, upper, -u0 / lost, -u1 / lost, -u2 / lost)
    return math.sqrt(2.0 * a * tolerance) / lost


@_inlined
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


@_compiled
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


@_compiled
def prepare_avoiding_step(
    position: np.ndarray,
    velocity: np.ndarray,
    memory: np.ndarray,
    progress: np.ndarray,
    waypoints: np.ndarray,
    scalars: np.ndarray,
    F: np.ndarray,
    G: np.ndarray,
    Linv: np.ndarray,
    GL: np.ndarray,
    limits: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    starts: np.ndarray,
    boxes: np.ndarray,
    is_box: np.ndarray,
    spheres: np.ndarray,
    grid_params: np.ndarray,
    grid_starts: np.ndarray,
    grid_items: np.ndarray,
    grid_lower: np.ndarray,
    grid_upper: np.ndarray,
    grid_stamps: np.ndarray,
    candidates: np.ndarray,
    plan: np.ndarray,
    corridor_normals: np.ndarray,
    corridor_offsets: np.ndarray,
    corridor_starts: np.ndarray,
    reference: np.ndarray,
    free_response: np.ndarray,
    linear: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    rows: np.ndarray,
    stage_normals: np.ndarray,
    stage_offsets: np.ndarray,
    selected: np.ndarray,
    perceived: np.ndarray,
    distances: np.ndarray,
    speeds: np.ndarray,
) -> tuple[int, int, bool, int]:
    """Everything of a ``separating`` or ``corridor`` step before the solve (the readable
    twin is ``GuidanceController._prepare_avoiding``: ``mission.advance_target``,
    ``avoidance.active_corridor``, ``avoidance.shifted_plan``, ``perception_reach``,
    ``perceive_along``, ``nearest_obstacles``, ``separating_halfspaces``,
    ``corridor_halfspaces``, ``braking_limits``, ``mission.braking_reference``, and
    ``solver.PrioritySoftenedSolver.rows_of``).

    Args:
        progress: ``[target, finished, active corridor leg, has a plan, rows of the last
            step]`` (5,) int, updated.
        scalars: ``[v, lambda, T, beta, face margin, braking fraction, braking buffer, mode
            code, K]``.
        Linv: ``L^-1`` (3M, 3M) with ``L L' = 2 H``; GL: ``G L^-T`` (3N, 3M): the QP is
            solved in ``w = L' dU``, where its Hessian is the identity (see ``solver``).
        spheres: per obstacle (p, 4) a strictly interior centre (the projections' start)
            and the radius of a ball about it holding the obstacle (a quick distance bound).
        grid_*: the obstacles' spatial index (``world.spatial_index.ObstacleGrid``); only the
            obstacles whose box meets the perception tube's bounding box are visited.
            candidates: (p,) int scratch.
        plan: the previous step's predicted positions (N, 3) (read if ``progress[3]``;
            without a plan the stage points are the free response ``f``).
        corridor_normals, corridor_offsets, corridor_starts: every leg's corridor
            ``A y <= b`` (unit rows) stacked; leg ``j`` owns rows ``starts[j]:starts[j+1]``.

    Outputs (written): ``reference`` (N, 3); ``free_response`` (3N,); ``linear`` the QP's
    linear term in ``w``, ``L^-1 (-2 b)`` (3M,); ``upper``, ``lower`` the bounds of the rows
    ``[G; T_M; avoidance rows]`` (env and thrust two-sided, no folding; the environment
    box pulled in by the face margin, as the obstacles are pushed out); ``rows`` the
    separating rows in ``w``, ``-n' GL_t`` (stage-major: row ``2 K' t + j``, ``K'`` the
    obstacles with rows); ``stage_normals`` ``(N, 2K, 3)`` and ``stage_offsets`` (N, 2K) [m]
    (margin included) of those rows: slot ``j < K'`` obstacle ``j``'s half-space at stage
    point ``t``, slot ``K' + j`` the one of stage ``t - 1`` (at the position for ``t = 0``);
    ``selected`` the obstacles with rows (index order); ``perceived`` the perceived
    obstacles (index order) and ``distances`` [m] theirs; ``speeds`` ``[reference speed of
    the first stage, speed cap]``.

    Returns:
        (number of obstacles with rows, number of avoidance rows, whether the separating
        rows' normals changed since the last step, number of obstacles perceived).
    """
    N = reference.shape[0]
    n_inputs = linear.shape[0]
    speed, detection, period, radius = scalars[0], scalars[1], scalars[2], scalars[3]
    margin, fraction, buffer = scalars[4], scalars[5], scalars[6]
    mode = int(scalars[7])
    capacity = int(scalars[8])
    u_lower = limits[2]
    u_upper = limits[3]

    # --- switching [4.27] ------------------------------------------------------------
    target, finished = _switch(waypoints, position, detection, progress)
    last = waypoints.shape[0] - 1
    w = waypoints[target]

    # --- corridor of the leg flown: the next one only once the position is inside it ---
    leg = progress[2]
    if mode == MODE_CORRIDOR:
        flown = target - 1
        candidate = flown
        while candidate > leg:
            inside = True
            for k in range(corridor_starts[candidate], corridor_starts[candidate + 1]):
                sd = (
                    corridor_normals[k, 0] * position[0]
                    + corridor_normals[k, 1] * position[1]
                    + corridor_normals[k, 2] * position[2]
                ) - corridor_offsets[k]
                if sd > INSIDE_TOLERANCE:
                    inside = False
                    break
            if inside:
                leg = candidate
                break
            candidate -= 1
        progress[2] = leg

    # --- free response f = F z, z = [x - x_prev; y] (docs/method.md §2) --------------------------
    z = np.empty(9)
    for a in range(3):
        z[a] = position[a] - memory[a]
        z[3 + a] = velocity[a] - memory[3 + a]
        z[6 + a] = position[a]
    for r in range(3 * N):
        acc = 0.0
        for c in range(9):
            acc += F[r, c] * z[c]
        free_response[r] = acc

    # --- the previous plan shifted one step (or f without one): the tube of perception ----
    has_plan = progress[3] != 0
    points = np.empty((N + 1, 3))  # the position, then the stage points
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
    reach = 0.0
    if radius > 0.0 and mode == MODE_SEPARATING:
        reach = radius + 0.5 * longest

    # --- perception: exact distance from the position and the stage points ----------------
    x = np.empty(3)
    active = np.zeros(3, dtype=np.int64)
    halfspace = np.empty(3)
    n_candidates = 0
    if reach > 0.0:
        query_lower = np.empty(3)
        query_upper = np.empty(3)
        for a in range(3):
            low, high = points[0, a], points[0, a]
            for t in range(1, N + 1):
                low = min(low, points[t, a])
                high = max(high, points[t, a])
            query_lower[a] = low - reach
            query_upper[a] = high + reach
        n_candidates = grid_query(
            grid_params, grid_starts, grid_items, grid_lower, grid_upper, query_lower,
            query_upper, grid_stamps, candidates,
        )  # fmt: skip
    n_perceived = 0
    for c_index in range(n_candidates):
        i = candidates[c_index]
        near = math.inf  # the bounding sphere first: most obstacles are far
        for t in range(N + 1):
            dx = points[t, 0] - spheres[i, 0]
            dy = points[t, 1] - spheres[i, 1]
            dz = points[t, 2] - spheres[i, 2]
            near = min(near, dx * dx + dy * dy + dz * dz)
        if math.sqrt(near) - spheres[i, 3] > reach:
            continue
        best = math.inf
        for a in range(3):
            x[a] = spheres[i, a]
        n_w = 0
        for t in range(N + 1):
            bound = -math.inf  # the largest face distance bounds the distance from below
            for k in range(starts[i], starts[i + 1]):
                sd = (
                    normals[k, 0] * points[t, 0]
                    + normals[k, 1] * points[t, 1]
                    + normals[k, 2] * points[t, 2]
                ) - offsets[k]
                bound = max(bound, sd)
            if bound > min(best, reach):
                continue
            if bound <= 0.0:
                best = 0.0
                break
            if is_box[i]:
                total = 0.0
                for a in range(3):
                    excess = max(boxes[i, 0, a] - points[t, a], points[t, a] - boxes[i, 1, a], 0.0)
                    total += excess * excess
                d = math.sqrt(total)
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
        if best <= reach:
            perceived[n_perceived] = i
            distances[n_perceived] = best
            n_perceived += 1

    # --- the K nearest perceived obstacles, in index order (ties: the lower index) ------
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

    # --- separating half-spaces per selected obstacle and stage --------------------------
    # Slot j: obstacle j's half-space at stage point t; slot K' + j: the one of stage t - 1
    # (at the position for t = 0), so that each chord y_(t-1) -> y_t lies in one half-space.
    width = 2 * n_selected
    n_rows = N * width
    changed = n_rows != progress[4]
    progress[4] = n_rows
    for j in range(n_selected):
        i = selected[j]
        for a in range(3):
            x[a] = spheres[i, a]
        through, n_w = _separating_halfspace(
            normals,
            offsets,
            starts[i],
            starts[i + 1],
            boxes[i],
            is_box[i],
            position,
            x,
            active,
            0,
            halfspace,
        )
        n_w = max(n_w, 0)
        if n_w == 0:
            for a in range(3):
                x[a] = spheres[i, a]
        slot = n_selected + j
        for a in range(3):
            if stage_normals[0, slot, a] != halfspace[a]:
                changed = True
            stage_normals[0, slot, a] = halfspace[a]
        stage_offsets[0, slot] = through + margin
        # The half-space in force: an inside stage point keeps the one before it.
        c_prev = through
        n_prev0, n_prev1, n_prev2 = halfspace[0], halfspace[1], halfspace[2]
        for t in range(N):
            through, n_w = _separating_halfspace(
                normals,
                offsets,
                starts[i],
                starts[i + 1],
                boxes[i],
                is_box[i],
                points[t + 1],
                x,
                active,
                n_w,
                halfspace,
            )
            if n_w == -2:  # inside or on the obstacle: keep the previous stage's
                through = c_prev
                halfspace[0], halfspace[1], halfspace[2] = n_prev0, n_prev1, n_prev2
            if n_w <= 0:  # restart the next projection from inside
                for a in range(3):
                    x[a] = spheres[i, a]
                n_w = 0
            c_prev = through
            n_prev0, n_prev1, n_prev2 = halfspace[0], halfspace[1], halfspace[2]
            for a in range(3):
                if stage_normals[t, j, a] != halfspace[a]:
                    changed = True
                stage_normals[t, j, a] = halfspace[a]
            stage_offsets[t, j] = through + margin
            if t + 1 < N:
                for a in range(3):
                    if stage_normals[t + 1, slot, a] != halfspace[a]:
                        changed = True
                    stage_normals[t + 1, slot, a] = halfspace[a]
                stage_offsets[t + 1, slot] = through + margin

    # --- the waypoint the reference heads for (avoidance.reference_aim) -------------------
    aim = target
    blocked = (
        mode == MODE_SEPARATING
        and reach > 0.0
        and target > 0
        and not finished
        and _line_blocked(
            normals, offsets, starts, perceived, n_perceived, position, waypoints[target]
        )
    )
    if blocked:
        back = waypoints[target - 1]
        bx, by, bz = back[0] - position[0], back[1] - position[1], back[2] - position[2]
        if (
            math.sqrt(bx * bx + by * by + bz * bz) > AIM_TOLERANCE
            and not _line_blocked(normals, offsets, starts, perceived, n_perceived, position, back)
            and not _line_blocked(
                normals, offsets, starts, perceived, n_perceived, back, waypoints[target]
            )
        ):
            aim = target - 1
    w = waypoints[aim]

    # --- braking: the reference's speed limits (mission.braking_reference) -----------------
    ox, oy, oz = w[0] - position[0], w[1] - position[1], w[2] - position[2]
    distance = math.sqrt(ox * ox + oy * oy + oz * oz)
    cap = math.inf
    stop = math.inf  # where along the reference line it must stop (an obstacle) [m]
    waypoint_at, waypoint_speed = math.inf, 0.0
    a_line = 0.0
    e = np.zeros(3)
    if distance > 0.0:
        e[0], e[1], e[2] = ox / distance, oy / distance, oz / distance
        a_line = fraction * authority(u_lower, u_upper, -e[0], -e[1], -e[2])
        if target == last or aim != target:
            waypoint_at, waypoint_speed = distance, 0.0
        else:
            waypoint_at = distance - detection
            waypoint_speed = corner_speed(waypoints, target, u_lower, u_upper, fraction, detection)
    v_norm = math.sqrt(velocity[0] ** 2 + velocity[1] ** 2 + velocity[2] ** 2)
    ev = np.zeros(3)
    if v_norm > 1e-6:
        ev[0], ev[1], ev[2] = velocity[0] / v_norm, velocity[1] / v_norm, velocity[2] / v_norm
    along_velocity = math.inf
    if mode == MODE_SEPARATING and reach > 0.0:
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
        along_velocity = ray_exit(
            corridor_normals,
            corridor_offsets,
            corridor_starts[leg],
            corridor_starts[leg + 1],
            position,
            ev,
        )
    clearance = margin + buffer
    stop -= clearance
    if along_velocity < math.inf:
        a_v = fraction * authority(u_lower, u_upper, -ev[0], -ev[1], -ev[2])
        cap = math.sqrt(2.0 * a_v * max(along_velocity - clearance, 0.0))
    speeds[1] = cap

    # --- reference horizon along the line to the target, at the braking speeds ----------
    if finished or distance == 0.0:
        for t in range(N):
            reference[t, 0], reference[t, 1], reference[t, 2] = w[0], w[1], w[2]
        speeds[0] = 0.0
    else:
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

    # --- the linear term, in w = L' dU -------------------------------------------
    b = np.zeros(n_inputs)  # b = G'(Yref - f) (docs/method.md §6)
    for r in range(3 * N):
        err = reference[r // 3, r % 3] - free_response[r]
        for j in range(min(3 * (r // 3 + 1), n_inputs)):
            b[j] += G[r, j] * err
    for i in range(n_inputs):
        acc = 0.0
        for j in range(i + 1):
            acc += Linv[i, j] * b[j]
        linear[i] = -2.0 * acc

    # --- bounds of [G; T_M; avoidance rows], and the separating rows in w ------------------
    # The environment box is pulled in by the margin too (the path bends between samples).
    for r in range(3 * N):
        upper[r] = (limits[1, r % 3] - margin) - free_response[r]
        lower[r] = (limits[0, r % 3] + margin) - free_response[r]
    base = 3 * N
    for j in range(n_inputs):
        a = j % 3
        upper[base + j] = limits[3, a] - memory[6 + a]
        lower[base + j] = limits[2, a] - memory[6 + a]
    base += n_inputs
    if mode == MODE_SEPARATING:
        for t in range(N):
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
    elif radius > 0.0:
        first, after = corridor_starts[leg], corridor_starts[leg + 1]
        m = after - first
        n_rows = N * m
        for t in range(N):
            for k in range(first, after):
                row = base + t * m + (k - first)
                upper[row] = (corridor_offsets[k] - margin) - (
                    corridor_normals[k, 0] * free_response[3 * t]
                    + corridor_normals[k, 1] * free_response[3 * t + 1]
                    + corridor_normals[k, 2] * free_response[3 * t + 2]
                )
                lower[row] = -math.inf
    else:
        n_rows = 0
    return n_selected, n_rows, changed, n_perceived
