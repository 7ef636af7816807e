"""The guidance QP of one step, built separately from solving it (docs/method.md §3 and §6).

``min_dU  J = dU' H dU - 2 b' dU + c   s.t.  Xi dU <= xi`` with

    H  = G'G + rho I                     b  = G'(Yref - f)
    Xi = [G; -G; -O G; T_M; -T_M; P T_M]
    xi = [[r_max]_N - f; -[r_min]_N + f; O f - [theta]_N; [u_max - u_prev]_M; [-u_min + u_prev]_M;
          [k g - P_1 u_prev]_M]

``P`` are the tilt pyramid's four rows per stage (docs/method.md §8.2), ``s u_a - k u_z <= k
g`` for a = x, y and s = +-1 on the cumulative input ``u_j = u_prev + T_j dU``, present only
under the pyramid (``pyramid_slope`` ``k > 0``); its x, y bounds are then -+inf in
``accel_lower``, ``accel_upper`` (those rows of ``xi`` are inf: drop them for a solver that
wants finite bounds).

A :class:`GuidanceQP` keeps the blocks (cheap to make every step: no large stacking) and
assembles ``Xi`` and ``xi`` exactly as above only when asked, for tests and second solvers.
The obstacle rows use the orientation of [4.22]: for a chosen face ``(n, c)`` the exterior
half-space is ``n . y >= c``, i.e. the row ``-n . y <= -c`` on every predicted position.

The ``separating`` and ``corridor`` modes (``avoidance``) impose half-spaces that differ
from stage to stage: ``stage_normals`` ``(N, r, 3)`` and ``stage_offsets`` ``(N, r)``, the
rows ``-n_(t,j) . y_t <= -c_(t,j)``. ``O`` is then ``blockdiag(Theta_1, ..., Theta_N)`` with
``Theta_t`` the face rows stacked on stage ``t``'s rows; with no stage rows it is the
``blockdiag(Theta_k, ..., Theta_k)`` of docs/method.md §3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.constraints import PYRAMID_FACES
from waypoint_mpc.guidance.prediction import PredictionModel

FloatArray = NDArray[np.float64]


def cost_hessian(model: PredictionModel, rho: float) -> FloatArray:
    """``H = G'G + rho I(3M)`` (docs/method.md §6, eq. 4.43).

    (3M, 3M), symmetric positive definite.
    """
    H = model.G.T @ model.G + rho * np.eye(3 * model.control_horizon)
    H = 0.5 * (H + H.T)
    H.setflags(write=False)
    return H


@dataclass(frozen=True, slots=True, eq=False)
class GuidanceQP:
    """All data of one step's QP, in the blocks of docs/method.md §3.

    Attributes:
        model: the prediction model (gives ``G``, ``T_M``, ``N``, ``M``).
        H: cost Hessian (3M, 3M).
        free_response: ``f_k = F z_k`` [m] (3N,).
        reference: ``Yref_k`` [m] (3N,).
        env_lower, env_upper: ``r_min``, ``r_max`` [m] (3,).
        accel_lower, accel_upper: ``u_min``, ``u_max`` [m/s^2] (3,).
        previous_input: ``u_{k-1}`` [m/s^2] (3,).
        face_normals: ``Theta_k`` (n_o, 3), one unit face normal per perceived obstacle.
        face_offsets: ``theta_k`` [m] (n_o,).
        face_ids: ``(obstacle, face)`` of each row of ``face_normals``; solvers use it to
            tell when the obstacle rows changed.
        stage_normals: per-stage half-spaces ``n . y_t >= c`` (N, r, 3) (separating and
            corridor modes); ``None``: none.
        stage_offsets: their offsets [m] (N, r).
        pyramid_slope: ``k = tan(phi) / sqrt(2)`` of the tilt pyramid; 0: none (a box).
        pyramid_bound: ``k g``, its rows' bound at zero input [m/s^2].
    """

    model: PredictionModel
    H: FloatArray
    free_response: FloatArray
    reference: FloatArray
    env_lower: FloatArray
    env_upper: FloatArray
    accel_lower: FloatArray
    accel_upper: FloatArray
    previous_input: FloatArray
    face_normals: FloatArray
    face_offsets: FloatArray
    face_ids: tuple[tuple[int, int], ...] = ()
    stage_normals: FloatArray | None = None
    stage_offsets: FloatArray | None = None
    pyramid_slope: float = 0.0
    pyramid_bound: float = 0.0

    @property
    def b(self) -> FloatArray:
        """``b_k = G'(Yref_k - f_k)`` (3M,)."""
        return self.model.G.T @ (self.reference - self.free_response)

    @property
    def constant(self) -> float:
        """``c_k = ||Yref_k - f_k||^2``, so that ``J(0) = c_k``."""
        e = self.reference - self.free_response
        return float(e @ e)

    def cost(self, dU: FloatArray) -> float:
        """``J(dU) = ||Y - Yref||^2 + rho ||dU||^2`` evaluated through ``H``, ``b``, ``c``."""
        return float(dU @ self.H @ dU - 2.0 * self.b @ dU + self.constant)

    @property
    def n_stage_rows(self) -> int:
        """``r``, the per-stage half-spaces of each stage."""
        return 0 if self.stage_offsets is None else int(self.stage_offsets.shape[1])

    @property
    def n_obstacle_rows(self) -> int:
        return (int(self.face_offsets.shape[0]) + self.n_stage_rows) * self.model.horizon

    def _stage_blocks(self) -> tuple[list[FloatArray], list[FloatArray]]:
        """``Theta_t`` and ``theta_t`` of each stage: the faces, then the stage's own rows."""
        N = self.model.horizon
        if self.stage_normals is None or self.stage_offsets is None:
            return [self.face_normals] * N, [self.face_offsets] * N
        normals = [np.vstack([self.face_normals, self.stage_normals[t]]) for t in range(N)]
        offsets = [np.concatenate([self.face_offsets, self.stage_offsets[t]]) for t in range(N)]
        return normals, offsets

    def obstacle_matrix(self) -> FloatArray:
        """``O = blockdiag(Theta_1, ..., Theta_N)`` (N n_o, 3N); ``Theta_t = Theta_k`` on every
        stage without stage rows."""
        if self.stage_normals is None:
            return np.asarray(
                np.kron(np.eye(self.model.horizon), self.face_normals), dtype=np.float64
            )
        normals, _ = self._stage_blocks()
        rows = sum(n.shape[0] for n in normals)
        matrix = np.zeros((rows, 3 * self.model.horizon))
        r = 0
        for t, block in enumerate(normals):
            matrix[r : r + block.shape[0], 3 * t : 3 * t + 3] = block
            r += block.shape[0]
        return matrix

    def obstacle_offsets(self) -> FloatArray:
        """``[theta_1; ...; theta_N]`` in the row order of :meth:`obstacle_matrix`."""
        if self.stage_offsets is None:
            return np.tile(self.face_offsets, self.model.horizon)
        return np.concatenate(self._stage_blocks()[1])

    @property
    def n_pyramid_rows(self) -> int:
        """``4 M`` under the tilt pyramid, else 0."""
        return 4 * self.model.control_horizon if self.pyramid_slope > 0.0 else 0

    def pyramid_matrix(self) -> FloatArray:
        """``P T_M`` (4M, 3M): stage ``j``'s rows ``s T_(j,a) - k T_(j,z)`` in the order of
        ``constraints.PYRAMID_FACES`` (empty without the pyramid)."""
        M, k = self.model.control_horizon, self.pyramid_slope
        if not self.n_pyramid_rows:
            return np.zeros((0, 3 * M))
        T = self.model.T_M
        rows = [
            sign * T[3 * j + a] - k * T[3 * j + 2] for j in range(M) for a, sign in PYRAMID_FACES
        ]
        return np.array(rows)

    def pyramid_bounds(self) -> FloatArray:
        """Their bounds ``k g - (s u_prev,a - k u_prev,z)`` (4M,), as ``step_kernel`` writes
        them."""
        u, k, bound = self.previous_input, self.pyramid_slope, self.pyramid_bound
        face = [bound - (sign * float(u[a]) - k * float(u[2])) for a, sign in PYRAMID_FACES]
        return np.tile(face, self.model.control_horizon) if self.n_pyramid_rows else np.zeros(0)

    @property
    def Xi(self) -> FloatArray:
        """``Xi = [G; -G; -O G; T_M; -T_M; P T_M]`` (docs/method.md §3, eq. 4.39; §8.2)."""
        G, T_M = self.model.G, self.model.T_M
        return np.vstack([G, -G, -self.obstacle_matrix() @ G, T_M, -T_M, self.pyramid_matrix()])

    @property
    def xi(self) -> FloatArray:
        """``xi`` of eq. 4.39, stacked in the row order of :attr:`Xi`."""
        N, M = self.model.horizon, self.model.control_horizon
        f = self.free_response
        return np.concatenate(
            [
                np.tile(self.env_upper, N) - f,
                -np.tile(self.env_lower, N) + f,
                self.obstacle_matrix() @ f - self.obstacle_offsets(),
                np.tile(self.accel_upper - self.previous_input, M),
                np.tile(-self.accel_lower + self.previous_input, M),
                self.pyramid_bounds(),
            ]
        )

    def row_blocks(self) -> dict[str, slice]:
        """Row ranges of :attr:`Xi` by constraint kind."""
        N, M = self.model.horizon, self.model.control_horizon
        n_obs = self.n_obstacle_rows
        edges = np.cumsum([0, 3 * N, 3 * N, n_obs, 3 * M, 3 * M, self.n_pyramid_rows])
        names = ["env_upper", "env_lower", "obstacles", "accel_upper", "accel_lower", "pyramid"]
        return {
            name: slice(int(a), int(b))
            for name, a, b in zip(names, edges[:-1], edges[1:], strict=True)
        }

    def inputs(self, dU: FloatArray) -> FloatArray:
        """``U_k = [u_{k-1}]_M + T_M dU_k`` [m/s^2], shape (M, 3)."""
        return (
            np.tile(self.previous_input, self.model.control_horizon) + self.model.T_M @ dU
        ).reshape(-1, 3)

    def predicted_positions(self, dU: FloatArray) -> FloatArray:
        """``Y_k = f_k + G dU_k`` [m], shape (N, 3)."""
        return (self.free_response + self.model.G @ dU).reshape(-1, 3)

    def unconstrained_solution(self) -> FloatArray:
        """``dU* = H^-1 b`` (docs/method.md §6, eq. 2.11), the minimiser without constraints."""
        return np.asarray(np.linalg.solve(self.H, self.b), dtype=np.float64)
