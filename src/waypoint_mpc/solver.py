"""Solving the guidance QP fast and never failing silently: softened DAQP with warm start.

Infeasibility is normal in this method (a vehicle too fast to stop before a face, or one
that has already entered an obstacle). The position rows (environment box and obstacle
faces) are therefore softened with one slack ``s_t >= 0`` [m] per predicted step ``t``,
shared by all position rows of that step, under an exact penalty:

    min  dU' H dU - 2 b' dU  +  mu * sum_t s_t  +  (w/2) * sum_t s_t^2
    s.t. G_t dU - s_t <= r_max - f_t,   -G_t dU - s_t <= f_t - r_min,
         -n . (f_t + G_t dU) - s_t <= -c              (each chosen face (n, c)),
         u_min - u_{k-1} <= T_M dU <= u_max - u_{k-1}  (hard),   s >= 0.

The linear term makes the penalty exact: when the hard QP is feasible and ``mu`` exceeds
the multipliers of the softened rows, the optimum has ``s = 0`` and equals the hard
optimum, so softening only ever acts when the hard problem is really infeasible. When it
is, the slacks are minimised in L1 over the horizon: the vehicle brakes or leaves as hard as
the (always hard) thrust box allows. ``w`` is a small quadratic weight that keeps the
Hessian positive definite for DAQP. The hard thrust rows keep ``dU = 0, s`` large feasible,
so this QP always has a solution.

DAQP (dual active set, MIT) keeps its factorisation of the constant Hessian and the last
active set in a ``daqp.Model``: each step only updates the vectors (and the obstacle rows
when the chosen faces change), which warm-starts the active set from the previous step.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass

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


class SoftenedQPSolver:
    """Warm-started DAQP solver of the softened guidance QP for one prediction model.

    Args:
        template: a QP of the controller (fixes ``H``, ``G``, ``T_M`` and the sizes).
        settings: the slack penalty.
    """

    def __init__(self, template: GuidanceQP, settings: SofteningSettings | None = None) -> None:
        import daqp

        self._daqp = daqp
        self.settings = settings or SofteningSettings()
        model = template.model
        N, M = model.horizon, model.control_horizon
        self._N, self._M = N, M
        self._G3 = model.G.reshape(N, 3, 3 * M)
        selector = np.kron(np.eye(N), np.ones((3, 1)))  # maps s_t to its three rows
        zeros = np.zeros((3 * M, N))
        self._fixed_top = np.vstack(
            [np.hstack([-selector, model.G]), np.hstack([-selector, -model.G])]
        )
        self._fixed_bottom = np.hstack([zeros, model.T_M])
        self._slack_columns = -np.eye(N)
        n_var = N + 3 * M
        hessian = np.zeros((n_var, n_var))
        hessian[:N, :N] = self.settings.quadratic_weight * np.eye(N)
        hessian[N:, N:] = 2.0 * template.H  # J = dU'H dU - 2b'dU  ->  DAQP's 0.5 x'Px + q'x
        self._hessian = hessian
        self._linear = np.concatenate([np.full(N, self.settings.penalty), np.zeros(3 * M)])
        self._daqp_model = daqp.Model()
        self._face_key: tuple[tuple[float, ...], ...] | None = None
        self._minus_2Gt = np.ascontiguousarray(-2.0 * model.G.T)
        self._allocate_bounds(0)

    def _constraint_matrix(self, qp: GuidanceQP) -> FloatArray:
        """Rows ``[slack | dU]`` for env upper, env lower, obstacles (t, o), thrust."""
        N, M = self._N, self._M
        n_o = qp.face_offsets.shape[0]
        if n_o == 0:
            return np.vstack([self._fixed_top, self._fixed_bottom])
        obstacle_dU = -np.einsum("ok,tkj->toj", qp.face_normals, self._G3).reshape(N * n_o, 3 * M)
        obstacle_slack = np.repeat(self._slack_columns, n_o, axis=0)
        return np.vstack(
            [self._fixed_top, np.hstack([obstacle_slack, obstacle_dU]), self._fixed_bottom]
        )

    def _allocate_bounds(self, n_obstacle_rows: int) -> None:
        """Bound vectors for the current row count; the fixed parts are written once."""
        N, M = self._N, self._M
        n_soft = 6 * N + n_obstacle_rows
        self._upper = np.empty(N + n_soft + 3 * M)
        self._lower = np.empty_like(self._upper)
        self._upper[:N] = np.inf
        self._lower[:N] = 0.0
        self._lower[N : N + n_soft] = -np.inf
        # Views by block: (N, 3) for the environment rows, (N, n_o) obstacles, (M, 3) thrust.
        self._env_up = self._upper[N : 4 * N].reshape(N, 3)
        self._env_lo = self._upper[4 * N : 7 * N].reshape(N, 3)
        self._obs = self._upper[7 * N : 7 * N + n_obstacle_rows].reshape(N, -1)
        self._thrust_up = self._upper[N + n_soft :].reshape(M, 3)
        self._thrust_lo = self._lower[N + n_soft :].reshape(M, 3)

    def _fill_bounds(self, qp: GuidanceQP) -> None:
        f3 = qp.free_response.reshape(self._N, 3)
        np.subtract(qp.env_upper, f3, out=self._env_up)
        np.subtract(f3, qp.env_lower, out=self._env_lo)
        if qp.face_offsets.shape[0]:
            np.subtract(f3 @ qp.face_normals.T, qp.face_offsets, out=self._obs)
        self._thrust_up[:] = qp.accel_upper - qp.previous_input
        self._thrust_lo[:] = qp.accel_lower - qp.previous_input

    def solve(self, qp: GuidanceQP) -> QPSolution:
        """Solve ``qp`` softened; warm-started from the previous call."""
        N = self._N
        key: tuple[tuple[float, ...], ...] = qp.face_ids
        if len(key) != qp.face_offsets.shape[0]:  # hand-made QP without ids: key on the data
            key = tuple(map(tuple, np.column_stack([qp.face_normals, qp.face_offsets]).tolist()))
        started = time.perf_counter()
        new_rows = key != self._face_key
        if new_rows:
            self._allocate_bounds(qp.face_offsets.shape[0] * N)
        self._fill_bounds(qp)
        np.matmul(self._minus_2Gt, qp.reference - qp.free_response, out=self._linear[N:])
        if new_rows:
            self._daqp_model = self._daqp.Model()
            self._daqp_model.setup(
                self._hessian, self._linear, self._constraint_matrix(qp), self._upper, self._lower
            )
            self._daqp_model.settings = {"primal_tol": PRIMAL_TOLERANCE}
            self._face_key = key
        else:
            self._daqp_model.update(f=self._linear, bupper=self._upper, blower=self._lower)
        x, _, exitflag, info = self._daqp_model.solve()
        elapsed = time.perf_counter() - started
        x = np.asarray(x, dtype=float)
        exitflag = int(exitflag)
        message = _DAQP_EXIT_MESSAGES.get(exitflag, f"exit flag {exitflag}")
        iterations = int(info["iterations"])
        if exitflag != 1 or not np.all(np.isfinite(x)):
            # Forget the working set: the next step starts the active set afresh.
            self._face_key = None
            if exitflag == 1:
                message = "non-finite solution"
            return QPSolution(
                dU=np.zeros(3 * self._M),
                slack=np.zeros(N),
                status=SolveStatus.FAILED,
                exitflag=exitflag,
                message=message,
                iterations=iterations,
                solve_time_s=elapsed,
            )
        slack = np.maximum(x[:N], 0.0)
        softened = bool(slack.max() > SLACK_TOLERANCE)
        return QPSolution(
            dU=x[N:],
            slack=slack,
            status=SolveStatus.SOFTENED if softened else SolveStatus.OPTIMAL,
            exitflag=exitflag,
            message=message,
            iterations=iterations,
            solve_time_s=elapsed,
        )
