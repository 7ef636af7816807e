"""Compiled segment and point tests against many inflated obstacles at once (numba).

The planner asks "does this segment enter the interior of any inflated obstacle?" tens of
thousands of times per route; in numpy each question costs a dozen array calls, compiled it
costs a few hundred floating-point operations. Every function takes the obstacles as one
stacked H-form: rows ``A[start[k]:stop[k]]`` with right-hand sides ``rhs`` (already offset
by the radius) belong to obstacle ``k``, whose axis-aligned bounding box is ``lo[k], hi[k]``
(a cheap first rejection), and a list ``candidates`` of the obstacle indices to test.

The interior test is Cyrus-Beck clipping with strict inequalities: the segment meets the
open polytope iff the clipped parameter interval ``(t0, t1)`` is non-empty. A segment that
runs along a face, or touches an edge or a vertex, does not enter the interior. Arithmetic is
plain IEEE (no fastmath), so results are reproducible bit for bit.

``cache=True`` stores the machine code beside this file (``__pycache__``); it is invalidated
when this file changes, and nothing here calls code compiled elsewhere.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(function: _F) -> _F:
    return cast(_F, numba.njit(cache=True, nogil=True)(function))


@_compiled
def _clip(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: int,
    stop: int,
) -> tuple[float, float]:
    """Parameter interval (t0, t1) of ``a -> b`` inside the open polytope; empty if t0 >= t1."""
    t0 = 0.0
    t1 = 1.0
    d0 = b[0] - a[0]
    d1 = b[1] - a[1]
    d2 = b[2] - a[2]
    for f in range(start, stop):
        num = rhs[f] - (A[f, 0] * a[0] + A[f, 1] * a[1] + A[f, 2] * a[2])
        den = A[f, 0] * d0 + A[f, 1] * d1 + A[f, 2] * d2
        if den == 0.0:
            if num <= 0.0:
                return 1.0, 0.0
        elif den > 0.0:
            r = num / den
            if r < t1:
                t1 = r
        else:
            r = num / den
            if r > t0:
                t0 = r
        if t0 >= t1:
            return t0, t1
    return t0, t1


@_compiled
def _box_misses(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int) -> bool:
    for i in range(3):  # noqa: SIM110 - numba compiles loops, not generators
        if max(a[i], b[i]) <= lo[k, i] or min(a[i], b[i]) >= hi[k, i]:
            return True
    return False


@_compiled
def segment_hit(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> int:
    """First obstacle of ``candidates`` whose interior ``a -> b`` enters, or -1."""
    for j in range(candidates.shape[0]):
        k = candidates[j]
        if _box_misses(a, b, lo, hi, k):
            continue
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            return k
    return -1


@_compiled
def segment_hits_all(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
    intervals: np.ndarray,
    hit: np.ndarray,
) -> int:
    """Every obstacle of ``candidates`` whose interior ``a -> b`` enters: writes the ids to
    ``hit`` and their (t0, t1) to ``intervals`` (rows), returns how many."""
    n = 0
    for j in range(candidates.shape[0]):
        k = candidates[j]
        if _box_misses(a, b, lo, hi, k):
            continue
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            hit[n] = k
            intervals[n, 0] = t0
            intervals[n, 1] = t1
            n += 1
    return n


@_compiled
def first_free(
    origin: np.ndarray,
    targets: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> int:
    """Index of the first row of ``targets`` (n, 3) that ``origin`` sees, or -1."""
    for i in range(targets.shape[0]):
        if segment_hit(origin, targets[i], A, rhs, start, stop, lo, hi, candidates) < 0:
            return i
    return -1


@_compiled
def points_inside(
    points: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> np.ndarray:
    """For each point (n, 3): does it lie in the interior of a candidate obstacle?"""
    out = np.zeros(points.shape[0], dtype=np.bool_)
    for i in range(points.shape[0]):
        p = points[i]
        for j in range(candidates.shape[0]):
            k = candidates[j]
            outside_box = False
            for ax in range(3):
                if p[ax] <= lo[k, ax] or p[ax] >= hi[k, ax]:
                    outside_box = True
                    break
            if outside_box:
                continue
            inside = True
            for f in range(start[k], stop[k]):
                if A[f, 0] * p[0] + A[f, 1] * p[1] + A[f, 2] * p[2] >= rhs[f]:
                    inside = False
                    break
            if inside:
                out[i] = True
                break
    return out
