"""The route planner: user waypoints in, a near-shortest route that keeps a clearance out.

:func:`plan_route` takes the user's waypoints ``w_0..w_{q-1}`` (visited in order), the
obstacles, the environment box and a clearance ``c`` [m], and returns a :class:`Route`: the
waypoints with via-points inserted where a straight leg would pass nearer than ``c`` to an
obstacle, plus a safe flight corridor around every leg of the route
(:mod:`~waypoint_mpc.planning.corridors`).

**The clearance rule.** Every route leg keeps an exact Euclidean distance of at least ``c``
from every obstacle and stays in the environment box shrunk by ``c`` (the box's lower z is
the ground), except near a user waypoint that is itself nearer than ``c`` to an obstacle or
to the box (an inspection point 0.1 m above a roof): let ``c_w`` be that waypoint's own
clearance (its exact distance to the nearest obstacle or box face); on a route leg that
starts or ends at ``w``, the part within distance ``c`` of ``w`` keeps at least
``min(c, c_w)`` (and stays in the box shrunk by as much); the rest keeps ``c``. A waypoint
inside an obstacle or the box's boundary, or outside the box, has no route.

**Algorithm.** Per user leg ``w_i -> w_{i+1}``:

1. The straight leg, if it keeps the clearance (exact test), is the route: no via-point.
2. Otherwise a visibility graph: nodes are the vertices of the obstacles inflated by ``c``
   (support planes offset by ``c``, spikes of sharp hulls cut; see
   :mod:`~waypoint_mpc.planning.geometry`) cut to the shrunk box, the points where their
   edges enter other inflated obstacles, and a few samples along every edge (shortest paths
   in 3-D bend on edges, not only at vertices), minus those inside any inflated obstacle
   (:mod:`~waypoint_mpc.planning.scene`). A waypoint within ``c`` of an obstacle gets exit
   nodes at distance ``c`` and ``2 c`` in 27 directions. Lazy A*
   (:mod:`~waypoint_mpc.planning.search`, its loop compiled) finds the shortest graph path;
   an edge is tested (compiled clipping against the leg's candidate obstacles in the grid
   cells the segment passes through, :mod:`~waypoint_mpc.planning.kernels`) only when it
   would close a node.
3. Pruning that keeps the answer exact for the graph: a path of length ``L`` lies in the
   ellipsoid ``|x - w_i| + |x - w_{i+1}| <= L``, so the search first uses only the nodes and
   obstacles inside the ellipsoid of bound ``(1 + s) |w_{i+1} - w_i|`` for ``s = 0.25, 1,
   4``, then all; a path found within its bound is the graph's shortest (one found longer
   than the bound is re-searched with its own length as the bound).
4. Post-processing, every move tested exactly: shortcutting (a via-point goes when its
   neighbours see each other), sliding each via-point along the inflated edge it lies on to
   the point that minimises the length through it (closed form: unfold the two neighbours
   about the edge's line), moving via-points towards the chord of their neighbours as far as
   the exact clearance allows (this cuts the corners the polyhedral inflation adds), and a
   final shortcut.

**Guarantees.** Clearance: exact up to rounding (every accepted segment either misses the
interior of every ``I_c``, which implies distance ``>= c``, or passed the exact
segment-to-polytope distance test). Length: the shortest path of the graph, then shortened;
not the true shortest path of the free space (which bends on edges at points the samples and
the slide only approximate, and around the rounded inflation the polyhedra over-cover),
typically within a few percent of it (``tests/test_planning_optimality.py`` compares with a
fine grid search). "No route" (:class:`NoRouteError`) is reported only when a waypoint is in
an obstacle, outside the box, or cannot be left, or when no path exists in the graph with all
nodes: with a free space connected through gaps narrower than the edge samples resolve, the
graph can in principle miss a route (never seen with the default sampling).
Determinism: the same input gives the same route bit for bit (no randomness, stable sorts,
ties by index, IEEE arithmetic).

**Cost.** Boxes are inflated in closed form, all at once; a general polytope's inflation
(a few small convex hulls) is computed the first time a query comes near it. "Which obstacles
can this box touch" is answered by a grid over the inflated boxes
(:class:`~waypoint_mpc.planning.scene.Scene`), at the cost of the obstacles near the box,
with the answer a scan of all would give. A graph with ``N`` nodes costs ``O(N)`` compiled
work per closed node plus compiled edge tests per popped node, each costing the candidates
in the grid cells along the segment. A city of 5,500 obstacles plans a 1.2 km mission in
about 1.4 s, a 1,000-building one in about 0.3 s (see ``docs/planning.md`` and
``experiments/bench/planning.py``).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.planning import kernels
from waypoint_mpc.planning.corridors import DEFAULT_MARGIN, build_corridor
from waypoint_mpc.planning.errors import NoRouteError
from waypoint_mpc.planning.geometry import point_environment_slack, segment_polytope_distance
from waypoint_mpc.planning.openings import opening_nodes
from waypoint_mpc.planning.scene import NODE_OFFSET, Scene
from waypoint_mpc.planning.search import lazy_astar_grid
from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BOUND_SLACKS = (0.25, 1.0, 4.0)
"""Ellipsoid bounds tried before the whole graph, as fractions of the straight length."""

RELAX_TOLERANCE = 1e-10
"""[m] a relaxed waypoint's segments must keep ``min(c, c_w) - this`` (``c_w`` is attained
exactly at the waypoint, so rounding must not refuse it)."""

_SWEEPS = 30
SHORTCUT_GAIN = 0.05
"""Openings as shortcuts (docs/planning.md, "Openings"): a leg whose first-tier route is
longer than its straight line over ``1 - SHORTCUT_GAIN`` is searched once more with the
opening nodes inside that route's ellipsoid; the route found replaces it when shorter by
more than this share, so routes the opening nodes would only shave stay as they were."""
_IMPROVEMENT = 1e-9
"""[m] a post-processing move must shorten the route by more than this."""


def _read_only(array: ArrayLike, dtype: type = float) -> NDArray[np.generic]:
    out: NDArray[np.generic] = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True)
class LegInfo:
    """How one user leg ``w_i -> w_{i+1}`` was planned.

    Attributes:
        user_leg: ``i``.
        first_row: the row of ``w_i`` in :attr:`Route.waypoints`.
        last_row: the row of ``w_{i+1}``; the via-points are the rows in between.
        direct: the straight leg kept the clearance: no via-point, no search.
        length_m: the planned length [m].
        straight_m: ``|w_{i+1} - w_i|`` [m].
        graph_nodes: nodes of the last graph searched (0 when direct).
        closed_nodes: nodes the last search closed.
        searches: searches run (one per ellipsoid bound tried).
    """

    user_leg: int
    first_row: int
    last_row: int
    direct: bool
    length_m: float
    straight_m: float
    graph_nodes: int
    closed_nodes: int
    searches: int


@dataclass(frozen=True, slots=True, eq=False)
class Route:
    """A planned route; see the module docstring for what it guarantees.

    Attributes:
        waypoints: the user's waypoints with via-points inserted [m] (K, 3).
        user_index: row of each user waypoint in ``waypoints`` (q,), increasing.
        clearance: ``c`` [m], the clearance asked for.
        length_m: total length [m].
        planning_time_s: wall time of :func:`plan_route` [s].
        legs: one :class:`LegInfo` per user leg (q - 1).
        waypoint_clearance_m: each user waypoint's own clearance ``c_w`` [m] (q,): exact
            distance to the nearest obstacle or environment face, capped at ``2 c`` (only
            obstacles that near are measured).
        leg_distance_m: exact distance [m] from each route leg to the nearest obstacle
            (K - 1,), ``inf`` when none is within the corridor radius.
        corridors: one safe flight corridor per route leg (K - 1), or empty when
            ``plan_route(..., corridors=False)``.
    """

    waypoints: FloatArray
    user_index: IntArray
    clearance: float
    length_m: float
    planning_time_s: float
    legs: tuple[LegInfo, ...]
    waypoint_clearance_m: FloatArray
    leg_distance_m: FloatArray
    corridors: tuple[Corridor, ...] = field(default=())

    @property
    def via_points(self) -> FloatArray:
        """The inserted via-points [m] (K - q, 3)."""
        mask = np.ones(self.waypoints.shape[0], dtype=bool)
        mask[self.user_index] = False
        return np.asarray(self.waypoints[mask])

    def user_leg_of(self, route_leg: int) -> int:
        """The user leg ``i`` (from ``w_i`` to ``w_{i+1}``) that route leg ``route_leg`` is on."""
        return int(np.searchsorted(self.user_index, route_leg, side="right") - 1)


@dataclass(frozen=True, slots=True)
class _Relax:
    """A user waypoint within ``c`` of an obstacle or of the box (or in an inflation's
    corner): segments from it keep ``rho = min(c, c_w)`` within ``radius = c`` of it."""

    index: int
    point: FloatArray
    own_clearance: float
    rho: float
    radius: float
    escape: FloatArray | None


class _Planner:
    """One call of :func:`plan_route`: the scene, the waypoints and their relaxations."""

    def __init__(
        self,
        waypoints: FloatArray,
        scene: Scene,
        item_prefix: str,
        probe: bool = False,
    ) -> None:
        self.W = waypoints
        self.scene = scene
        # A probe only answers "is there a route?" for _fail: it never probes further.
        self.probe = probe
        self.c = scene.clearance
        self.prefix = item_prefix
        self.relax: list[_Relax | None] = []
        self.own: list[float] = []
        for i, w in enumerate(waypoints):
            relax, own = self._classify(i, w)
            self.relax.append(relax)
            self.own.append(own)

    # --- waypoints ----------------------------------------------------------------------

    def _classify(self, i: int, w: FloatArray) -> tuple[_Relax | None, float]:
        scene, c = self.scene, self.c
        item = f"{self.prefix}.{i}"
        env_slack = point_environment_slack(w, scene.env_lower, scene.env_upper)
        if env_slack <= 0.0:
            raise NoRouteError(
                item,
                "waypoint-outside-environment",
                f"waypoint {i} at {_fmt(w)} lies {'on' if env_slack == 0 else 'outside'} the "
                f"environment box [{_fmt(scene.env_lower)}, {_fmt(scene.env_upper)}]; move it "
                "inside the box or enlarge the box",
            )
        own = min(env_slack, 2.0 * c)
        escape: FloatArray | None = None
        if env_slack < c:
            lower_gap = w - scene.env_lower
            upper_gap = scene.env_upper - w
            axis = int(np.argmin(np.minimum(lower_gap, upper_gap)))
            escape = np.zeros(3)
            escape[axis] = 1.0 if lower_gap[axis] <= upper_gap[axis] else -1.0
        near = scene.near_box(w - 2.0 * c, w + 2.0 * c)
        for k in near.tolist():
            obstacle = scene.obstacles[k]
            d = obstacle.distance(w)
            if d <= 0.0:
                raise NoRouteError(
                    item,
                    "waypoint-in-obstacle",
                    f"waypoint {i} at {_fmt(w)} lies "
                    f"{'on' if obstacle.penetration(w) == 0 else 'inside'} obstacle "
                    f"{obstacle.name!r} (obstacles.{k}); move it outside the obstacle",
                )
            if d < own:
                own = d
                y = obstacle.closest_point(w)
                escape = (w - y) / float(np.linalg.norm(w - y))
        in_corner = bool(scene.blocked_points(w[None, :], near)[0])
        if own >= c and not in_corner:
            return None, own
        rho = min(c, own) - RELAX_TOLERANCE
        return _Relax(i, w, own, rho, c, escape), own

    def _exits(self, relax: _Relax, candidates: IntArray, member: NDArray[np.bool_]) -> FloatArray:
        """Exit nodes of a relaxed waypoint: free points at distance ~c and 2c from it."""
        directions = [np.array(d, dtype=float) for d in _LATTICE]
        if relax.escape is not None:
            directions.insert(0, relax.escape)
        points = []
        for radius in (self.c + 2.0 * NODE_OFFSET, 2.0 * self.c):
            for d in directions:
                points.append(relax.point + radius * d / float(np.linalg.norm(d)))
        pts = np.array(points)
        margin = self.c + NODE_OFFSET
        inside = np.all(pts >= self.scene.env_lower + margin, axis=1) & np.all(
            pts <= self.scene.env_upper - margin, axis=1
        )
        pts = pts[inside]
        if pts.shape[0]:
            pts = pts[~self.scene.blocked_points(pts, candidates, member)]
        return pts

    # --- segment tests ------------------------------------------------------------------

    def segment_ok(
        self,
        a: FloatArray,
        b: FloatArray,
        ra: _Relax | None,
        rb: _Relax | None,
        candidates: IntArray | None,
        exact: bool,
        member: NDArray[np.bool_] | None = None,
    ) -> bool:
        """Does ``a -> b`` keep the clearance (with the relaxation of a relaxed end)?

        ``exact``: after the conservative test fails, try the exact distance; otherwise the
        conservative test decides (the graph search). ``candidates``: obstacles that can
        meet the segment (None: found here), ascending; ``member``: their mask, to test
        through the grid (:meth:`Scene.membership`).
        """
        scene, c = self.scene, self.c
        d = b - a
        length = float(np.linalg.norm(d))
        if length == 0.0:
            return True
        if candidates is None:
            candidates = scene.near_box(np.minimum(a, b), np.maximum(a, b))
        if ra is None and rb is None:
            if not scene.blocked(a, b, candidates, c, member):
                return True
            return exact and scene.clear_exact(a, b, candidates, c, member)
        ta = min(1.0, ra.radius / length) if ra is not None else 0.0
        tb = max(0.0, 1.0 - rb.radius / length) if rb is not None else 1.0
        cuts = sorted({0.0, 1.0, ta, tb})
        for t0, t1 in itertools.pairwise(cuts):
            if t1 <= t0:
                continue
            mid = 0.5 * (t0 + t1)
            rho = c
            relaxed = False
            if ra is not None and mid <= ta:
                rho, relaxed = min(rho, ra.rho), True
            if rb is not None and mid >= tb:
                rho, relaxed = min(rho, rb.rho), True
            p0 = a if t0 == 0.0 else a + t0 * d
            p1 = b if t1 == 1.0 else a + t1 * d
            if not (scene.inside_env(p0, rho) and scene.inside_env(p1, rho)):
                return False
            if relaxed:
                near = scene.near_box(np.minimum(p0, p1), np.maximum(p0, p1))
                if scene.blocked(p0, p1, near, rho) and not scene.clear_exact(p0, p1, near, rho):
                    return False
            elif scene.blocked(p0, p1, candidates, c, member) and not (
                exact and scene.clear_exact(p0, p1, candidates, c, member)
            ):
                return False
        return True

    def leg_ok(self, i: int) -> Callable[[FloatArray, FloatArray, bool, bool], bool]:
        """Exact segment test for post-processing user leg ``i``: the flags say whether the
        segment starts at ``w_i`` / ends at ``w_{i+1}`` (where relaxation applies)."""
        ra, rb = self.relax[i], self.relax[i + 1]

        def ok(p: FloatArray, q: FloatArray, at_start: bool, at_end: bool) -> bool:
            return self.segment_ok(
                p, q, ra if at_start else None, rb if at_end else None, None, exact=True
            )

        return ok

    # --- one user leg -------------------------------------------------------------------

    def plan_leg(self, i: int) -> tuple[FloatArray, LegInfo]:
        a, b = self.W[i], self.W[i + 1]
        ra, rb = self.relax[i], self.relax[i + 1]
        straight = float(np.linalg.norm(b - a))
        if self.segment_ok(a, b, ra, rb, None, exact=True):
            return np.vstack([a, b]), LegInfo(i, 0, 1, True, straight, straight, 0, 0, 0)
        bounds: list[float] = [
            max((1.0 + s) * straight, straight + 4.0 * self.c) for s in BOUND_SLACKS
        ]
        bounds.append(math.inf)
        searches = 0
        found: tuple[FloatArray, _LegGraph, IntArray] | None = None
        graph: _LegGraph | None = None
        closed = 0
        while bounds:
            bound = bounds.pop(0)
            graph = self._leg_graph(i, bound)
            result = lazy_astar_grid(graph.points, 0, 1, graph)
            searches += 1
            closed = result.closed
            if result.path is None and math.isinf(bound):
                # Second tier (docs/planning.md, "Openings"): the nodes inside openings
                # framed by several obstacles, only where the first tier has no path.
                graph = self._leg_graph(i, bound, openings=True)
                result = lazy_astar_grid(graph.points, 0, 1, graph)
                searches += 1
                closed = result.closed
                if result.path is None:
                    self._fail(i, graph, result.reached)
            if result.path is None:
                continue
            if result.cost <= bound * (1.0 + 1e-12):
                found = (graph.points[result.path], graph, result.path)
                break
            bounds = [result.cost * (1.0 + 1e-9)]  # the optimum lies within this bound
        assert found is not None and graph is not None
        points, graph, path = found
        meta = [graph.meta(int(j)) for j in path]
        points = self._improve(i, points.copy(), meta)
        length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        # No route is shorter than the straight leg: a shortcut can only save GAIN of a
        # route at least 1 / (1 - GAIN) times that long (so nearly straight legs pay nothing).
        if graph.openings is None and length * (1.0 - SHORTCUT_GAIN) > straight:
            shortcut = self._opening_shortcut(i, length)
            if shortcut is not None:
                points, graph, length, extra_closed = shortcut
                closed += extra_closed
                searches += 1
        info = LegInfo(
            i, 0, points.shape[0] - 1, False, length, straight, graph.points.shape[0], closed,
            searches,
        )  # fmt: skip
        return points, info

    def _opening_shortcut(
        self, i: int, length: float
    ) -> tuple[FloatArray, _LegGraph, float, int] | None:
        """Leg ``i`` searched once more with the opening nodes inside the ellipsoid of its
        first-tier route's ``length`` [m]: the improved route, its graph, its length and
        the nodes closed, when it is shorter by more than SHORTCUT_GAIN; else None."""
        graph = self._leg_graph(i, length * (1.0 + 1e-9), openings=True)
        if not graph.openings:
            return None
        result = lazy_astar_grid(graph.points, 0, 1, graph)
        if result.path is None or result.cost >= length * (1.0 - SHORTCUT_GAIN):
            return None
        path = result.path
        meta = [graph.meta(int(j)) for j in path]
        points = self._improve(i, graph.points[path].copy(), meta)
        shorter = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        if shorter >= length * (1.0 - SHORTCUT_GAIN):
            return None
        return points, graph, shorter, result.closed

    def _leg_graph(self, i: int, bound: float, openings: bool = False) -> _LegGraph:
        a, b = self.W[i], self.W[i + 1]
        scene = self.scene
        if math.isinf(bound):
            candidates = scene.everything()
        else:
            lo, hi = _ellipsoid_box(a, b, bound)
            candidates = scene.near_box(lo, hi)
        member = scene.membership(candidates)
        chunks: list[FloatArray] = [a[None, :], b[None, :]]
        owners: list[IntArray] = [np.array([-1, -1], dtype=np.int64)]
        locals_: list[IntArray] = [np.array([-1, -1], dtype=np.int64)]
        relax: dict[int, _Relax] = {}
        ra, rb = self.relax[i], self.relax[i + 1]
        if ra is not None:
            relax[0] = ra
        if rb is not None:
            relax[1] = rb
        for r in (ra, rb):
            if r is not None:
                exits = self._exits(r, candidates, member)
                chunks.append(exits)
                owners.append(np.full(exits.shape[0], -1, dtype=np.int64))
                locals_.append(np.full(exits.shape[0], -1, dtype=np.int64))
        # The nodes of every candidate, then one vectorised ellipsoid test over them all
        # (row by row the same arithmetic as one obstacle at a time).
        groups: list[tuple[int, FloatArray]] = []
        for k in candidates.tolist():
            nodes = scene.nodes_of(k)
            if nodes is not None and nodes.points.shape[0]:
                groups.append((k, nodes.points))
        if groups:
            sizes = np.array([pts.shape[0] for _, pts in groups], dtype=np.int64)
            every = np.vstack([pts for _, pts in groups])
            owner = np.repeat(np.array([k for k, _ in groups], dtype=np.int64), sizes)
            local = np.arange(every.shape[0], dtype=np.int64) - np.repeat(
                np.cumsum(sizes) - sizes, sizes
            )
            if not math.isinf(bound):
                reach = np.linalg.norm(every - a, axis=1) + np.linalg.norm(every - b, axis=1)
                keep = np.flatnonzero(reach <= bound)
                every, owner, local = every[keep], owner[keep], local[keep]
            chunks.append(every)
            owners.append(owner)
            locals_.append(local)
        added: int | None = None
        if openings:
            extra = opening_nodes(scene, candidates)
            if not math.isinf(bound) and extra.shape[0]:
                reach = np.linalg.norm(extra - a, axis=1) + np.linalg.norm(extra - b, axis=1)
                extra = extra[reach <= bound]
            added = int(extra.shape[0])
            chunks.append(extra)
            owners.append(np.full(extra.shape[0], -1, dtype=np.int64))
            locals_.append(np.full(extra.shape[0], -1, dtype=np.int64))
        points = np.ascontiguousarray(np.vstack(chunks))
        return _LegGraph(
            self, points, np.concatenate(owners), np.concatenate(locals_), relax, candidates,
            member, added,
        )  # fmt: skip

    # --- post-processing ----------------------------------------------------------------

    def _improve(self, i: int, points: FloatArray, meta: list[_Meta | None]) -> FloatArray:
        ok = self.leg_ok(i)
        points, meta = _shortcut(points, meta, ok)
        for _ in range(_SWEEPS):
            if not self._slide(points, meta, ok):
                break
        points, meta = _shortcut(points, meta, ok)
        for _ in range(_SWEEPS):
            if not self._tighten(points, meta, ok):
                break
        points, meta = _shortcut(points, meta, ok)
        return points

    def _slide(self, points: FloatArray, meta: list[_Meta | None], ok: _Ok) -> bool:
        """Slide each via-point along its inflated edge (or, at a vertex, along the best
        incident edge) to the point that shortens the route most; True if any moved."""
        moved = False
        m = points.shape[0] - 1
        for j in range(1, m):
            info = meta[j]
            if info is None:
                continue
            nodes = self.scene.nodes_of(info.obstacle)
            assert nodes is not None
            prev, nxt = points[j - 1], points[j + 1]
            current = _through(prev, points[j], nxt)
            if info.edge >= 0:
                options = [(info.edge, info.s)]
            else:
                incident = np.nonzero(np.any(nodes.edge_ends == info.vertex, axis=1))[0]
                options = [
                    (int(e), 0.0 if nodes.edge_ends[e, 0] == info.vertex else 1.0) for e in incident
                ]
            best: tuple[float, FloatArray, int, float] | None = None
            for e, s_now in options:
                p = nodes.vertices[nodes.edge_ends[e, 0]]
                q = nodes.vertices[nodes.edge_ends[e, 1]]
                s_best = _unfold(prev, nxt, p, q)
                for s in _towards(s_now, s_best):
                    x = p + s * (q - p)
                    gain = current - _through(prev, x, nxt)
                    if gain <= _IMPROVEMENT:
                        continue
                    if best is not None and gain <= best[0]:
                        break
                    if ok(prev, x, j == 1, False) and ok(x, nxt, False, j + 1 == m):
                        best = (gain, x, e, s)
                        break
            if best is not None:
                _, x, e, s = best
                points[j] = x
                ends = nodes.edge_ends[e]
                if s <= 0.0 or s >= 1.0:
                    meta[j] = _Meta(info.obstacle, -1, int(ends[0] if s <= 0.0 else ends[1]), 0.0)
                else:
                    meta[j] = _Meta(info.obstacle, e, -1, s)
                moved = True
        return moved

    def _tighten(self, points: FloatArray, meta: list[_Meta | None], ok: _Ok) -> bool:
        """Move each via-point towards the chord of its neighbours as far as the exact
        clearance allows (halving the step up to 6 times); True if any moved."""
        moved = False
        m = points.shape[0] - 1
        for j in range(1, m):
            prev, nxt = points[j - 1], points[j + 1]
            x = points[j]
            chord = nxt - prev
            span = float(chord @ chord)
            if span == 0.0:
                continue
            t = min(1.0, max(0.0, float((x - prev) @ chord) / span))
            target = prev + t * chord
            current = _through(prev, x, nxt)
            step = 1.0
            for _ in range(6):
                y = x + step * (target - x)
                if current - _through(prev, y, nxt) <= _IMPROVEMENT:
                    break
                if (
                    self.scene.inside_env(y, self.c)
                    and ok(prev, y, j == 1, False)
                    and ok(y, nxt, False, j + 1 == m)
                ):
                    points[j] = y
                    meta[j] = None
                    moved = True
                    break
                step *= 0.5
        return moved

    # --- failure ------------------------------------------------------------------------

    def _probe(self, i: int, clearance: float) -> Route | None:
        """Leg ``i`` alone planned with ``clearance`` (no corridors, no further probes), or
        None when it has no route."""
        try:
            return _plan_route(
                self.W[i : i + 2],
                self.scene.obstacles,
                EnvironmentBox(self.scene.env_lower, self.scene.env_upper),
                clearance,
                edge_spacing=self.scene.edge_spacing,
                max_edge_samples=self.scene.max_edge_samples,
                corridors=False,
                corridor_radius=None,
                corridor_margin=DEFAULT_MARGIN,
                item_prefix=self.prefix,
                probe=True,
            )
        except NoRouteError:
            return None

    def _largest_working_clearance(
        self, i: int, working: float, trial: Route
    ) -> tuple[float, Route]:
        """The largest clearance on the centimetre lattice with which leg ``i`` has a route,
        by bisection between ``working`` (has ``trial``) and ``c`` (has none): the free space
        shrinks as the clearance grows, so existence is monotone. Returns it and its route;
        below 1 cm, ``working`` itself."""
        low = math.floor(working * 100.0)  # [cm] works (monotone), probed below if used
        high = math.ceil(self.c * 100.0)  # [cm] >= c: fails
        if low < 1:
            return working, trial
        best: Route | None = trial if low / 100.0 == working else None
        while high - low > 1:
            middle = (low + high) // 2
            found = self._probe(i, middle / 100.0)
            if found is None:
                high = middle
            else:
                low, best = middle, found
        if best is None:
            best = self._probe(i, low / 100.0)
            if best is None:  # pragma: no cover - monotone in c; never trust it blindly
                return working, trial
        return low / 100.0, best

    def _fail(self, i: int, graph: _LegGraph, reached: IntArray) -> None:
        """Raise the NoRouteError that says why leg ``i`` has no route."""
        c = self.c
        leg = f"leg {i}->{i + 1}"
        back = lazy_astar_grid(graph.points, 1, 0, graph).reached
        for index, reached_end in ((i, reached), (i + 1, back)):
            if reached_end.shape[0] <= 1:
                r = self.relax[index]
                where = (
                    f"lies {r.own_clearance:.3g} m from the nearest obstacle or box face, within "
                    f"the clearance c = {c:.3g} m, and no straight exit keeps its own clearance"
                    if r is not None
                    else "is closed in by obstacles"
                )
                raise NoRouteError(
                    f"{self.prefix}.{index}",
                    "waypoint-enclosed",
                    f"waypoint {index} at {_fmt(self.W[index])} {where}; move it into open "
                    "space or lower the clearance",
                )
        if not self.probe:
            for factor in (0.5, 0.25, 0.125):
                trial = self._probe(i, c * factor)
                if trial is None:
                    continue
                best, trial = self._largest_working_clearance(i, c * factor, trial)
                raise NoRouteError(
                    leg,
                    "clearance-too-large",
                    f"no path from waypoint {i} to {i + 1} keeps the clearance c = {c:.3g} m: "
                    f"every way passes a gap narrower than 2c; the largest clearance that "
                    f"works is c = {best:.4g} m (to 1 cm), with a route of "
                    f"{trial.length_m:.4g} m. Lower the clearance or move the waypoints",
                    suggested_clearance=best,
                )
        # Not connected even with c / 8: the end whose side of the graph is smaller is the
        # one closed in (a pocket has few nodes around it, the open world many).
        pocket = i if reached.shape[0] <= back.shape[0] else i + 1
        raise NoRouteError(
            f"{self.prefix}.{pocket}",
            "waypoint-enclosed",
            f"waypoint {pocket} at {_fmt(self.W[pocket])} is closed in by obstacles: no path "
            f"leads from waypoint {i} to {i + 1} even with clearance {c * 0.125:.3g} m; move "
            "it into open space",
        )


_Ok = Callable[[FloatArray, FloatArray, bool, bool], bool]


@dataclass(frozen=True, slots=True)
class _Meta:
    """Where a via-point lies: on edge ``edge`` (at ``s`` in (0, 1)) or at vertex ``vertex``
    of obstacle ``obstacle``'s node polytope."""

    obstacle: int
    edge: int
    vertex: int
    s: float


