"""Solving the guidance QP fast and never failing silently: DAQP, warm-started, softened
only when the hard problem is infeasible.

Each step first solves the hard QP of docs/method.md §3 (``qp``). Infeasibility is normal in this
method (a vehicle too fast to stop before a face, or one that has already entered an
obstacle); when DAQP reports it (or fails otherwise, or the merged bounds of one axis
cross, see ``SoftenedQPSolver``), the step is solved again with the
position rows (environment box and obstacle faces) softened by one slack ``s_t >= 0`` [m]
per predicted step ``t``, shared by all position rows of that step, under an exact penalty:

    min  dU' H dU - 2 b' dU  +  mu * sum_t s_t  +  (w/2) * sum_t s_t^2
    s.t. G_t dU - s_t <= r_max - f_t,   -G_t dU - s_t <= f_t - r_min,
         -n . (f_t + G_t dU) - s_t <= -c              (each chosen face (n, c)),
         u_min - u_{k-1} <= T_M dU <= u_max - u_{k-1}  (hard),   s >= 0.

The linear term makes the penalty exact: were the hard QP feasible, the softened optimum
would have ``s = 0`` and equal the hard one (``mu`` exceeds the multipliers), so the two
stages agree wherever both apply. When the hard QP is infeasible, the slacks are minimised
in L1 over the horizon: the vehicle brakes or leaves as hard as the (always hard) thrust
box allows. ``w`` is a small quadratic weight that keeps DAQP's Hessian positive definite.
The thrust rows admit ``dU = 0`` with large ``s``, so the softened QP always has a solution.

DAQP (dual active set, MIT) keeps the factorisation of the constant Hessian and the last
active set in a ``daqp.Model``: each step only updates the vectors, which warm-starts the
active set from the previous step. Obstacle faces on coordinate axes (every face of a box)
tighten the environment rows instead of adding rows, so their rows never change; only
other faces add rows, and a new set of them needs a new workspace. The hard stage is the
common path and the smaller problem (no slack variables, two-sided rows), so it sets the
step time.

That is :class:`SoftenedQPSolver`, the ``face`` mode's, kept as the study's. The
``separating`` and ``corridor`` modes use :class:`PrioritySoftenedSolver`: the same two
stages, with two differences.

1. **Softening with priorities.** One shared slack lets a stage that must violate one row
   violate every other position row of that stage by as much for free: a vehicle that
   cannot stop before an obstacle also dives below the ground, or leaves the box, if that
   helps the tracking. The softened stage therefore has one slack per stage *and per kind*:
   the ground (``z >= r_min,z``), the obstacles (every avoidance row) and the walls (the
   other five faces of the environment box, ceiling included), with penalties

       ground  mu_g = 10 mu  >  obstacles  mu_o = mu  >  walls  mu_w = mu / 10

   (``mu`` = ``SofteningSettings.penalty``, 1e5; each can be set). The ground is exact and
   fatal; an obstacle row is a conservative plane (violating it by ``s`` enters the obstacle
   by at most ``s``); the walls are a geofence. A factor 10 between kinds is far above the
   exchange rates the dynamics offer (about one metre for one), so no kind is traded for a
   higher one, and even ``mu_w`` exceeds the position rows' multipliers (a few hundred), so
   every penalty stays exact. The thrust box stays hard. The slack of each kind (its
   largest over the horizon) is reported in :class:`QPSolution`.
2. **Rows that change every step.** Separating half-spaces turn with the plan, so their
   rows change every step, and DAQP re-derives its internal ``A R^-1`` from the whole
   matrix whenever a row changes (~0.5 us a row for this Hessian). The QP is therefore
   posed in ``w = L' dU`` (``L L' = 2H``, Cholesky), where the Hessian is the identity and
   DAQP's re-derivation is a copy and a scaling: ``J = 0.5 ||w||^2 + (L^-1 q)' w``, rows
   ``A L^-T``, ``dU = L^-T w`` (the same optimum). Axis faces are not folded into the
   environment rows in these modes (each kind needs its own slack).
"""

from __future__ import annotations

import enum
import itertools
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.qp import GuidanceQP
from waypoint_mpc.guidance.step_kernel import GENERAL_FACE, all_finite, face_axis_codes

FloatArray = NDArray[np.float64]

