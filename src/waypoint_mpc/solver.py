"""Solving the guidance QP fast and never failing silently: DAQP, warm-started, softened
only when the hard problem is infeasible.

Each step first solves the hard QP of METHOD §3 (``qp``). Infeasibility is normal in this
method (a vehicle too fast to stop before a face, or one that has already entered an
obstacle); when DAQP reports it (or fails otherwise), the step is solved again with the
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
active set in a ``daqp.Model``: each step only updates the vectors (and the obstacle rows
when the chosen faces change), which warm-starts the active set from the previous step.
The hard stage is the common path and the smaller problem (no slack variables, two-sided
rows), so it sets the step time.
"""

from __future__ import annotations

import enum
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.qp import GuidanceQP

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
        slack: slack per predicted step [m] (N,).
        status: see :class:`SolveStatus`.
        exitflag: DAQP's exit flag (1 is optimal).
        message: DAQP's exit flag in words.
        iterations: active-set iterations.
        solve_time_s: wall time of the solver call [s].
    """

    dU: FloatArray
    slack: FloatArray
    status: SolveStatus
    exitflag: int
    message: str
    iterations: int
    solve_time_s: float

    @property
    def max_slack(self) -> float:
        return float(self.slack.max()) if self.slack.size else 0.0


@dataclass(frozen=True, slots=True)
class SofteningSettings:
    """Penalty of the softened position rows.

    Attributes:
        penalty: ``mu``, linear cost per metre of slack per step; must dominate the
            multipliers of the position rows for the penalty to be exact. The cost is in
            m^2 (position error squared over the horizon), so multipliers are a few hundred
            in the reference scenarios; 1e5 leaves a wide margin while keeping DAQP well
            conditioned.
        quadratic_weight: ``w`` > 0, keeps the Hessian positive definite.
    """

    penalty: float = 1e5
    quadratic_weight: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.penalty) and self.penalty > 0.0):
            raise ConfigError(
                "controller.slack_penalty", self.penalty, "must be a finite number > 0"
            )
        if not (np.isfinite(self.quadratic_weight) and self.quadratic_weight > 0.0):
            raise ConfigError(
                "controller.slack_quadratic_weight",
                self.quadratic_weight,
                "must be a finite number > 0",
            )


class _Stage:
    """Warm-started DAQP workspaces of one stage, one per set of chosen faces.

    A workspace holds the factorisation for its constraint rows and its last active set.
    DAQP cannot change a workspace's rows cheaply (a new set-up costs ~10 solves), and a
    mission keeps returning to the same few face sets (none, the top of this building, ...),
    so the most recently used ones are kept: coming back to a set is a warm update.
    """

    def __init__(self, daqp: Any, hessian: FloatArray, capacity: int = 8) -> None:
        self._daqp = daqp
        self.hessian = hessian
        self.capacity = capacity
        self._workspaces: OrderedDict[object, Any] = OrderedDict()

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
            model = self._daqp.Model()
            model.setup(self.hessian, linear, matrix(), upper, lower)
            model.settings = {"primal_tol": PRIMAL_TOLERANCE}
            self._workspaces[key] = model
            if len(self._workspaces) > self.capacity:
                self._workspaces.popitem(last=False)
        else:
            self._workspaces.move_to_end(key)
            model.update(f=linear, bupper=upper, blower=lower)
        x, _, exitflag, info = model.solve()
        exitflag = int(exitflag)
        if exitflag != 1:
            del self._workspaces[key]  # forget its working set: start afresh next time
        return np.asarray(x, dtype=float), exitflag, int(info["iterations"])


class SoftenedQPSolver:
    """Two-stage warm-started DAQP solver of the guidance QP for one prediction model.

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
        self._G = model.G
        self._T_M = model.T_M
        self._G3 = model.G.reshape(N, 3, 3 * M)
        self._minus_2Gt = np.ascontiguousarray(-2.0 * model.G.T)
        # Hard stage: variables dU; rows [G (two-sided env); obstacles; T_M (two-sided)].
        self._hard = _Stage(daqp, 2.0 * template.H)  # J = dU'H dU - 2b'dU -> 0.5 x'Px + q'x
        self._hard_fixed = (model.G, model.T_M)
        # Soft stage: variables [s (N); dU]; s first so that DAQP's simple bounds give s >= 0.
        selector = np.kron(np.eye(N), np.ones((3, 1)))  # maps s_t to its three rows
        self._soft_top = np.vstack(
            [np.hstack([-selector, model.G]), np.hstack([-selector, -model.G])]
        )
        self._soft_bottom = np.hstack([np.zeros((3 * M, N)), model.T_M])
        soft_hessian = np.zeros((N + 3 * M, N + 3 * M))
        soft_hessian[:N, :N] = self.settings.quadratic_weight * np.eye(N)
        soft_hessian[N:, N:] = 2.0 * template.H
        self._soft = _Stage(daqp, soft_hessian)
        self._soft_linear = np.concatenate([np.full(N, self.settings.penalty), np.zeros(3 * M)])
        self._linear = np.zeros(3 * M)
        self._allocate(0)

    # --- constraint data ----------------------------------------------------------------

    def _obstacle_rows(self, qp: GuidanceQP) -> FloatArray:
        """``-O G`` with rows ordered (step, face), as in ``GuidanceQP.Xi``."""
        n_o = qp.face_offsets.shape[0]
        return -np.einsum("ok,tkj->toj", qp.face_normals, self._G3).reshape(
            self._N * n_o, 3 * self._M
        )

    def _hard_matrix(self, qp: GuidanceQP) -> FloatArray:
        return np.vstack([self._G, self._obstacle_rows(qp), self._T_M])

    def _soft_matrix(self, qp: GuidanceQP) -> FloatArray:
        n_o = qp.face_offsets.shape[0]
        obstacle_slack = np.repeat(-np.eye(self._N), n_o, axis=0)
        obstacle = np.hstack([obstacle_slack, self._obstacle_rows(qp)])
        return np.vstack([self._soft_top, obstacle, self._soft_bottom])

    def _allocate(self, n_obstacle_rows: int) -> None:
        """Bound vectors of the hard stage for the current row count (fixed parts once)."""
        N, M = self._N, self._M
        self._upper = np.empty(3 * N + n_obstacle_rows + 3 * M)
        self._lower = np.empty_like(self._upper)
        self._lower[3 * N : 3 * N + n_obstacle_rows] = -np.inf
        # Views by block: (N, 3) environment, (N, n_o) obstacles, (M, 3) thrust.
        self._env_up = self._upper[: 3 * N].reshape(N, 3)
        self._env_lo = self._lower[: 3 * N].reshape(N, 3)
        self._obs = self._upper[3 * N : 3 * N + n_obstacle_rows].reshape(N, -1)
        self._thrust_up = self._upper[3 * N + n_obstacle_rows :].reshape(M, 3)
        self._thrust_lo = self._lower[3 * N + n_obstacle_rows :].reshape(M, 3)
        self._n_obstacle_rows = n_obstacle_rows

    def _fill(self, qp: GuidanceQP) -> None:
        f3 = qp.free_response.reshape(self._N, 3)
        np.subtract(qp.env_upper, f3, out=self._env_up)
        np.subtract(qp.env_lower, f3, out=self._env_lo)
        if self._n_obstacle_rows:
            np.subtract(f3 @ qp.face_normals.T, qp.face_offsets, out=self._obs)
        np.subtract(qp.accel_upper, qp.previous_input, out=self._thrust_up)
        np.subtract(qp.accel_lower, qp.previous_input, out=self._thrust_lo)

    def _soft_bounds(self) -> tuple[FloatArray, FloatArray]:
        """The softened stage's vectors, derived from the hard stage's (rare path)."""
        N = self._N
        env_up = self._upper[: 3 * N]
        env_lo = self._lower[: 3 * N]
        n_obs = self._n_obstacle_rows
        obstacle = self._upper[3 * N : 3 * N + n_obs]
        thrust = slice(3 * N + n_obs, None)
        n_soft = 6 * N + n_obs
        upper = np.concatenate([np.full(N, np.inf), env_up, -env_lo, obstacle, self._upper[thrust]])
        lower = np.concatenate([np.zeros(N), np.full(n_soft, -np.inf), self._lower[thrust]])
        return upper, lower

    # --- solving --------------------------------------------------------------------------

    def solve(self, qp: GuidanceQP) -> QPSolution:
        """Solve ``qp``: the hard QP, and the softened one if that is infeasible or fails."""
        N = self._N
        key: tuple[tuple[float, ...], ...] = qp.face_ids
        if len(key) != qp.face_offsets.shape[0]:  # hand-made QP without ids: key on the data
            key = tuple(map(tuple, np.column_stack([qp.face_normals, qp.face_offsets]).tolist()))
        started = time.perf_counter()
        n_obstacle_rows = qp.face_offsets.shape[0] * N
        if n_obstacle_rows != self._n_obstacle_rows:
            self._allocate(n_obstacle_rows)
        self._fill(qp)
        np.matmul(self._minus_2Gt, qp.reference - qp.free_response, out=self._linear)
        x, exitflag, iterations = self._hard.solve(
            key, self._linear, lambda: self._hard_matrix(qp), self._upper, self._lower
        )
        if exitflag == 1 and math.isfinite(float(x.sum())):  # NaN and inf propagate to the sum
            return QPSolution(
                dU=x,
                slack=np.zeros(N),
                status=SolveStatus.OPTIMAL,
                exitflag=exitflag,
                message=_DAQP_EXIT_MESSAGES[1],
                iterations=iterations,
                solve_time_s=time.perf_counter() - started,
            )
        hard_message = _DAQP_EXIT_MESSAGES.get(exitflag, f"exit flag {exitflag}")
        self._soft_linear[N:] = self._linear
        upper, lower = self._soft_bounds()
        xs, soft_flag, soft_iterations = self._soft.solve(
            key, self._soft_linear, lambda: self._soft_matrix(qp), upper, lower
        )
        elapsed = time.perf_counter() - started
        iterations += soft_iterations
        if soft_flag != 1 or not np.all(np.isfinite(xs)):
            soft_message = _DAQP_EXIT_MESSAGES.get(soft_flag, f"exit flag {soft_flag}")
            if soft_flag == 1:
                soft_message = "non-finite solution"
            return QPSolution(
                dU=np.zeros(3 * self._M),
                slack=np.zeros(N),
                status=SolveStatus.FAILED,
                exitflag=soft_flag,
                message=f"hard QP: {hard_message}; softened QP: {soft_message}",
                iterations=iterations,
                solve_time_s=elapsed,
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