class _LegGraph:
    """The graph of one user leg and the :class:`~search.EdgeOracle` of its edges.

    Nodes 0 and 1 are the leg's two user waypoints, then their exit nodes, then obstacle
    nodes; the conservative test decides edges (the exact one is for post-processing),
    against the leg's ``candidates`` (ascending) through the grid (``member``, their mask).
    """

    def __init__(
        self,
        planner: _Planner,
        points: FloatArray,
        owner: IntArray,
        local: IntArray,
        relax: dict[int, _Relax],
        candidates: IntArray,
        member: NDArray[np.bool_],
        openings: int | None = None,
    ) -> None:
        self.planner = planner
        # None: the first tier; else the number of opening nodes (the last rows) it holds.
        self.openings = openings
        self.points = points
        self.owner = owner
        self.local = local
        self.relax = relax
        self.candidates = candidates
        self.member = member
        self.relaxed = np.zeros(points.shape[0], dtype=bool)
        self.relaxed[list(relax)] = True

    def meta(self, j: int) -> _Meta | None:
        k = int(self.owner[j])
        if k < 0:
            return None
        nodes = self.planner.scene.nodes_of(k)
        assert nodes is not None
        row = int(self.local[j])
        edge = int(nodes.edge[row])
        if edge < 0:
            return _Meta(k, -1, int(nodes.vertex[row]), 0.0)
        p = nodes.vertices[nodes.edge_ends[edge, 0]]
        q = nodes.vertices[nodes.edge_ends[edge, 1]]
        s = float((nodes.points[row] - p) @ (q - p) / float((q - p) @ (q - p)))
        return _Meta(k, edge, -1, min(max(s, 0.0), 1.0))

    def special_nodes(self) -> IntArray:
        """The relaxed waypoints: their edges need :meth:`_Planner.segment_ok`."""
        return np.array(sorted(self.relax), dtype=np.int64)

    def edge_arrays(self) -> kernels.SegmentArrays:
        """The grid test :meth:`free` runs between the other nodes."""
        scene = self.planner.scene
        return scene.segment_arrays(self.candidates, self.member, scene.clearance)

    def free(self, i: int, j: int) -> bool:
        ri, rj = self.relax.get(i), self.relax.get(j)
        if ri is None and rj is None:
            scene = self.planner.scene
            return not scene.blocked(
                self.points[i], self.points[j], self.candidates, scene.clearance, self.member
            )
        return self.planner.segment_ok(
            self.points[i], self.points[j], ri, rj, self.candidates, exact=False,
            member=self.member,
        )  # fmt: skip

    def first_free(self, i: int, candidates: IntArray) -> int:
        if i in self.relax:
            for pos, j in enumerate(candidates.tolist()):
                if self.free(i, j):
                    return pos
            return -1
        scene = self.planner.scene
        origin = self.points[i]
        # A relaxed target needs Python's segment_ok: the runs between them go compiled.
        special = np.flatnonzero(self.relaxed[candidates]).tolist() if self.relax else []
        n = candidates.shape[0]
        begin = 0
        for stop in [*special, n]:
            if stop > begin:
                found = scene.first_free(
                    origin, self.points, candidates[begin:stop], self.candidates, self.member
                )
                if found >= 0:
                    return begin + found
            if stop < n and self.free(i, int(candidates[stop])):
                return stop
            begin = stop + 1
        return -1