PRIMAL_TOLERANCE = 1e-9
"""DAQP's primal feasibility tolerance (its default, 1e-6, moves the optimum by ~1e-5)."""

SLACK_TOLERANCE = 1e-6
"""[m] slack above this marks a step as softened."""

_DAQP_EXIT_MESSAGES = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "non-convex problem",
    -6: "initial working set overdetermined",
}

_OPTIMAL = _DAQP_EXIT_MESSAGES[1]


class SolveStatus(enum.Enum):
    """Outcome of one QP solve."""

    OPTIMAL = "optimal"
    SOFTENED = "optimal with softened position constraints"
    FAILED = "solver failed: fallback command applied"


@dataclass(frozen=True, slots=True, eq=False)
class QPSolution:
    """The answer of one solve and its diagnostics.

    Attributes:
        dU: input increments ``dU_k`` [m/s^2] (3M,); zeros when the solve failed.
        slack: slack per predicted step [m] (N,) (a shared read-only zero array when the
            hard stage solved).
        status: see :class:`SolveStatus`.
        exitflag: DAQP's exit flag (1 is optimal).
        message: DAQP's exit flag in words.
        iterations: active-set iterations.
        solve_time_s: wall time of the solver call [s].
        slack_obstacles_m, slack_ground_m, slack_walls_m: the largest violation over the
            horizon [m] of the obstacle (avoidance) rows, of the ground ``z >= r_min,z`` and
            of the other environment walls by the softened plan; 0 when not softened. In
            the ``face`` mode one shared slack covers all three, and these are the
            violations of each kind's rows by its plan (see ``controller``).
    """

    dU: FloatArray
    slack: FloatArray
    status: SolveStatus
    exitflag: int
    message: str
    iterations: int
    solve_time_s: float
    slack_obstacles_m: float = 0.0
    slack_ground_m: float = 0.0
    slack_walls_m: float = 0.0

    @property
    def max_slack(self) -> float:
        return float(self.slack.max()) if self.slack.size else 0.0


def _failed(
    hard_message: str,
    soft_flag: int,
    n_inputs: int,
    zero_slack: FloatArray,
    iterations: int,
    elapsed: float,
) -> QPSolution:
    """Both stages failed (the softened one with DAQP's ``soft_flag``, or with a non-finite
    answer if that flag is 1): zero increments, which the controller replaces by its
    braking fallback."""
    soft_message = _DAQP_EXIT_MESSAGES.get(soft_flag, f"exit flag {soft_flag}")
    if soft_flag == 1:
        soft_message = "non-finite solution"
    return QPSolution(
        dU=np.zeros(n_inputs),
        slack=zero_slack,
        status=SolveStatus.FAILED,
        exitflag=soft_flag,
        message=f"hard QP: {hard_message}; softened QP: {soft_message}",
        iterations=iterations,
        solve_time_s=elapsed,
    )


@dataclass(frozen=True, slots=True)
class SofteningSettings:
    """Penalty of the softened position rows.

    Attributes:
        penalty: ``mu``, linear cost per metre of slack per step; must dominate the
            multipliers of the position rows for the penalty to be exact. The cost is in
            m^2 (position error squared over the horizon), so multipliers are a few hundred
            in the reference scenarios; 1e5 leaves a wide margin while keeping DAQP well
            conditioned. ``face`` mode: the one shared slack's; ``separating`` and
            ``corridor``: the obstacles' (``mu_o``).
        quadratic_weight: ``w`` > 0, keeps the Hessian positive definite.
        ground_penalty: ``mu_g`` (separating, corridor); ``None``: ``10 mu``.
        wall_penalty: ``mu_w`` (separating, corridor); ``None``: ``mu / 10``.
    """

    penalty: float = 1e5
    quadratic_weight: float = 1.0
    ground_penalty: float | None = None
    wall_penalty: float | None = None

    @property
    def ground(self) -> float:
        """``mu_g`` [1/m]."""
        return 10.0 * self.penalty if self.ground_penalty is None else self.ground_penalty

    @property
    def walls(self) -> float:
        """``mu_w`` [1/m]."""
        return self.penalty / 10.0 if self.wall_penalty is None else self.wall_penalty

    def __post_init__(self) -> None:
        if not (np.isfinite(self.penalty) and self.penalty > 0.0):
            raise ConfigError(
                "controller.slack_penalty", self.penalty, "must be a finite number > 0"
            )
        for name in ("ground_penalty", "wall_penalty"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"controller.{name}", value, "must be a finite number > 0 or null"
                )
        if not (np.isfinite(self.quadratic_weight) and self.quadratic_weight > 0.0):
            raise ConfigError(
                "controller.slack_quadratic_weight",
                self.quadratic_weight,
                "must be a finite number > 0",
            )


