"""The controller's side of the compiled step (``compiled_step``): its DAQP workspaces,
built from the readable solver's rows, the set-ups a step hands back, and the answer as a
:class:`~waypoint_mpc.guidance.solver.QPSolution` (docs/method.md §10.8, "One compiled call
per step").

Every workspace is set up with the data the readable solver would give it, in the same
order (the template's at construction, a key's at its first step), so the warm starts and
the answers are the readable path's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance import compiled_step as cs
from waypoint_mpc.guidance.daqp_calls import NO_ROWS_ID, DaqpStage
from waypoint_mpc.guidance.qp import GuidanceQP
from waypoint_mpc.guidance.solver import (
    _DAQP_EXIT_MESSAGES,
    PrioritySoftenedSolver,
    QPSolution,
    SoftenedQPSolver,
    SolveStatus,
)

FloatArray = NDArray[np.float64]

_STATUS = (SolveStatus.OPTIMAL, SolveStatus.SOFTENED, SolveStatus.FAILED)


def _message(flag: int) -> str:
    return _DAQP_EXIT_MESSAGES.get(flag, f"exit flag {flag}")


def failure_message(hard_flag: int, soft_flag: int) -> str:
    """A failed step's ``QPSolution.message`` from the two stages' DAQP flags (a softened
    flag of 1: its answer was not finite)."""
    soft_message = _message(soft_flag) if soft_flag != 1 else "non-finite solution"
    return f"hard QP: {_message(hard_flag)}; softened QP: {soft_message}"


class CompiledSolve:
    """The compiled solve of one controller (face, or separating / corridor).

    Args:
        solver: the controller's readable solver (its rows and Hessians).
        template: the QP the readable solver was built from.
        max_general: face mode: the most general faces a step can have.
        max_rows: separating / corridor: the most avoidance rows a step can have.
        corridor_rows: corridor mode: each leg's rows in ``w``.
    """

    def __init__(
        self,
        solver: SoftenedQPSolver | PrioritySoftenedSolver,
        template: GuidanceQP,
        max_general: int = 0,
        max_rows: int = 0,
        corridor_rows: tuple[FloatArray, ...] = (),
    ) -> None:
        self.solver = solver
        model = template.model
        N, M = model.horizon, model.control_horizon
        n = 3 * M
        self.N, self.M = N, M
        self.face = isinstance(solver, SoftenedQPSolver)
        self.max_general = max_general
        """The most general faces a face-mode step may have here."""
        key_length = max(2 * max_general, 1)
        if isinstance(solver, SoftenedQPSolver):
            fixed = solver._hard_fixed.shape[0]
            hard_rows = fixed + N * max_general
            self.hard = DaqpStage(solver._hard.hessian, hard_rows, hard_rows, key_length)
            soft_bounds = N + 6 * N + (fixed - 3 * N) + N * max_general
            self.soft = DaqpStage(solver._soft.hessian, soft_bounds, soft_bounds - N, key_length)
            soft_linear = solver._soft_linear.copy()
            LinvT = np.zeros((0, 0))
        else:
            fixed = solver._n_fixed
            hard_rows = fixed + max_rows
            self.hard = DaqpStage(solver._hard._identity, hard_rows, hard_rows, 1, fixed, (0, n))
            ns = 3 * N
            soft_fixed = solver._soft._fixed.shape[0]
            self.soft = DaqpStage(
                solver._soft._identity,
                ns + soft_fixed + max_rows,
                soft_fixed + max_rows,
                1,
                soft_fixed,
                (ns, ns + n),
            )
            soft_linear = solver._soft_linear.copy()
            LinvT = np.ascontiguousarray(solver.LinvT)
        self.fixed = fixed
        stacked = np.vstack([np.zeros((0, n)), *corridor_rows])
        starts = np.cumsum([0] + [r.shape[0] for r in corridor_rows]).astype(np.int64)
        self.dU = np.zeros(n)
        self.slack = np.zeros(N)
        self.outputs = np.zeros(cs.N_OUTPUTS)
        self.counts = np.zeros(cs.N_COUNTS, dtype=np.int64)
        self.key = np.zeros(key_length, dtype=np.int64)
        self.soft_linear = soft_linear
        self.soft_upper = np.zeros(self.soft.upper.shape[1])
        self.soft_lower = np.zeros(self.soft.upper.shape[1])
        self.constants = np.array([N, M, fixed, 1 if corridor_rows else 0, 0], dtype=np.int64)
        self.arrays = cs.make_solve_arrays(
            self.hard.arrays,
            self.soft.arrays,
            self.soft_linear,
            self.soft_upper,
            self.soft_lower,
            self.key,
            self.dU,
            self.slack,
            self.outputs,
            self.counts,
            self.constants,
            np.array([getattr(solver, "_slack_scale", 1.0)]),
            LinvT,
            np.ascontiguousarray(stacked),
            starts,
        )
        self._zero_slack = solver._zero_slack
        self._template(template)

    def _template(self, template: GuidanceQP) -> None:
        """The readable solver's construction: both stages for the template's rows (the
        face mode sets them up; the others also solve once)."""
        solver, N = self.solver, self.N
        empty = np.zeros(0, dtype=np.int64)
        if isinstance(solver, SoftenedQPSolver):
            upper, lower, normals, _ = solver.rows_of(template)
            linear = solver._minus_2Gt @ (template.reference - template.free_response)
            matrix = solver._hard_matrix(normals)
            self.hard.set_up(empty, linear, matrix, upper, lower, fresh=False)
            self.soft_linear[N:] = linear
            soft_upper, soft_lower = solver._soft_bounds(upper, lower)
            matrix = solver._soft_matrix(normals)
            self.soft.set_up(empty, self.soft_linear, matrix, soft_upper, soft_lower, fresh=False)
            return
        linear, upper, lower, rows = solver.rows_of(template)
        zero = np.zeros(1, dtype=np.int64)
        slot = self.hard.set_up(zero, linear, solver._hard._fixed, upper, lower)
        cs.solve_slot(self.hard.arrays, slot, linear, upper, lower, rows, NO_ROWS_ID)
        self.soft_linear[3 * N :] = linear
        soft_upper, soft_lower = solver._soft_bounds(upper, lower)
        slot = self.soft.set_up(zero, self.soft_linear, solver._soft._fixed, soft_upper, soft_lower)
        cs.solve_slot(
            self.soft.arrays, slot, self.soft_linear, soft_upper, soft_lower, rows, NO_ROWS_ID
        )

    def set_up(
        self,
        code: int,
        linear: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        rows: Any,
    ) -> None:
        """Set up the workspace a step asked for (``code``: NEED_HARD or NEED_SOFT) with this
        step's data: ``linear``, ``upper``, ``lower`` the hard stage's vectors (the softened
        ones are in the record); ``rows`` the general faces' normals (face mode) or the
        avoidance rows in ``w``."""
        solver, counts = self.solver, self.counts
        key = self.key[: counts[cs.KEY_LENGTH]].copy()
        if isinstance(solver, SoftenedQPSolver):
            if code == cs.NEED_HARD:
                self.hard.set_up(key, linear, solver._hard_matrix(rows), upper, lower)
            else:
                n = self.soft_bounds_size()
                self.soft.set_up(
                    key, self.soft_linear, solver._soft_matrix(rows),
                    self.soft_upper[:n], self.soft_lower[:n],
                )  # fmt: skip
            return
        rows_id = int(counts[cs.ROWS_ID])
        stage = solver._hard if code == cs.NEED_HARD else solver._soft
        matrix = np.vstack([stage._fixed, stage._tail(rows.shape[0])])
        matrix[stage._fixed.shape[0] :, stage._columns] = rows
        if code == cs.NEED_HARD:
            self.hard.set_up(key, linear, matrix, upper, lower, rows_id)
        else:
            n = self.soft_bounds_size()
            self.soft.set_up(
                key, self.soft_linear, matrix, self.soft_upper[:n], self.soft_lower[:n], rows_id
            )

    def soft_bounds_size(self) -> int:
        """The softened stage's bound count this step."""
        N, fixed, counts = self.N, self.fixed, self.counts
        if self.face:
            return N + 6 * N + (fixed - 3 * N) + N * int(counts[cs.N_GENERAL])
        return 3 * N + 6 * N + (fixed - 3 * N) + int(counts[cs.N_ROWS])

    def solution(self) -> QPSolution:
        """The step's answer as the readable solver gives it."""
        out = self.outputs.tolist()  # Python floats at once: ~0.2 us a slot otherwise
        status = _STATUS[int(out[cs.STATUS])]
        hard_flag, iterations = int(out[cs.HARD_FLAG]), int(out[cs.ITERATIONS])
        elapsed = out[cs.SOLVE_TIME]
        if status is SolveStatus.FAILED:
            soft_flag = int(out[cs.SOFT_FLAG])
            return QPSolution(
                self.dU.copy(),
                self._zero_slack,
                status,
                soft_flag,
                failure_message(hard_flag, soft_flag),
                iterations,
                elapsed,
            )
        if hard_flag == 1 and int(out[cs.SOFT_FLAG]) == 0:  # the hard stage's answer
            return QPSolution(
                self.dU.copy(), self._zero_slack, status, 1, "optimal", iterations, elapsed
            )
        return QPSolution(
            self.dU.copy(),
            self.slack.copy(),
            status,
            1,
            f"hard QP: {_message(hard_flag)}; softened QP: optimal",
            iterations,
            elapsed,
            0.0 if self.face else out[cs.SLACK_OBSTACLES],
            0.0 if self.face else out[cs.SLACK_GROUND],
            0.0 if self.face else out[cs.SLACK_WALLS],
        )