_LATTICE = tuple(
    (x, y, z) for z in (1, 0, -1) for y in (0, 1, -1) for x in (0, 1, -1) if (x, y, z) != (0, 0, 0)
)
"""The 26 directions of a 3x3x3 lattice, upwards first (a route usually leaves upwards)."""


def _fmt(vector: ArrayLike) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in np.asarray(vector).ravel()) + "]"


def _through(prev: FloatArray, x: FloatArray, nxt: FloatArray) -> float:
    return float(np.linalg.norm(x - prev) + np.linalg.norm(nxt - x))


def _unfold(a: FloatArray, b: FloatArray, p: FloatArray, q: FloatArray) -> float:
    """Parameter s in [0, 1] of the point of ``p -> q`` minimising ``|x - a| + |x - b|``:
    rotate ``b`` about the line into ``a``'s half-plane, on the other side; the straight line
    from ``a`` to it crosses the line there (closed form of a convex 1-D problem)."""
    e = q - p
    length = float(np.linalg.norm(e))
    if length == 0.0:
        return 0.0
    u = e / length
    sa = float((a - p) @ u)
    sb = float((b - p) @ u)
    ra = float(np.linalg.norm((a - p) - sa * u))
    rb = float(np.linalg.norm((b - p) - sb * u))
    sigma = 0.5 * (sa + sb) if ra + rb == 0.0 else sa + (sb - sa) * ra / (ra + rb)
    return min(1.0, max(0.0, sigma / length))