class _Stage:
    """Warm-started DAQP workspaces of one stage, one per set of general faces.

    A workspace holds the factorisation for its constraint rows and its last active set.
    Faces on coordinate axes (every face of a box) share the environment rows (see
    ``step_kernel``), so a mission among boxes uses one workspace per stage for its whole
    flight, and its active set carries over when the chosen faces change. Other faces add
    rows of their own; DAQP cannot change a workspace's rows cheaply (a new set-up costs ~10
    solves), and a mission keeps returning to the same few face sets, so the most recently
    used ones are kept: coming back to a set is a warm update.
    """

    def __init__(self, daqp: Any, hessian: FloatArray, capacity: int = 8) -> None:
        self._daqp = daqp
        self.hessian = hessian
        self.capacity = capacity
        self._workspaces: OrderedDict[object, Any] = OrderedDict()

    def set_up(
        self,
        key: object,
        linear: FloatArray,
        matrix: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
    ) -> None:
        """Factor a (cold) workspace for the rows ``matrix`` (a solve then only updates it)."""
        model = self._daqp.Model()
        model.setup(self.hessian, linear, matrix, upper, lower)
        model.settings = {"primal_tol": PRIMAL_TOLERANCE}
        self._workspaces[key] = model
        if len(self._workspaces) > self.capacity:
            self._workspaces.popitem(last=False)

    def solve(
        self,
        key: object,
        linear: FloatArray,
        matrix: Callable[[], FloatArray],
        upper: FloatArray,
        lower: FloatArray,
    ) -> tuple[FloatArray, int, int]:
        """``matrix`` builds the constraint rows; it is only called for a new face set."""
        model = self._workspaces.get(key)
        if model is None:
            self.set_up(key, linear, matrix(), upper, lower)
            model = self._workspaces[key]
        else:
            self._workspaces.move_to_end(key)
            model.update(f=linear, bupper=upper, blower=lower)
        x, _, exitflag, info = model.solve()
        exitflag = int(exitflag)
        if exitflag != 1:
            # Forget its working set: the next solve starts cold, as after a fresh set-up,
            # without paying for one.
            model.update(sense=np.zeros(upper.shape[0], dtype=np.intc))
        return x, exitflag, int(info["iterations"])


