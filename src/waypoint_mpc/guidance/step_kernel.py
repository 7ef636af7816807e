"""The controller's per-step arithmetic, compiled: one call before the QP solve, one after.

:func:`prepare_step` does for one sample what ``mission.advance_target`` [4.27],
``mission.reference_horizon`` [4.24-4.25], ``avoidance.ObstacleField.choose_faces`` (eq. 4.20
and the face rule) and the filling of the QP vectors of ``solver`` (METHOD §3, §6) do;
:func:`finish_step` applies the first increment and does what
``commands.command_from_acceleration`` does (METHOD §6-§7). Those Python functions stay
the readable reference; ``tests/test_step_kernel.py`` checks this mirror against them on
random data and on every step of real runs. In Python each of those small-array steps
costs more in interpreter overhead than in arithmetic, which is why the two are fused here.

Faces whose normal is a coordinate axis (``+-e_a``: every face of a box) are folded into the
environment rows: ``e_a . y >= c`` is the row ``r_min,a <= y_a`` with a tighter bound, so the
QP keeps the same rows whichever of those faces is chosen, and DAQP never re-factors for
them (see ``solver``). Other faces ("general") get rows of their own, after the thrust rows.

Numba caching: ``cache=True`` stores the machine code beside this file and invalidates it
when this file changes. Everything compiled here lives in this file, so no stale code can be
loaded from a change elsewhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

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


def face_axis_codes(normals: np.ndarray) -> np.ndarray:
    """Per face (n_faces, 3) unit normal: ``2a`` for ``+e_a``, ``2a + 1`` for ``-e_a``, else
    :data:`GENERAL_FACE`. Only exact axes fold: then the folded row is the same row."""
    codes = np.full(normals.shape[0], GENERAL_FACE, dtype=np.int64)
    for k, n in enumerate(normals):
        nonzero = np.nonzero(n)[0]
        if nonzero.size == 1 and abs(n[nonzero[0]]) == 1.0:
            axis = int(nonzero[0])
            codes[k] = 2 * axis + (0 if n[axis] > 0.0 else 1)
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
    exact_distance: np.ndarray,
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
        progress: ``[target index, finished]`` (2,) int, updated (switching, [4.27]).
        kept: face chosen per obstacle at the last step, -1 if not perceived (p,) int,
            updated.
        waypoints: (q, 3) [m]. scalars: ``[v, lambda, T, beta, face margin]``.
        F, G: prediction matrices (3N, 9), (3N, 3M). limits: rows ``r_min, r_max, u_min,
            u_max`` (4, 3).
        normals, offsets, starts: all obstacles' faces stacked (n_faces, 3), (n_faces,);
            obstacle ``i`` owns faces ``starts[i]:starts[i + 1]``.
        boxes: ``[lower; upper]`` corners per obstacle (p, 2, 3), used where ``is_box``.
        face_axis: :func:`face_axis_codes` of ``normals``.
        exact_distance: distance [m] of non-box obstacles (inf if beyond perception),
            computed by the caller (a projection QP); unused for boxes (closed form).

    Outputs (written): ``reference`` (N, 3); ``free_response`` ``f_k`` (3N,); ``linear``
    ``-2 b_k`` (3M,); ``upper``, ``lower`` bounds of the rows ``[G (env + folded faces);
    T_M; general faces (step-major)]`` (prefix of length 3N + 3M + N n_general);
    ``perceived`` rows ``[obstacle, face, rule code, general]`` and ``distances`` [m], one
    per perceived obstacle in index order.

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

    # --- free response f = F z, z = [x - x_prev; y] (METHOD §2) --------------------------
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

    # --- linear term -2 b = -2 G'(Yref - f) (METHOD §6); G is block lower triangular ------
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
    n_perceived = 0
    n_general = 0
    for i in range(is_box.shape[0]):
        d = math.inf
        if radius > 0.0:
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
                        excess = max(
                            boxes[i, 0, a] - position[a], position[a] - boxes[i, 1, a], 0.0
                        )
                        total += excess * excess
                    d = math.sqrt(total)
            else:
                d = exact_distance[i]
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

    # --- bounds of the rows [G; T_M; general faces] (METHOD §3 xi) -----------------------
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
    acceleration box, and turn it into thrust and attitude commands (METHOD §6-§7).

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

    # METHOD §7, written out as in commands.command_from_acceleration.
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