def _towards(s_now: float, s_best: float) -> list[float]:
    """The best parameter, then points halfway back towards the current one (the length is
    convex along the edge, so each is an improvement)."""
    out = [s_best]
    s = s_best
    for _ in range(6):
        s = 0.5 * (s + s_now)
        out.append(s)
    return out


def _shortcut(
    points: FloatArray, meta: list[_Meta | None], ok: _Ok
) -> tuple[FloatArray, list[_Meta | None]]:
    """Greedy shortcutting: from each kept point, jump to the farthest point it sees."""
    m = points.shape[0] - 1
    keep = [0]
    i = 0
    while i < m:
        j = m
        while j > i + 1 and not ok(points[i], points[j], i == 0, j == m):
            j -= 1
        keep.append(j)
        i = j
    return points[keep].copy(), [meta[k] for k in keep]


def _ellipsoid_box(a: FloatArray, b: FloatArray, bound: float) -> tuple[FloatArray, FloatArray]:
    """Bounding box of ``{x : |x - a| + |x - b| <= bound}``."""
    centre = 0.5 * (a + b)
    focal = float(np.linalg.norm(b - a))
    semi_major = 0.5 * bound
    semi_minor = math.sqrt(max(semi_major**2 - 0.25 * focal**2, 0.0))
    u = (b - a) / focal if focal > 0.0 else np.zeros(3)
    half = np.sqrt(semi_major**2 * u**2 + semi_minor**2 * (1.0 - u**2))
    return centre - half, centre + half


