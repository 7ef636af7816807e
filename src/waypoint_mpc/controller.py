"""The guidance controller: reference, perception, QP, solve, command (METHOD §4-§7).

``GuidanceController.step(position, velocity)`` is the whole law of one sample: switch the
target waypoint, build the reference horizon, perceive obstacles and choose their faces,
assemble and solve the softened QP, apply the first increment ``u_k = u_{k-1} + du_k``
and turn it into thrust and attitude commands. It keeps only what the incremental model
needs between steps (previous state and input) and the mission progress.

Fallback (never apply a failed or non-finite solution): if the solver fails, the command
is the hardest braking towards hover the acceleration box allows,
``u = clip(-v / T, u_min, u_max)`` per axis, and the step is recorded as a fallback.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.avoidance import FaceChoice, ObstacleField, validate_perception_radius
from waypoint_mpc.commands import GRAVITY, ThrustCommand, command_from_acceleration
from waypoint_mpc.constraints import AccelerationBox, EnvironmentBox, ThrustBox
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.geometry import Polytope
from waypoint_mpc.mission import Mission, TargetState, advance_target, reference_horizon
from waypoint_mpc.prediction import PredictionModel
from waypoint_mpc.qp import GuidanceQP, cost_hessian
from waypoint_mpc.solver import QPSolution, SoftenedQPSolver, SofteningSettings, SolveStatus

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class ControllerConfig:
    """Everything the guidance law needs besides the mission and the obstacles.

    Attributes:
        environment: flight volume ``r_min``, ``r_max`` [m].
        thrust: thrust box ``F_min``, ``F_max`` [N] (ground frame).
        horizon: prediction horizon ``N``.
        control_horizon: control horizon ``M <= N``.
        period: sampling period ``T`` [s].
        control_weight: ``rho`` > 0, weight of ``||dU||^2``.
        perception_radius: ``beta`` [m] >= 0; 0 switches avoidance off.
        mass: vehicle mass [kg] (thrust box to acceleration box, METHOD §3).
        gravity: [m/s^2].
        heading: heading command ``psi`` [rad] (METHOD §7).
        softening: slack penalty of the position rows (see ``solver``).
        obstacle_margin: [m] >= 0 added to every imposed face offset, or ``None`` for the
            inter-sample bound ``T^2/8 * max ||u||`` over the acceleration box. The method
            constrains predicted positions only at the samples; between two samples a
            constant acceleration ``a`` bends the path by at most ``|a| T^2 / 8`` from
            the chord, so with this margin the path between samples stays outside too
            (the unmodelled disturbance excepted). 0 reproduces METHOD §4 exactly.
    """

    environment: EnvironmentBox
    thrust: ThrustBox
    horizon: int = 20
    control_horizon: int = 20
    period: float = 0.1
    control_weight: float = 20.0
    perception_radius: float = 1.0
    mass: float = 1.0
    gravity: float = GRAVITY
    heading: float = 0.0
    softening: SofteningSettings = field(default_factory=SofteningSettings)
    obstacle_margin: float | None = None

    def __post_init__(self) -> None:
        if self.obstacle_margin is not None and not (
            np.isfinite(self.obstacle_margin) and self.obstacle_margin >= 0.0
        ):
            raise ConfigError(
                "controller.obstacle_margin",
                self.obstacle_margin,
                "must be a finite number >= 0 [m] or null",
            )
        if not (np.isfinite(self.control_weight) and self.control_weight > 0.0):
            raise ConfigError(
                "controller.control_weight", self.control_weight, "rho must be a finite number > 0"
            )
        validate_perception_radius(self.perception_radius)
        if not (np.isfinite(self.gravity) and self.gravity > 0.0):
            raise ConfigError(
                "controller.gravity", self.gravity, "must be a finite number > 0 [m/s^2]"
            )
        if not np.isfinite(self.heading):
            raise ConfigError(
                "mission.heading", self.heading, "heading must be a finite angle [rad]"
            )
        PredictionModel.build(self.period, self.horizon, self.control_horizon)  # validates N, M, T
        _ = self.acceleration_box  # validates the mass and that the thrust box holds hover

    @property
    def acceleration_box(self) -> AccelerationBox:
        return self.thrust.acceleration_box(self.mass, self.gravity)

    @property
    def face_margin(self) -> float:
        """The margin [m] actually added to imposed faces (see ``obstacle_margin``)."""
        if self.obstacle_margin is not None:
            return float(self.obstacle_margin)
        box = self.acceleration_box
        largest = float(np.linalg.norm(np.maximum(np.abs(box.lower), np.abs(box.upper))))
        return self.period**2 / 8.0 * largest


@dataclass(frozen=True, slots=True, eq=False)
class StepDiagnostics:
    """What one controller step saw and decided.

    Attributes:
        target: 0-based index of the target waypoint after switching.
        finished: the last waypoint has been reached (hover reference).
        faces: the face chosen for each perceived obstacle.
        solution: the QP answer (status, slack, iterations, solver time).
        fallback: the braking fallback was applied instead of the solution.
        reference: the reference horizon [m] (N, 3).
        predicted: predicted positions ``Y_k`` [m] (N, 3) under the applied plan.
        step_time_s: wall time of the whole step [s].
    """

    target: int
    finished: bool
    faces: tuple[FaceChoice, ...]
    solution: QPSolution
    fallback: bool
    reference: FloatArray
    predicted: FloatArray
    step_time_s: float

    @property
    def softened(self) -> bool:
        return self.solution.status is SolveStatus.SOFTENED


@dataclass(frozen=True, slots=True, eq=False)
class ControlOutput:
    """A controller step's result: the command and its diagnostics."""

    command: ThrustCommand
    diagnostics: StepDiagnostics