class SoftenedQPSolver:
    """Two-stage warm-started DAQP solver of the guidance QP for one prediction model.

    The rows given to DAQP are those of docs/method.md §3 with each obstacle row whose face
    normal is a coordinate axis merged into the environment row of that axis (the same row of ``G``
    with the tighter bound, see ``step_kernel``): ``[G (two-sided); T_M (two-sided); P T_M
    (the tilt pyramid's, upper bounds only, docs/method.md §8.2, or none); -O_g G]``
    where ``O_g`` keeps only the other ("general") faces, rows ordered (step, face). The
    optimum is the one of ``GuidanceQP.Xi``, ``xi``; only duplicate rows are gone.

    Args:
        template: a QP of the controller (fixes ``H``, ``G``, ``T_M`` and the sizes).
        settings: the slack penalty of the softened stage.
    """

    def __init__(self, template: GuidanceQP, settings: SofteningSettings | None = None) -> None:
        import daqp

        self.settings = settings or SofteningSettings()
        model = template.model
        N, M = model.horizon, model.control_horizon
        self._N, self._M = N, M
        self._G3 = model.G.reshape(N, 3, 3 * M)
        self._minus_2Gt = np.ascontiguousarray(-2.0 * model.G.T)
        # Hard stage: variables dU.
        self._hard = _Stage(daqp, 2.0 * template.H)  # J = dU'H dU - 2b'dU -> 0.5 x'Px + q'x
        # The tilt pyramid's rows (docs/method.md §8.2), fixed for the controller: 4M or none.
        pyramid = template.pyramid_matrix()
        self._n_pyramid = pyramid.shape[0]
        self._hard_fixed = np.vstack([model.G, model.T_M, pyramid])
        # Soft stage: variables [s (N); dU]; s first so that DAQP's simple bounds give s >= 0.
        selector = np.kron(np.eye(N), np.ones((3, 1)))  # maps s_t to its three rows
        self._soft_fixed = np.vstack(
            [
                np.hstack([-selector, model.G]),
                np.hstack([-selector, -model.G]),
                np.hstack([np.zeros((3 * M, N)), model.T_M]),
                np.hstack([np.zeros((self._n_pyramid, N)), pyramid]),
            ]
        )
        soft_hessian = np.zeros((N + 3 * M, N + 3 * M))
        soft_hessian[:N, :N] = self.settings.quadratic_weight * np.eye(N)
        soft_hessian[N:, N:] = 2.0 * template.H
        self._soft = _Stage(daqp, soft_hessian)
        self._soft_linear = np.concatenate([np.full(N, self.settings.penalty), np.zeros(3 * M)])
        self._zero_slack = np.zeros(N)
        self._zero_slack.setflags(write=False)
        # Factor both stages for the template's rows now, not in the first step.
        upper, lower, normals, _ = self.rows_of(template)
        key = self._key(template)
        linear = self._minus_2Gt @ (template.reference - template.free_response)
        self._hard.set_up(key, linear, self._hard_matrix(normals), upper, lower)
        self._soft_linear[N:] = linear
        self._soft.set_up(
            key, self._soft_linear, self._soft_matrix(normals), *self._soft_bounds(upper, lower)
        )

    # --- constraint data ----------------------------------------------------------------

    def _obstacle_rows(self, normals: FloatArray) -> FloatArray:
        """``-O_g G`` with rows ordered (step, face), as in ``GuidanceQP.Xi``."""
        return -np.einsum("ok,tkj->toj", normals, self._G3).reshape(
            self._N * normals.shape[0], 3 * self._M
        )

    def _hard_matrix(self, normals: FloatArray) -> FloatArray:
        return np.vstack([self._hard_fixed, self._obstacle_rows(normals)])

    def _soft_matrix(self, normals: FloatArray) -> FloatArray:
        obstacle_slack = np.repeat(-np.eye(self._N), normals.shape[0], axis=0)
        obstacle = np.hstack([obstacle_slack, self._obstacle_rows(normals)])
        return np.vstack([self._soft_fixed, obstacle])

    def _soft_bounds(self, upper: FloatArray, lower: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The softened stage's vectors, derived from the hard stage's (rare path)."""
        N, M = self._N, self._M
        env = slice(0, 3 * N)
        thrust = slice(3 * N, 3 * N + 3 * M + self._n_pyramid)  # the box, then the pyramid
        obstacle = upper[thrust.stop :]
        soft_upper = np.concatenate(
            [np.full(N, np.inf), upper[env], -lower[env], upper[thrust], obstacle]
        )
        soft_lower = np.concatenate(
            [np.zeros(N), np.full(6 * N, -np.inf), lower[thrust], np.full(obstacle.size, -np.inf)]
        )
        return soft_upper, soft_lower

    def rows_of(self, qp: GuidanceQP) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
        """``qp`` in this solver's rows: (upper, lower, general face normals, crossing).

        ``crossing``: the merged bounds of some axis cross (a face beyond the environment
        box, or two opposite faces with no room between), so the hard QP is infeasible.
        """
        N, M = self._N, self._M
        codes = face_axis_codes(qp.face_normals)
        lo = np.array(qp.env_lower, dtype=float)
        up = np.array(qp.env_upper, dtype=float)
        for code, c in zip(codes.tolist(), qp.face_offsets.tolist(), strict=True):
            if code == GENERAL_FACE:
                continue
            axis = code // 2
            if code % 2 == 0:
                lo[axis] = max(lo[axis], c)
            else:
                up[axis] = min(up[axis], -c)
        general = codes == GENERAL_FACE
        normals = np.ascontiguousarray(qp.face_normals[general])
        f3 = qp.free_response.reshape(N, 3)
        upper = np.concatenate(
            [
                (up - f3).ravel(),
                np.tile(qp.accel_upper - qp.previous_input, M),
                qp.pyramid_bounds(),
                (f3 @ normals.T - qp.face_offsets[general]).ravel(),
            ]
        )
        lower = np.concatenate(
            [
                (lo - f3).ravel(),
                np.tile(qp.accel_lower - qp.previous_input, M),
                np.full(qp.n_pyramid_rows + N * normals.shape[0], -np.inf),
            ]
        )
        return upper, lower, normals, bool(np.any(lo > up))

    # --- solving --------------------------------------------------------------------------

    @staticmethod
    def _key(qp: GuidanceQP) -> tuple[tuple[float, ...], ...]:
        """Name of the general faces of ``qp``: their ids, or their data if it has none."""
        general = face_axis_codes(qp.face_normals) == GENERAL_FACE
        if len(qp.face_ids) == qp.face_offsets.shape[0]:
            return tuple(ids for ids, g in zip(qp.face_ids, general.tolist(), strict=True) if g)
        data = np.column_stack([qp.face_normals[general], qp.face_offsets[general]])
        return tuple(map(tuple, data.tolist()))

    def solve(self, qp: GuidanceQP) -> QPSolution:
        """Solve ``qp``: the hard QP, and the softened one if that is infeasible or fails."""
        started = time.perf_counter()
        upper, lower, normals, crossing = self.rows_of(qp)
        linear = self._minus_2Gt @ (qp.reference - qp.free_response)
        return self.solve_rows(linear, upper, lower, self._key(qp), normals, crossing, started)

    def solve_rows(
        self,
        linear: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        key: object,
        general_normals: FloatArray,
        crossing: bool = False,
        started: float | None = None,
    ) -> QPSolution:
        """Solve the QP given in this solver's rows (see the class docstring and ``rows_of``).

        Args:
            linear: ``-2 b_k`` (3M,).
            upper, lower: bounds of the rows, (3N + 3M + 4M' + N n_g,) (``4M' = 4M`` rows
                of the tilt pyramid, or none); those and the general faces' rows have lower
                bound -inf. DAQP keeps references to them until the next call.
            key: hashable name of the general faces (which rows follow the fixed ones).
            general_normals: their unit normals (n_g, 3), read only for a new ``key``.
            crossing: the hard QP is known to be infeasible (crossed bounds, which DAQP does
                not detect on a two-sided row): go to the softened stage at once.
            started: ``time.perf_counter()`` at which ``solve_time_s`` starts (default now).
        """
        if started is None:
            started = time.perf_counter()
        N = self._N
        if crossing:
            exitflag, iterations = -1, 0
        else:
            x, exitflag, iterations = self._hard.solve(
                key, linear, lambda: self._hard_matrix(general_normals), upper, lower
            )
            if exitflag == 1 and all_finite(x):
                # Positional: this runs every step, and keywords cost ~0.3 us here.
                return QPSolution(
                    x,  # dU
                    self._zero_slack,  # slack
                    SolveStatus.OPTIMAL,
                    1,  # exitflag
                    _OPTIMAL,  # message
                    iterations,
                    time.perf_counter() - started,  # solve_time_s
                )
        hard_message = _DAQP_EXIT_MESSAGES.get(exitflag, f"exit flag {exitflag}")
        self._soft_linear[N:] = linear
        soft_upper, soft_lower = self._soft_bounds(upper, lower)
        xs, soft_flag, soft_iterations = self._soft.solve(
            key,
            self._soft_linear,
            lambda: self._soft_matrix(general_normals),
            soft_upper,
            soft_lower,
        )
        elapsed = time.perf_counter() - started
        iterations += soft_iterations
        if soft_flag != 1 or not all_finite(xs):
            return _failed(
                hard_message, soft_flag, 3 * self._M, self._zero_slack, iterations, elapsed
            )
        slack = np.maximum(xs[:N], 0.0)
        softened = bool(slack.max() > SLACK_TOLERANCE)
        return QPSolution(
            dU=xs[N:],
            slack=slack,
            status=SolveStatus.SOFTENED if softened else SolveStatus.OPTIMAL,
            exitflag=soft_flag,
            message=f"hard QP: {hard_message}; softened QP: optimal",
            iterations=iterations,
            solve_time_s=elapsed,
        )


class _RowWorkspaces:
    """Warm-started DAQP workspaces (identity Hessian) whose matrix is fixed rows followed by
    ``n`` avoidance rows, one workspace per key, the most recently used kept.

    Each workspace owns its matrix. A key names the row count and kind; ``rows_id`` names the
    avoidance rows' content: when it differs from the one a workspace last saw, the rows are
    copied into its matrix and DAQP re-derives its data (cheap with an identity Hessian);
    otherwise only the vectors change and the active set carries over.
    """

    def __init__(
        self,
        daqp: Any,
        n_variables: int,
        fixed: FloatArray,
        tail: Callable[[int], FloatArray],
        row_columns: slice,
        capacity: int = 8,
    ) -> None:
        self._daqp = daqp
        self._identity = np.eye(n_variables)
        self._fixed = fixed
        self._tail = tail
        self._columns = row_columns
        self.capacity = capacity
        self.spaces: OrderedDict[object, list[Any]] = OrderedDict()  # key -> [model, A, id]

    def solve(
        self,
        key: object,
        rows: FloatArray,
        rows_id: object,
        linear: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
    ) -> tuple[FloatArray, int, int]:
        n_fixed = self._fixed.shape[0]
        space = self.spaces.get(key)
        if space is None:
            A = np.vstack([self._fixed, self._tail(rows.shape[0])])
            A[n_fixed:, self._columns] = rows
            model = self._daqp.Model()
            model.setup(self._identity, linear, A, upper, lower)
            model.settings = {"primal_tol": PRIMAL_TOLERANCE}
            space = [model, A, rows_id]
            self.spaces[key] = space
            if len(self.spaces) > self.capacity:
                self.spaces.popitem(last=False)
        else:
            self.spaces.move_to_end(key)
            model, A, seen = space
            if rows.shape[0] and seen != rows_id:
                A[n_fixed:, self._columns] = rows
                space[2] = rows_id
                model.update(A=A, f=linear, bupper=upper, blower=lower)
            else:
                model.update(f=linear, bupper=upper, blower=lower)
        x, _, exitflag, info = model.solve()
        exitflag = int(exitflag)
        if exitflag != 1:  # start the next solve cold (as in _Stage.solve)
            model.update(sense=np.zeros(upper.shape[0], dtype=np.intc))
        return x, exitflag, int(info["iterations"])


class PrioritySoftenedSolver:
    """Two-stage warm-started DAQP solver of the ``separating`` and ``corridor`` modes'
    QP, with per-kind slacks in the softened stage (module docstring, points 1 and 2).

    Rows (in ``w = L' dU``): ``[G L^-T (3N, two-sided: r_min - f <= . <= r_max - f);
    T_M L^-T (3M, two-sided); P T_M L^-T (4M under the tilt pyramid, else none; upper bounds
    only, docs/method.md §8.2); R (n, upper bounds only)]`` with ``R`` the avoidance rows,
    ``-n' G_t L^-T`` for a half-space ``n . y_t >= c`` (bound ``n . f_t - c``): the rows of
    :attr:`GuidanceQP.Xi` with the two environment blocks merged into two-sided rows.

    Softened stage: variables ``[sigma_g (N); sigma_o (N); sigma_w (N); w]`` with ``sigma =
    sqrt(w_q) s`` (so the Hessian stays the identity), ``s >= 0`` the per-stage slacks of the
    ground, obstacle and wall rows, cost ``sum_kind mu_kind sum_t s_t + (w_q/2) ||s||^2``.

    Args:
        template: a QP of the controller (fixes ``H``, ``G``, ``T_M`` and the sizes).
        settings: the slack penalties.
    """

    def __init__(self, template: GuidanceQP, settings: SofteningSettings | None = None) -> None:
        import daqp
        from scipy.linalg import solve_triangular

        self.settings = settings or SofteningSettings()
        model = template.model
        N, M = model.horizon, model.control_horizon
        self._N, self._M = N, M
        n = 3 * M
        L = np.linalg.cholesky(2.0 * np.asarray(template.H))
        Linv = solve_triangular(L, np.eye(n), lower=True)
        self.Linv = np.ascontiguousarray(Linv)
        """``L^-1`` (3M, 3M): the linear term in ``w`` is ``L^-1 q``."""
        self.LinvT = np.ascontiguousarray(Linv.T)
        """``L^-T`` (3M, 3M): ``dU = L^-T w``."""
        self.GL = np.ascontiguousarray(model.G @ self.LinvT)
        """``G L^-T`` (3N, 3M): stage ``t``'s position rows are ``GL[3t:3t+3]``."""
        self._GL3 = self.GL.reshape(N, 3, n)
        TL = model.T_M @ self.LinvT
        PL = template.pyramid_matrix() @ self.LinvT  # the tilt pyramid's rows, or none
        self._n_pyramid = PL.shape[0]
        self._n_fixed = 3 * N + 3 * M + self._n_pyramid
        self._hard = _RowWorkspaces(
            daqp, n, np.vstack([self.GL, TL, PL]), lambda r: np.zeros((r, n)), slice(0, n)
        )
        # Softened stage: [sigma_g | sigma_o | sigma_w | w].
        q = self.settings.quadratic_weight
        scale = 1.0 / np.sqrt(q)
        self._slack_scale = scale
        stages = np.arange(N)
        ns = 3 * N
        walls_upper = np.zeros((3 * N, ns))
        walls_upper[np.arange(3 * N), 2 * N + np.repeat(stages, 3)] = -scale
        xy = np.sort(np.concatenate([3 * stages, 3 * stages + 1]))
        walls_lower = np.zeros((2 * N, ns))
        walls_lower[np.arange(2 * N), 2 * N + xy // 3] = -scale
        ground = np.zeros((N, ns))
        ground[stages, stages] = -scale
        self._xy, self._z = xy, 3 * stages + 2
        soft_fixed = np.vstack(
            [
                np.hstack([walls_upper, self.GL]),
                np.hstack([walls_lower, -self.GL[xy]]),
                np.hstack([ground, -self.GL[self._z]]),
                np.hstack([np.zeros((3 * M, ns)), TL]),
                np.hstack([np.zeros((self._n_pyramid, ns)), PL]),
            ]
        )

        def soft_tail(r: int) -> FloatArray:
            tail = np.zeros((r, ns + n))
            if r:
                per_stage = r // N
                tail[np.arange(r), N + np.arange(r) // per_stage] = -scale
            return tail

        self._soft = _RowWorkspaces(daqp, ns + n, soft_fixed, soft_tail, slice(ns, ns + n))
        s = self.settings
        self._soft_linear = np.concatenate(
            [
                np.full(N, s.ground * scale),
                np.full(N, s.penalty * scale),
                np.full(N, s.walls * scale),
                np.zeros(n),
            ]
        )
        self._zero_slack = np.zeros(N)
        self._zero_slack.setflags(write=False)
        self._no_rows = np.zeros((0, n))
        self._ids = itertools.count()
        # Factor both stages for the template's rows (no avoidance rows) now.
        linear, upper, lower, rows = self.rows_of(template)
        self._hard.solve(0, rows, None, linear, upper, lower)
        self._soft_linear[ns:] = linear
        self._soft.solve(0, rows, None, self._soft_linear, *self._soft_bounds(upper, lower))

    # --- constraint data ----------------------------------------------------------------

    def stage_rows(self, normals: FloatArray) -> FloatArray:
        """The avoidance rows ``-n' G_t L^-T`` (N r, 3M) of stage half-spaces (N, r, 3),
        stage-major."""
        return -np.einsum("trk,tkj->trj", normals, self._GL3).reshape(-1, 3 * self._M)

    def rows_of(self, qp: GuidanceQP) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``qp`` (stage rows only; no face rows) in this solver's form: (linear term in
        ``w``, upper, lower, avoidance rows)."""
        N, M = self._N, self._M
        if qp.face_offsets.shape[0]:
            raise ValueError("PrioritySoftenedSolver takes stage rows, not face rows")
        linear = self.Linv @ (-2.0 * qp.b)
        f3 = qp.free_response.reshape(N, 3)
        upper = [
            (qp.env_upper - f3).ravel(),
            np.tile(qp.accel_upper - qp.previous_input, M),
            qp.pyramid_bounds(),
        ]
        lower = [
            (qp.env_lower - f3).ravel(),
            np.tile(qp.accel_lower - qp.previous_input, M),
            np.full(qp.n_pyramid_rows, -np.inf),
        ]
        rows = self._no_rows
        if qp.stage_normals is not None and qp.stage_offsets is not None and qp.n_stage_rows:
            normals, offsets = qp.stage_normals, qp.stage_offsets
            upper.append((np.einsum("trk,tk->tr", normals, f3) - offsets).ravel())
            lower.append(np.full(offsets.size, -np.inf))
            rows = self.stage_rows(normals)
        return linear, np.concatenate(upper), np.concatenate(lower), rows

    def _soft_bounds(self, upper: FloatArray, lower: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The softened stage's bounds from the hard stage's (rare path)."""
        N = self._N
        env = slice(0, 3 * N)
        thrust = slice(3 * N, self._n_fixed)  # the box, then the tilt pyramid's rows
        avoid = upper[self._n_fixed :]
        soft_upper = np.concatenate(
            [
                np.full(3 * N, np.inf),
                upper[env],
                -lower[env][self._xy],
                -lower[env][self._z],
                upper[thrust],
                avoid,
            ]
        )
        soft_lower = np.concatenate(
            [np.zeros(3 * N), np.full(6 * N, -np.inf), lower[thrust], np.full(avoid.size, -np.inf)]
        )
        return soft_upper, soft_lower

    # --- solving --------------------------------------------------------------------------

    def solve(self, qp: GuidanceQP) -> QPSolution:
        """Solve ``qp`` (fresh rows every call): hard, then softened with priorities."""
        started = time.perf_counter()
        linear, upper, lower, rows = self.rows_of(qp)
        key = ("qp", rows.shape[0])
        return self.solve_rows(linear, upper, lower, key, rows, next(self._ids), started)

    def solve_rows(
        self,
        linear: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        key: object,
        rows: FloatArray,
        rows_id: object,
        started: float | None = None,
    ) -> QPSolution:
        """Solve the QP given in this solver's form (class docstring, :meth:`rows_of`).

        Args:
            linear: the linear term in ``w``, ``L^-1 (-2 b)`` (3M,).
            upper, lower: bounds (3N + 3M + 4M' + n,) (``4M'``: the tilt pyramid's rows, or
                none); DAQP keeps references until the next call.
            key: names the row count and kind (one workspace per key).
            rows: the avoidance rows in ``w`` (n, 3M).
            rows_id: names the rows' content (equal ids: the same rows; a new id makes a
                workspace take the rows).
            started: ``time.perf_counter()`` at which ``solve_time_s`` starts (default now).
        """
        if started is None:
            started = time.perf_counter()
        N = self._N
        x, exitflag, iterations = self._hard.solve(key, rows, rows_id, linear, upper, lower)
        if exitflag == 1 and all_finite(x):
            return QPSolution(
                self.LinvT @ x,  # dU
                self._zero_slack,  # slack
                SolveStatus.OPTIMAL,
                1,  # exitflag
                _OPTIMAL,  # message
                iterations,
                time.perf_counter() - started,  # solve_time_s
            )
        hard_message = _DAQP_EXIT_MESSAGES.get(exitflag, f"exit flag {exitflag}")
        self._soft_linear[3 * N :] = linear
        soft_upper, soft_lower = self._soft_bounds(upper, lower)
        xs, soft_flag, soft_iterations = self._soft.solve(
            key, rows, rows_id, self._soft_linear, soft_upper, soft_lower
        )
        elapsed = time.perf_counter() - started
        iterations += soft_iterations
        if soft_flag != 1 or not all_finite(xs):
            return _failed(
                hard_message, soft_flag, 3 * self._M, self._zero_slack, iterations, elapsed
            )
        slacks = np.maximum(xs[: 3 * N] * self._slack_scale, 0.0).reshape(3, N)
        slack = slacks.max(axis=0)
        softened = bool(slack.max() > SLACK_TOLERANCE)
        return QPSolution(
            dU=self.LinvT @ xs[3 * N :],
            slack=slack,
            status=SolveStatus.SOFTENED if softened else SolveStatus.OPTIMAL,
            exitflag=soft_flag,
            message=f"hard QP: {hard_message}; softened QP: optimal",
            iterations=iterations,
            solve_time_s=elapsed,
            slack_obstacles_m=float(slacks[1].max()),
            slack_ground_m=float(slacks[0].max()),
            slack_walls_m=float(slacks[2].max()),
        )