def plan_route(
    waypoints: ArrayLike,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox,
    clearance: float,
    *,
    edge_spacing: float | None = None,
    max_edge_samples: int = 3,
    corridors: bool = True,
    corridor_radius: float | None = None,
    corridor_margin: float = DEFAULT_MARGIN,
    item_prefix: str = "mission.waypoints",
) -> Route:
    """Plan a route through ``waypoints`` that keeps ``clearance`` from ``obstacles``.

    Args:
        waypoints: the user's waypoints [m] (q, 3), q >= 2, visited in order.
        obstacles: the obstacles (convex polytopes; overlapping allowed).
        environment: the flight volume; its lower z is the ground.
        clearance: ``c`` [m] > 0 (see :func:`~waypoint_mpc.planning.default_clearance`).
        edge_spacing: [m] spacing of the nodes sampled along inflated edges (default
            ``max(2 c, 2 m)``), at most ``max_edge_samples`` per edge.
        corridors: also build the safe flight corridors (one per route leg).
        corridor_radius: [m] how far a corridor reaches beyond its leg's bounding box
            (default ``max(4 c, 3 m)``).
        corridor_margin: ``mu`` [m], how far inside its corridor each leg stays at least.
        item_prefix: how errors name waypoint ``i``: ``f"{item_prefix}.{i}"``.

    Returns:
        The :class:`Route`; see the module docstring for the rule it keeps.

    Raises:
        ConfigError: malformed waypoints or clearance.
        NoRouteError: no route exists; ``item`` and ``reason`` say where and why.
    """
    return _plan_route(
        waypoints,
        obstacles,
        environment,
        clearance,
        edge_spacing=edge_spacing,
        max_edge_samples=max_edge_samples,
        corridors=corridors,
        corridor_radius=corridor_radius,
        corridor_margin=corridor_margin,
        item_prefix=item_prefix,
        probe=False,
    )