class GuidanceController:
    """The waypoint MPC with polytopic obstacle avoidance.

    Args:
        config: controller parameters.
        mission: waypoints, reference speed and detection radius.
        obstacles: convex obstacles (may be empty).
    """

    def __init__(
        self, config: ControllerConfig, mission: Mission, obstacles: Sequence[Polytope] = ()
    ) -> None:
        self.config = config
        self.mission = mission
        self.obstacles = ObstacleField(obstacles)
        self.model = PredictionModel.build(config.period, config.horizon, config.control_horizon)
        self.H = cost_hessian(self.model, config.control_weight)
        self.acceleration_box = config.acceleration_box
        self._env_lower = config.environment.lower
        self._env_upper = config.environment.upper
        self._no_faces = (np.zeros((0, 3)), np.zeros(0))
        self._face_margin = config.face_margin
        self.reset(mission.waypoints[0], np.zeros(3))
        self._solver = SoftenedQPSolver(
            self._qp(np.zeros(9), np.zeros(3 * self.model.horizon), ()), config.softening
        )

    # --- state --------------------------------------------------------------------------

    def reset(
        self, position: ArrayLike, velocity: ArrayLike, previous_input: ArrayLike | None = None
    ) -> None:
        """Start a mission from ``position`` [m] and ``velocity`` [m/s] (dx_0 = 0).

        ``previous_input`` is ``u_{-1}`` [m/s^2]; hover (zero) by default.
        """
        p = np.asarray(position, dtype=float)
        v = np.asarray(velocity, dtype=float)
        if (
            p.shape != (3,)
            or v.shape != (3,)
            or not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)))
        ):
            raise ConfigError(
                "initial state",
                (p.tolist(), v.tolist()),
                "position and velocity must be finite 3-vectors",
            )
        u = np.zeros(3) if previous_input is None else np.asarray(previous_input, dtype=float)
        box = self.acceleration_box
        if u.shape != (3,) or np.any(u < box.lower) or np.any(u > box.upper):
            raise ConfigError("previous_input", u.tolist(), "must lie inside the acceleration box")
        self._previous_state = np.concatenate([p, v])
        self._previous_input = u.copy()
        self._progress = advance_target(TargetState(), p, self.mission)
        self._faces: tuple[FaceChoice, ...] = ()

    @property
    def progress(self) -> TargetState:
        return self._progress

    @property
    def previous_input(self) -> FloatArray:
        return self._previous_input.copy()

    # --- the law ------------------------------------------------------------------------

    def _qp(
        self, z: FloatArray, reference: FloatArray, faces: tuple[FaceChoice, ...]
    ) -> GuidanceQP:
        if faces:
            normals = np.array([self.obstacles.face_normal(c) for c in faces])
            offsets = np.array([self.obstacles.face_offset(c) + self._face_margin for c in faces])
        else:
            normals, offsets = self._no_faces
        return GuidanceQP(
            model=self.model,
            H=self.H,
            free_response=self.model.F @ z,
            reference=reference,
            env_lower=self._env_lower,
            env_upper=self._env_upper,
            accel_lower=self.acceleration_box.lower,
            accel_upper=self.acceleration_box.upper,
            previous_input=self._previous_input,
            face_normals=normals,
            face_offsets=offsets,
            face_ids=tuple((c.obstacle, c.face) for c in faces),
        )

    def _prepare(
        self, p: FloatArray, x: FloatArray
    ) -> tuple[TargetState, tuple[FaceChoice, ...], FloatArray, GuidanceQP]:
        """Switching, reference, perception and face rule, QP: everything before the solve,
        from the position ``p`` (3,) and state ``x = [p; v]`` (6,), without changing state."""
        cfg = self.config
        progress = advance_target(self._progress, p, self.mission)
        target = self.mission.waypoints[progress.target]
        reference = reference_horizon(
            p, target, self.mission.speed, cfg.period, cfg.horizon, progress.finished
        )
        faces = self.obstacles.choose_faces(p, target, cfg.perception_radius, self._faces)
        qp = self._qp(np.concatenate([x - self._previous_state, p]), reference.reshape(-1), faces)
        return progress, faces, reference, qp

    def build_qp(self, position: ArrayLike, velocity: ArrayLike) -> GuidanceQP:
        """The QP the next :meth:`step` would solve, without changing any state."""
        p = np.asarray(position, dtype=float)
        return self._prepare(p, np.concatenate([p, np.asarray(velocity, dtype=float)]))[3]

    def step(self, position: ArrayLike, velocity: ArrayLike) -> ControlOutput:
        """One sample of the law from the measured position [m] and velocity [m/s] (3,)."""
        started = time.perf_counter()
        cfg = self.config
        p = np.asarray(position, dtype=float)
        v = np.asarray(velocity, dtype=float)
        x = np.concatenate([p, v])
        self._progress, self._faces, reference, qp = self._prepare(p, x)
        solution = self._solver.solve(qp)
        fallback = solution.status is SolveStatus.FAILED
        box = self.acceleration_box
        if fallback:
            u = box.clip(-v / cfg.period)
        else:
            # Clipping only removes the solver's feasibility tolerance (<= 1e-6).
            u = box.clip(self._previous_input + solution.dU[:3])
        self._previous_state = x
        self._previous_input = u
        command = command_from_acceleration(u, cfg.mass, cfg.heading, cfg.gravity)
        diagnostics = StepDiagnostics(
            target=self._progress.target,
            finished=self._progress.finished,
            faces=self._faces,
            solution=solution,
            fallback=fallback,
            reference=reference,
            predicted=qp.predicted_positions(solution.dU),
            step_time_s=time.perf_counter() - started,
        )
        return ControlOutput(command=command, diagnostics=diagnostics)