def _largest_clearance_below(
    limit: float, plan: Callable[[float], Route]
) -> tuple[float | None, NoRouteError | None]:
    """The largest clearance [m] on the centimetre lattice, strictly below ``limit`` [m],
    with which ``plan`` finds a route (bisection: the free space shrinks as the clearance
    grows, so existence is monotone), or None when not even 1 cm works; beside it, why
    1 cm failed when it was tried and failed (so the refusal can name the real obstacle)."""
    failures: dict[int, NoRouteError] = {}

    def works(cm: int) -> bool:
        try:
            plan(cm / 100.0)
        except NoRouteError as error:
            failures[cm] = error
            return False
        return True

    top = math.ceil(limit * 100.0) - 1  # [cm] the largest lattice value below the limit
    if top < 1:
        return None, None
    if works(top):
        return top / 100.0, None
    low, high = 0, top  # [cm] low works (0: nothing tried yet), high fails
    while high - low > 1:
        middle = (low + high) // 2
        if works(middle):
            low = middle
        else:
            high = middle
    return (low / 100.0, None) if low >= 1 else (None, failures.get(1))


def _plan_route(
    waypoints: ArrayLike,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox,
    clearance: float,
    *,
    edge_spacing: float | None,
    max_edge_samples: int,
    corridors: bool,
    corridor_radius: float | None,
    corridor_margin: float,
    item_prefix: str,
    probe: bool,
) -> Route:
    """:func:`plan_route`; a ``probe`` (a smaller clearance tried by a failing plan to
    explain its failure) fails without probing further, so the search terminates."""
    t_start = time.perf_counter()
    W = np.array(waypoints, dtype=float)
    if W.ndim != 2 or W.shape[1] != 3 or W.shape[0] < 2:
        raise ConfigError(item_prefix, W.shape, "need at least 2 waypoints, shape (q, 3)")
    if not np.all(np.isfinite(W)):
        raise ConfigError(item_prefix, "non-finite", "waypoints must be finite numbers")
    c = float(clearance)
    if not (math.isfinite(c) and c > 0.0):
        raise ConfigError("clearance", clearance, "must be a finite distance > 0 [m]")
    if max_edge_samples < 0:
        raise ConfigError("max_edge_samples", max_edge_samples, "must be >= 0")
    spacing = max(2.0 * c, 2.0) if edge_spacing is None else float(edge_spacing)
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ConfigError("edge_spacing", edge_spacing, "must be a finite distance > 0 [m]")
    lower = np.asarray(environment.lower, dtype=float)
    upper = np.asarray(environment.upper, dtype=float)
    thinnest = float(np.min(upper - lower))
    if thinnest <= 2.0 * c:
        axis = "xyz"[int(np.argmin(upper - lower))]
        best, smallest_failure = None, None
        if not probe:
            best, smallest_failure = _largest_clearance_below(
                0.5 * thinnest,
                lambda trial: _plan_route(
                    W, obstacles, environment, trial, edge_spacing=edge_spacing,
                    max_edge_samples=max_edge_samples, corridors=False, corridor_radius=None,
                    corridor_margin=corridor_margin, item_prefix=item_prefix, probe=True,
                ),
            )  # fmt: skip
        advice = (
            f"the largest clearance that works is c = {best:.4g} m (to 1 cm)"
            if best is not None
            else f"no clearance of 1 cm or more works; use one below {0.5 * thinnest:.4g} m"
        )
        if best is None and smallest_failure is not None:  # name what blocks even 1 cm
            advice += (
                f" (even c = 1 cm fails at {smallest_failure.item}: "
                f"{smallest_failure.reason}: {smallest_failure.detail})"
            )
        raise NoRouteError(
            "environment",
            "clearance-too-large",
            f"the environment box is {thinnest:.4g} m across on {axis}: keeping c = {c:.4g} m "
            f"from both sides leaves no room; {advice}",
            suggested_clearance=best,
        )
    scene = Scene(obstacles, environment, c, spacing, max_edge_samples)
    planner = _Planner(W, scene, item_prefix, probe)
    pieces: list[FloatArray] = [W[:1]]
    legs: list[LegInfo] = []
    user_index = [0]
    row = 0
    for i in range(W.shape[0] - 1):
        points, info = planner.plan_leg(i)
        pieces.append(points[1:])
        last = row + points.shape[0] - 1
        legs.append(
            LegInfo(
                info.user_leg, row, last, info.direct, info.length_m, info.straight_m,
                info.graph_nodes, info.closed_nodes, info.searches,
            )
        )  # fmt: skip
        user_index.append(last)
        row = last
    route_points = np.vstack(pieces)
    radius = max(4.0 * c, 3.0) if corridor_radius is None else float(corridor_radius)
    distances = np.full(route_points.shape[0] - 1, np.inf)
    built: list[Corridor] = []
    for j in range(route_points.shape[0] - 1):
        a, b = route_points[j], route_points[j + 1]
        near = scene.near_box(np.minimum(a, b) - radius, np.maximum(a, b) + radius)
        for k in near.tolist():
            d = segment_polytope_distance(a, b, scene.obstacles[k], scene.edges_of(k)).distance
            distances[j] = min(distances[j], d)
        if corridors:
            built.append(
                build_corridor(
                    a, b, scene.obstacles, environment, c, radius=radius,
                    margin=corridor_margin, candidates=near.tolist(), edges_of=scene.edges_of,
                )
            )  # fmt: skip
    length = float(np.linalg.norm(np.diff(route_points, axis=0), axis=1).sum())
    return Route(
        waypoints=np.asarray(_read_only(route_points)),
        user_index=np.asarray(_read_only(user_index, np.int64)),
        clearance=c,
        length_m=length,
        planning_time_s=time.perf_counter() - t_start,
        legs=tuple(legs),
        waypoint_clearance_m=np.asarray(_read_only(planner.own)),
        leg_distance_m=np.asarray(_read_only(distances)),
        corridors=tuple(built),
    )
