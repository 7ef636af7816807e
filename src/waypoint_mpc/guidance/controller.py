"""The guidance controller: reference, perception, QP, solve, command (docs/method.md §4-§7).

``GuidanceController.step(position, velocity)`` is the whole law of one sample: switch the
target waypoint, build the reference horizon, perceive obstacles and choose their faces,
assemble and solve the softened QP, apply the first increment ``u_k = u_{k-1} + du_k``
and turn it into thrust and attitude commands. It keeps only what the incremental model
needs between steps (previous state and input), the mission progress and the faces chosen.

The step runs the arithmetic before and after the solve as two compiled calls
(``step_kernel``) on buffers allocated once and handed over as records, with the settings
and progress codes in the named slots of ``kernel_state``; perception there asks the
obstacles' grid (``world.spatial_index``), so a step's cost follows the obstacles near the
vehicle, not the size of the world (docs/method.md §12).
:meth:`GuidanceController.build_qp` builds the same QP from the readable Python functions of
``mission``, ``avoidance`` and ``qp``, in the exact form of docs/method.md §3 and §6, for tests and
second solvers.

Fallback (never apply a failed or non-finite solution): if the solver fails, the command
is the hardest braking towards hover the acceleration box allows,
``u = clip(-v / T, u_min, u_max)`` per axis, and the step is recorded as a fallback.

Avoidance modes (``ControllerConfig.avoidance``, see ``avoidance``): ``face`` is the study's
law exactly as above (face rule, ``prepare_step``, ``SoftenedQPSolver``). ``separating``
(the default) and ``corridor`` run ``step_kernel.prepare_avoiding_step`` instead: the
braking reference (``mission``), the per-stage half-spaces (separating rows or the active
corridor), the environment box pulled in by the face margin (the path bends between samples
for walls and ground as for obstacles), and ``PrioritySoftenedSolver`` (per-kind slacks, QP
in ``w = L' dU``). The controller then also keeps the last predicted positions, which the
next step's separating rows linearise at. In ``face`` mode the softened steps' per-kind
slacks are the violations of each kind's rows by the softened plan.

Leg speeds and holds (``Mission.leg_speeds``, ``Mission.holds``; ``mission`` has the rule):
the switching then runs here, in Python (``mission.timed_switch``), before the compiled
call, which gets the leg's speed, the waypoints up to the next hold waypoint (so that the
braking reference stops there) and, while holding, the finished flag (the hover reference).
A mission without them takes exactly the path above.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance import compiled_step, daqp_calls
from waypoint_mpc.guidance.avoidance import (
    BRAKING_BUFFER,
    DEFAULT_MAX_OBSTACLES,
    AvoidanceMode,
    CorridorLike,
    FaceChoice,
    FaceRule,
    ObstacleField,
    active_corridor,
    avoidance_mode,
    braking_limits,
    corridor_halfspaces,
    nearest_obstacles,
    perceive_along,
    perception_reach,
    reference_aim,
    separating_halfspaces,
    shifted_plan,
    validate_corridors,
    validate_perception_radius,
)
from waypoint_mpc.guidance.commands import GRAVITY, ThrustCommand
from waypoint_mpc.guidance.compiled_solver import CompiledSolve
from waypoint_mpc.guidance.constraints import AccelerationBox, ThrustLimits
from waypoint_mpc.guidance.kernel_state import (
    FINISHED,
    HAS_PLAN,
    LEG,
    SPEED,
    TARGET,
    CommandSettings,
    StepProgress,
    StepSettings,
    make_avoiding_step_arrays,
    make_command_arrays,
    make_corridor_arrays,
    make_face_step_arrays,
    make_grid_arrays,
    make_model_arrays,
    make_moving_arrays,
    make_obstacle_arrays,
    own,
)
from waypoint_mpc.guidance.mission import (
    HoldState,
    Mission,
    TargetState,
    TimedProgress,
    advance_target,
    braking_reference,
    first_hold,
    reference_horizon,
    timed_switch,
)
from waypoint_mpc.guidance.moving import (
    DEFAULT_MAX_MOVING_OBSTACLES,
    StageObstacles,
    perceive_stage_obstacles,
    stage_braking_runs,
    stage_halfspaces,
)
from waypoint_mpc.guidance.prediction import PredictionModel
from waypoint_mpc.guidance.qp import GuidanceQP, cost_hessian
from waypoint_mpc.guidance.solver import (
    PrioritySoftenedSolver,
    QPSolution,
    SoftenedQPSolver,
    SofteningSettings,
    SolveStatus,
)
from waypoint_mpc.guidance.step_kernel import (
    MODE_CORRIDOR,
    MODE_FACE,
    MODE_SEPARATING,
    face_axis_codes,
    finish_step,
    prepare_avoiding_step,
    prepare_step,
)
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

_RULES = tuple(FaceRule)
"""``FaceRule`` by the kernel's rule code."""


@dataclass(frozen=True, slots=True, eq=False)
class ControllerConfig:
    """Everything the guidance law needs besides the mission and the obstacles.

    Attributes:
        environment: flight volume ``r_min``, ``r_max`` [m].
        thrust: thrust limits [N] (ground frame): a box ``F_min``, ``F_max``, or the tilt
            pyramid (docs/method.md §8).
        horizon: prediction horizon ``N``.
        control_horizon: control horizon ``M <= N``.
        period: sampling period ``T`` [s].
        control_weight: ``rho`` > 0, weight of ``||dU||^2``.
        perception_radius: ``beta`` [m] >= 0; 0 switches avoidance off.
        mass: vehicle mass [kg] (thrust box to acceleration box, docs/method.md §3).
        gravity: [m/s^2].
        heading: heading command ``psi`` [rad] (docs/method.md §7).
        softening: slack penalty of the position rows (see ``solver``).
        obstacle_margin: [m] >= 0 added to every imposed face offset, or ``None`` for the
            inter-sample bound ``T^2/8 * max ||u||`` over the acceleration box. The method
            constrains predicted positions only at the samples; between two samples a
            constant acceleration ``a`` bends the path by at most ``|a| T^2 / 8`` from
            the chord, so with this margin the path between samples stays outside too
            (the unmodelled disturbance excepted). 0 reproduces docs/method.md §4 exactly.
        avoidance: how obstacles enter the QP: ``face`` (the study's rule, docs/method.md §4),
            ``separating`` (default) or ``corridor`` (see ``avoidance``); a mode or its name.
        max_obstacles: ``K`` >= 1, the nearest perceived obstacles that get separating rows
            (``2 K N`` rows at most; separating mode).
        max_moving_obstacles: ``K_m`` >= 1, the nearest perceived stage obstacles
            (``step(..., stage_obstacles=...)``, ``guidance.moving``) that get separating
            rows (``2 K_m N`` more rows at most).
        braking_fraction: ``f`` in (0, 1], the share of the acceleration box's authority the
            braking reference plans with (separating and corridor modes; ``mission``).
        known_disturbance: ``F_d`` [N] (3,), the steady disturbance (wind) force the braking
            reference and the corner speeds plan against (separating and corridor modes):
            they use the authority of the braking box, the acceleration box shifted by
            ``F_d / m`` (the net acceleration is ``u + F_d / m``), along the braking
            direction (docs/method.md §11.3). The QP's thrust box is unchanged.
    """

    environment: EnvironmentBox
    thrust: ThrustLimits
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
    avoidance: AvoidanceMode = AvoidanceMode.SEPARATING
    max_obstacles: int = DEFAULT_MAX_OBSTACLES
    max_moving_obstacles: int = DEFAULT_MAX_MOVING_OBSTACLES
    braking_fraction: float = 0.6
    known_disturbance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "avoidance", avoidance_mode(self.avoidance))
        for name in ("max_obstacles", "max_moving_obstacles"):
            count = getattr(self, name)
            if not (
                isinstance(count, int | np.integer)
                and not isinstance(count, bool)
                and 1 <= count <= 64
            ):
                raise ConfigError(f"controller.{name}", count, "must be an integer in 1..64")
        if not (np.isfinite(self.braking_fraction) and 0.0 < self.braking_fraction <= 1.0):
            raise ConfigError(
                "controller.braking_fraction", self.braking_fraction, "must be in (0, 1]"
            )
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
        force = np.asarray(self.known_disturbance, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ConfigError(
                "disturbance.force", self.known_disturbance, "must be 3 finite numbers [N]"
            )
        object.__setattr__(self, "known_disturbance", tuple(float(f) for f in force))

    @property
    def acceleration_box(self) -> AccelerationBox:
        return self.thrust.acceleration_box(self.mass, self.gravity)

    @property
    def braking_box(self) -> AccelerationBox:
        """The net accelerations [m/s^2] the vehicle can reach under the known steady
        disturbance, ``u + F_d / m`` for ``u`` in the acceleration box: the braking rule's
        authority (docs/method.md §11.3). The acceleration box itself without one."""
        box = self.acceleration_box
        if not any(self.known_disturbance):
            return box
        return box.shifted(np.asarray(self.known_disturbance) / self.mass)

    @property
    def face_margin(self) -> float:
        """The margin [m] actually added to imposed faces (see ``obstacle_margin``)."""
        if self.obstacle_margin is not None:
            return float(self.obstacle_margin)
        return self.period**2 / 8.0 * self.acceleration_box.largest_norm()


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
        obstacles: separating mode: the obstacles given rows (index order); else empty.
        corridor: corridor mode: the leg whose corridor the stages use; else -1.
        speed_limit: separating and corridor modes: the braking reference's speed on its
            first stage [m/s] (0 when hovering); face mode: inf (no braking rule).
        holding: the reference hovers at the target for its hold (``Mission.holds``).
        moving_obstacles: separating mode: the stage obstacles given rows (indices into the
            step's ``StageObstacles.shapes``, index order); else empty.
    """

    target: int
    finished: bool
    faces: tuple[FaceChoice, ...]
    solution: QPSolution
    fallback: bool
    reference: FloatArray
    predicted: FloatArray
    step_time_s: float
    obstacles: tuple[int, ...] = ()
    corridor: int = -1
    speed_limit: float = math.inf
    holding: bool = False
    moving_obstacles: tuple[int, ...] = ()

    @property
    def softened(self) -> bool:
        return self.solution.status is SolveStatus.SOFTENED

    @property
    def n_perceived(self) -> int:
        """Obstacles with rows in the QP: faces chosen (face mode) or separated, stage
        obstacles included."""
        return len(self.faces) + len(self.obstacles) + len(self.moving_obstacles)


@dataclass(frozen=True, slots=True, eq=False)
class ControlOutput:
    """A controller step's result: the command and its diagnostics."""

    command: ThrustCommand
    diagnostics: StepDiagnostics


MAX_MEASURED_POSITION_M = 1e6
"""[m] :meth:`GuidanceController.step` refuses a measured position beyond this on any axis."""

MAX_MEASURED_SPEED_MPS = 1e3
"""[m/s] :meth:`GuidanceController.step` refuses a measured velocity beyond this on any axis."""

MAX_STAGE_RECORDS = 32
"""Stage-shape records a controller keeps (``_stage_record``): a fleet hands one tuple per
neighbour count, at most ``max_moving_obstacles``-odd of them."""


class GuidanceController:
    """The waypoint MPC with polytopic obstacle avoidance.

    Args:
        config: controller parameters.
        mission: waypoints, reference speed and detection radius.
        obstacles: convex obstacles (may be empty).
        corridors: corridor mode: one convex free region ``A y <= b`` per mission leg (leg
            ``j``: waypoints ``j -> j+1``), each containing its leg's waypoints: a
            :class:`~waypoint_mpc.world.corridor.Corridor` (what ``plan_route`` builds), a
            :class:`~waypoint_mpc.world.halfspaces.HalfSpaces`, or a raw pair ``(A (m, 3),
            b (m,))`` whose rows are scaled to unit normals here
            (``avoidance.validate_corridors``); kept as :attr:`corridors`, one HalfSpaces
            per leg. Required in that mode, ignored in the others.
        compiled_solve: solve in the compiled step (``compiled_step``: DAQP's C solver
            called from numba, one compiled call per step) or, ``False``, through the
            readable solver (``solver``, DAQP's Python binding; the reference, with the same
            answers). ``None``: compiled where ``daqp_calls.AVAILABLE``.
    """

    def __init__(
        self,
        config: ControllerConfig,
        mission: Mission,
        obstacles: Sequence[Polytope] = (),
        corridors: Sequence[CorridorLike] | None = None,
        compiled_solve: bool | None = None,
    ) -> None:
        self.config = config
        self.mission = mission
        self.mode = config.avoidance
        self.corridors: tuple[HalfSpaces, ...] = ()
        if self.mode is AvoidanceMode.CORRIDOR:
            if corridors is None:
                raise ConfigError(
                    "controller.avoidance",
                    self.mode.value,
                    "corridor mode needs corridors: one convex free region (a Corridor, a "
                    "HalfSpaces or a pair (A, b)) per mission leg (e.g. from a route planner); "
                    "use separating or face without them",
                )
            self.corridors = validate_corridors(corridors, mission)
        self.obstacles = ObstacleField(obstacles)
        self.model = PredictionModel.build(config.period, config.horizon, config.control_horizon)
        self.H = cost_hessian(self.model, config.control_weight)
        self.acceleration_box = config.acceleration_box
        self.braking_box = config.braking_box
        # The tilt pyramid's rows (docs/method.md §8.2): k g is their bound at zero input.
        box = self.acceleration_box
        self._pyramid_bound = box.lateral_slope * config.gravity if box.pyramid else 0.0
        self._n_pyramid = 4 * config.control_horizon if box.pyramid else 0
        self._disturbed = False
        self._env_lower = config.environment.lower
        self._env_upper = config.environment.upper
        self._no_faces = (np.zeros((0, 3)), np.zeros(0))
        self._face_margin = config.face_margin
        self._allocate()
        template = self._qp(np.zeros(9), np.zeros(3 * self.model.horizon), ())
        self._solver: SoftenedQPSolver | PrioritySoftenedSolver
        if self.mode is AvoidanceMode.FACE:
            self._solver = SoftenedQPSolver(template, config.softening)
        else:
            self._solver = PrioritySoftenedSolver(template, config.softening)
            self._allocate_avoiding(self._solver)
        self._compiled: CompiledSolve | None = None
        if daqp_calls.AVAILABLE if compiled_solve is None else compiled_solve:
            self._compiled = self._compiled_solve(template)
        self.reset(mission.waypoints[0], np.zeros(3))

    def _allocate(self) -> None:
        """The compiled step's constant data and buffers (private, writable, contiguous
        copies, so that every controller calls the kernels with the same types), and the
        records (``kernel_state``) that hand them to the kernels."""
        cfg, model = self.config, self.model
        N = model.horizon
        obstacles = self.obstacles.obstacles
        mode = {
            AvoidanceMode.FACE: MODE_FACE,
            AvoidanceMode.SEPARATING: MODE_SEPARATING,
            AvoidanceMode.CORRIDOR: MODE_CORRIDOR,
        }[self.mode]
        self._N = N
        self._waypoints = own(self.mission.waypoints)
        self._settings = StepSettings(
            speed=self.mission.speed,
            detection_radius=self.mission.detection_radius,
            period=cfg.period,
            perception_radius=cfg.perception_radius,
            face_margin=self._face_margin,
            braking_fraction=cfg.braking_fraction,
            braking_buffer=BRAKING_BUFFER,
            mode=float(mode),
            max_obstacles=float(cfg.max_obstacles),
            max_moving_obstacles=float(cfg.max_moving_obstacles),
            pyramid_slope=self.acceleration_box.lateral_slope,
            pyramid_bound=self._pyramid_bound,
        ).array()
        self._codes = StepProgress(0, 0, 0, 0, 0, -1).array()  # filled by reset
        box = self.acceleration_box
        self._command_settings = CommandSettings(
            period=cfg.period,
            mass=cfg.mass,
            heading=cfg.heading,
            gravity=cfg.gravity,
            clip_slope=box.lateral_slope,
        ).array()
        self._limits = own([self._env_lower, self._env_upper, box.rows_lower, box.rows_upper])
        # Rows 4-6: the braking rule's limits and their apex; row 7: the acceleration
        # limits' apex (prepare_avoiding_step).
        brake = self.braking_box
        self._avoid_limits = own(
            [*self._limits, brake.rows_lower, brake.rows_upper, brake.apex, box.apex]
        )
        self._F = own(model.F)
        self._G = own(model.G)
        self._obstacle_arrays, self._normals, self._starts, self._face_axis = obstacle_record(
            obstacles
        )
        grid = obstacles.grid
        self._grid_arrays = make_grid_arrays(
            own(grid.params),
            own(grid.starts, np.int64),
            own(grid.items, np.int64),
            own(grid.lower),
            own(grid.upper),
            np.zeros(len(obstacles) + 1, dtype=np.int64),  # this controller's query stamps
        )
        self._candidates = np.zeros(max(len(obstacles), 1), dtype=np.int64)
        self._free_response = np.zeros(3 * N)
        self._memory = np.zeros(9)  # [x_{k-1}; u_{k-1}]
        self._kept = np.full(len(obstacles), -1, dtype=np.int64)
        self._heading = float(cfg.heading)
        self._command_arrays = make_command_arrays(
            self._memory, self._limits, self._command_settings, self._free_response, self._G
        )
        if self.mode is AvoidanceMode.FACE:
            self._allocate_face()
        self._call: _FaceCall | None = None  # built at the first plain face step

    def _allocate_face(self) -> None:
        """Buffers and record of ``prepare_step`` (face mode)."""
        N, M = self.model.horizon, self.model.control_horizon
        n_obstacles = len(self.obstacles.obstacles)
        # Obstacles that may impose a face off the coordinate axes (one row per step each).
        general = (self._face_axis < 0).astype(np.int64)
        n_general = (
            int(np.count_nonzero(np.add.reduceat(general, self._starts[:-1]))) if n_obstacles else 0
        )
        fixed = 3 * N + 3 * M + self._n_pyramid
        self._upper = np.zeros(fixed + N * n_general)
        self._lower = np.zeros_like(self._upper)
        self._bound_views = [
            (self._upper[: fixed + N * g], self._lower[: fixed + N * g])
            for g in range(n_general + 1)
        ]
        self._linear = np.zeros(3 * M)
        self._perceived = np.zeros((max(n_obstacles, 1), 4), dtype=np.int64)
        self._distances = np.zeros(max(n_obstacles, 1))
        no_w = np.zeros((0, 0))  # L^-1 and G L^-T: the face mode solves in dU
        self._face_step = make_face_step_arrays(
            self._settings,
            self._codes,
            self._memory,
            self._kept,
            make_model_arrays(self._F, self._G, no_w, no_w, self._limits),
            self._obstacle_arrays,
            self._grid_arrays,
            self._candidates,
            self._free_response,
            self._linear,
            self._upper,
            self._lower,
            self._perceived,
            self._distances,
        )

    def _allocate_avoiding(self, solver: PrioritySoftenedSolver) -> None:
        """Buffers and record of ``prepare_avoiding_step`` (separating, corridor)."""
        cfg, model = self.config, self.model
        N, M = model.horizon, model.control_horizon
        n_obstacles = len(self.obstacles.obstacles)
        K = cfg.max_obstacles + cfg.max_moving_obstacles  # static slots, then moving ones
        GL = own(solver.GL)
        self._plan = np.zeros((N, 3))
        corridors = self.corridors
        if corridors:
            corridor_normals = own(np.vstack([c.A for c in corridors]))
            corridor_offsets = own(np.concatenate([c.b for c in corridors]))
        else:
            corridor_normals, corridor_offsets = np.zeros((0, 3)), np.zeros(0)
        corridor_starts = own(np.cumsum([0] + [c.n_faces for c in corridors]), np.int64)
        # Corridor rows A G_t L^-T of every leg: constant, one workspace each.
        self._corridor_rows = [
            own(np.einsum("mk,tkj->tmj", c.A, solver.GL.reshape(N, 3, 3 * M)).reshape(-1, 3 * M))
            for c in corridors
        ]
        most = max([2 * N * K] + [r.shape[0] for r in self._corridor_rows])
        fixed = 3 * N + 3 * M + self._n_pyramid
        self._avoid_upper = np.zeros(fixed + most)
        self._avoid_lower = np.zeros(fixed + most)
        self._avoid_views: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._rows = np.zeros((2 * N * K, 3 * M))
        self._row_views: dict[int, FloatArray] = {}
        self._rows_id = 0
        self._no_rows = np.zeros((0, 3 * M))
        self._stage_normals = np.zeros((N, 2 * K, 3))
        self._stage_offsets = np.zeros((N, 2 * K))
        self._selected = np.zeros(K, dtype=np.int64)
        self._perceived_obstacles = np.zeros(max(n_obstacles, 1), dtype=np.int64)
        self._obstacle_distances = np.zeros(max(n_obstacles, 1))
        self._n_perceived = 0
        self._speeds = np.zeros(2)
        self._linear_w = np.zeros(3 * M)
        self._n_moving_perceived = 0
        self._no_moving = self._moving_arrays(())
        self._moving = self._no_moving
        # Records of stage shapes seen before, by tuple identity (the tuple is held in
        # its record, so the id stays its own): a fleet's neighbour count comes and goes.
        self._moving_records: dict[int, _MovingBuffers] = {}
        self._avoiding_step = make_avoiding_step_arrays(
            self._settings,
            self._codes,
            self._memory,
            make_model_arrays(self._F, self._G, own(solver.Linv), GL, self._avoid_limits),
            self._obstacle_arrays,
            self._grid_arrays,
            self._candidates,
            self._plan,
            make_corridor_arrays(corridor_normals, corridor_offsets, corridor_starts),
            self._free_response,
            self._linear_w,
            self._avoid_upper,
            self._avoid_lower,
            self._rows,
            self._stage_normals,
            self._stage_offsets,
            self._selected,
            self._perceived_obstacles,
            self._obstacle_distances,
            self._speeds,
        )

    def _compiled_solve(self, template: GuidanceQP) -> CompiledSolve:
        """The compiled solve's workspaces, sized for this controller's largest step."""
        N, fixed = self._N, 3 * self._N + 3 * self.model.control_horizon + self._n_pyramid
        if self.mode is AvoidanceMode.FACE:
            return CompiledSolve(
                self._solver, template, max_general=(self._upper.shape[0] - fixed) // N
            )
        corridor_rows = tuple(self._corridor_rows) if self.mode is AvoidanceMode.CORRIDOR else ()
        return CompiledSolve(
            self._solver,
            template,
            max_rows=self._avoid_upper.shape[0] - fixed,
            corridor_rows=corridor_rows,
        )

    def _moving_arrays(self, shapes: tuple[Polytope, ...]) -> _MovingBuffers:
        """The ``kernel_state.MovingArrays`` record for stage obstacles of these ``shapes``
        and the arrays it holds (the poses (n, N + 1, 3) are filled each step)."""
        n, N = len(shapes), self._N
        buffers = _MovingBuffers(
            shapes,
            None,
            np.zeros((n, N + 1, 3)),
            np.zeros(max(n, 1), dtype=np.int64),
            np.zeros(max(n, 1)),
            np.zeros(self.config.max_moving_obstacles, dtype=np.int64),
        )
        record = make_moving_arrays(
            obstacle_record(as_obstacle_set(shapes))[0],
            buffers.poses,
            np.zeros((N + 1, 3)),
            buffers.perceived,
            buffers.distances,
            buffers.selected,
        )
        return buffers._replace(record=record)

    def _stage_record(self, stage: StageObstacles | None) -> Any:
        """The moving record for this step's ``stage`` obstacles (built once per shapes
        tuple, up to ``MAX_STAGE_RECORDS`` kept), its poses filled in; the empty one for
        none. The kernel writes a record's perception buffers before it reads them, so a
        kept record steps exactly as a new one."""
        if stage is None or not len(stage):
            self._moving = self._no_moving
            return self._no_moving.record
        if stage.horizon != self._N:
            raise ConfigError(
                "stage_obstacles.offsets",
                stage.offsets.shape,
                f"must cover the horizon: N = {self._N} stages",
            )
        if stage.shapes is not self._moving.shapes:
            held = self._moving_records.get(id(stage.shapes))
            if held is None or held.shapes is not stage.shapes:
                if len(self._moving_records) >= MAX_STAGE_RECORDS:
                    self._moving_records.clear()  # a caller making new tuples every step
                held = self._moving_records[id(stage.shapes)] = self._moving_arrays(stage.shapes)
            self._moving = held
        poses = self._moving.poses
        assert stage.current is not None
        poses[:, 0] = stage.current
        poses[:, 1:] = stage.offsets
        return self._moving.record

    def _views(self, n_rows: int) -> tuple[FloatArray, FloatArray]:
        views = self._avoid_views.get(n_rows)
        if views is None:
            size = 3 * self._N + 3 * self.model.control_horizon + self._n_pyramid + n_rows
            views = self._avoid_views[n_rows] = (
                self._avoid_upper[:size],
                self._avoid_lower[:size],
            )
        return views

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
        if u.shape != (3,) or not box.contains(u):
            raise ConfigError(
                "previous_input", u.tolist(), "must lie inside the acceleration limits"
            )
        self._memory[:3] = p
        self._memory[3:6] = v
        self._memory[6:] = u
        self._steps = 0
        self._hold = HoldState()
        self._timed = self.mission.timed
        if self._timed:
            start, self._hold = first_hold(self.mission, self.config.period)
            self._progress = self._timed_progress(p, start, self._hold).state
        else:
            self._progress = advance_target(TargetState(), p, self.mission)
        self._codes[:] = StepProgress(
            target=self._progress.target,
            finished=int(self._progress.finished),
            perceived_before=0,
            leg=0,
            has_plan=0,
            rows_before=-1,
        )
        self._faces: tuple[FaceChoice, ...] = ()
        # step_into's last: the step's time [s] (its diagnostics built on demand), or the
        # diagnostics of a step it handed to step(); None after a step().
        self._lean: float | StepDiagnostics | None = None
        self._pending_faces = -1  # step_into: the kernel's perceived count, faces unbuilt
        self._kept[:] = -1
        self._leg = 0
        self._has_plan = False

    @property
    def progress(self) -> TargetState:
        return self._progress

    @property
    def previous_input(self) -> FloatArray:
        """``u_{k-1}`` [m/s^2] (3,), a copy."""
        return self._memory[6:].copy()

    # --- obstacles that change in flight (an online map, docs/unknown.md §4) -------------

    def replace_obstacles(self, obstacles: Sequence[Polytope]) -> None:
        """Fly on with ``obstacles`` in place of the current ones.

        Kept: the mission progress and holds, the last state and input ``[x_{k-1};
        u_{k-1}]``, the last predicted plan (the separating planes are drawn from it) and
        the QP solver with its warm starts. Rebuilt: the obstacle arrays, their grid and the
        buffers sized by the obstacle count; the obstacle-indexed memories (the face mode's
        kept faces, the rows of the last step) start afresh, and the separating rows get a
        new identity so the solver never reuses the old obstacles' rows."""
        from waypoint_mpc.guidance import kernel_state

        memory, codes = self._memory.copy(), self._codes.copy()
        avoiding = self.mode is not AvoidanceMode.FACE
        plan = self._plan.copy() if avoiding else None
        rows_id = self._rows_id if avoiding else 0
        self.obstacles = ObstacleField(obstacles)
        self._allocate()
        if isinstance(self._solver, PrioritySoftenedSolver):
            self._allocate_avoiding(self._solver)
        self._memory[:] = memory
        self._codes[:] = codes
        self._codes[kernel_state.PERCEIVED_BEFORE] = 0
        self._codes[kernel_state.ROWS_BEFORE] = -1
        self._faces = ()
        self._lean, self._pending_faces = None, -1
        if plan is not None:
            self._plan[:] = plan
            self._rows_id = rows_id + 1
        compiled = self._compiled
        if compiled is not None:
            compiled.constants[compiled_step.ROWS_COUNTER] += 1  # as _rows_id
            fixed = 3 * self._N + 3 * self.model.control_horizon + self._n_pyramid
            if not avoiding and self._upper.shape[0] > fixed + self._N * compiled.max_general:
                # More general faces than its buffers hold: new workspaces (warm starts
                # restart here, where the readable path keeps its own).
                self._compiled = self._compiled_solve(
                    self._qp(np.zeros(9), np.zeros(3 * self._N), ())
                )
            self._call = None

    def replace_mission(self, mission: Mission) -> None:
        """Fly on along ``mission``, a route replanned in flight (docs/unknown.md §4): its
        rows before the current target are the ones flown, the target keeps its row.
        Everything else is kept as :meth:`replace_obstacles` keeps it. Timed missions (leg
        speeds, holds) are not replanned."""
        if self._timed or mission.timed:
            raise ConfigError("mission", "timed", "a timed mission is not replanned in flight")
        if mission.n_waypoints <= self._progress.target:
            raise ConfigError(
                "mission.waypoints",
                mission.n_waypoints,
                f"a replanned route keeps the rows flown: needs more than "
                f"{self._progress.target} waypoints",
            )
        self.mission = mission
        self.replace_obstacles(self.obstacles.obstacles)

    def _timed_progress(
        self, p: FloatArray, state: TargetState | None = None, hold: HoldState | None = None
    ) -> TimedProgress:
        """This step's switching with holds (``mission.timed_switch``), changing nothing."""
        return timed_switch(
            self._progress if state is None else state,
            self._hold if hold is None else hold,
            p,
            self.mission,
            self._steps,
            self.config.period,
        )

    def _timed_mission(self, timed: TimedProgress) -> Mission:
        """The mission as this step's readable twin sees it: its leg's speed, cut at the
        waypoint the reference stops at."""
        cut = self.mission.until(timed.stop)
        return Mission(cut.waypoints, timed.speed, cut.detection_radius)

    def _before_kernel(self, p: FloatArray) -> TimedProgress:
        """Timed missions: switch here, and hand the compiled step the leg's speed, the
        waypoints up to the stop and the codes (finished while holding, for the hover)."""
        timed = self._timed_progress(p)
        codes = self._codes
        codes[TARGET] = timed.state.target
        codes[FINISHED] = 1 if (timed.state.finished or timed.holding) else 0
        self._settings[SPEED] = timed.speed
        return timed

    def _after_kernel(self, timed: TimedProgress) -> None:
        self._hold = timed.hold
        self._progress = timed.state
        self._codes[TARGET] = timed.state.target
        self._codes[FINISHED] = int(timed.state.finished)

    def _progress_after_kernel(self, timed: TimedProgress | None) -> tuple[TargetState, bool]:
        """The progress after a compiled step (a timed mission's switching, done before it,
        or the kernel's codes) and whether the step holds at a waypoint."""
        if timed is not None:
            self._after_kernel(timed)
            return self._progress, timed.holding
        codes = self._codes.tolist()
        target, finished = codes[TARGET], codes[FINISHED]
        progress = self._progress
        if target != progress.target or bool(finished) != progress.finished:
            self._progress = progress = TargetState(target=target, finished=bool(finished))
        return progress, False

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
            accel_lower=self.acceleration_box.rows_lower,
            accel_upper=self.acceleration_box.rows_upper,
            previous_input=self._memory[6:].copy(),
            face_normals=normals,
            face_offsets=offsets,
            face_ids=tuple((c.obstacle, c.face) for c in faces),
            pyramid_slope=self.acceleration_box.lateral_slope,
            pyramid_bound=self._pyramid_bound,
        )

    def _prepare(
        self, p: FloatArray, x: FloatArray, previous: FloatArray | None = None
    ) -> tuple[TargetState, tuple[FaceChoice, ...], FloatArray, GuidanceQP]:
        """Switching, reference, perception and face rule, QP: everything before the solve,
        from the position ``p`` (3,) and state ``x = [p; v]`` (6,), without changing state.
        The readable twin of the compiled :func:`step_kernel.prepare_step`."""
        cfg = self.config
        if self._timed:
            timed = self._timed_progress(p)
            progress, speed, hover = timed.state, timed.speed, timed.holding
        else:
            progress = advance_target(self._progress, p, self.mission)
            speed, hover = self.mission.speed, False
        target = self.mission.waypoints[progress.target]
        reference = reference_horizon(
            p, target, speed, cfg.period, cfg.horizon, progress.finished or hover
        )
        faces = self.obstacles.choose_faces(p, target, cfg.perception_radius, self._kept_faces())
        z = np.concatenate([x - (self._memory[:6] if previous is None else previous), p])
        return progress, faces, reference, self._qp(z, reference.reshape(-1), faces)

    def _prepare_avoiding(
        self,
        p: FloatArray,
        x: FloatArray,
        previous: FloatArray | None = None,
        braking_box: AccelerationBox | None = None,
        stage: StageObstacles | None = None,
    ) -> AvoidingStep:
        """The readable twin of the compiled :func:`step_kernel.prepare_avoiding_step`
        (separating and corridor modes), from the position ``p`` and state ``x = [p; v]``,
        without changing state; ``stage`` the stage obstacles (``guidance.moving``)."""
        cfg, mission, N = self.config, self.mission, self._N
        hover = False
        if self._timed:
            timed = self._timed_progress(p)
            progress, hover, mission = timed.state, timed.holding, self._timed_mission(timed)
        else:
            progress = advance_target(self._progress, p, mission)
        corridor = self.mode is AvoidanceMode.CORRIDOR
        leg = active_corridor(self._leg, progress.target, p, self.corridors) if corridor else 0
        z = np.concatenate([x - (self._memory[:6] if previous is None else previous), p])
        points = shifted_plan(self._plan if self._has_plan else None, self.model.F @ z)
        reach = 0.0 if corridor else perception_reach(cfg.perception_radius, p, points)
        perceived = perceive_along(self.obstacles, p, points, reach)
        selected = nearest_obstacles(perceived, cfg.max_obstacles)
        moving_perceived: list[tuple[int, float]] = []
        if stage is not None and len(stage) and not corridor:
            moving_perceived = perceive_stage_obstacles(stage, p, points, cfg.perception_radius)
        moving = nearest_obstacles(moving_perceived, cfg.max_moving_obstacles)
        normals: FloatArray | None = None
        offsets: FloatArray | None = None
        if selected or moving:
            normals, offsets = _stage_slots(
                separating_halfspaces(self.obstacles, selected, points, self._face_margin, p),
                stage_halfspaces(
                    stage, moving, points, self._face_margin, p, self.acceleration_box, cfg.period
                )
                if stage is not None
                else (np.zeros((N, 0, 3)), np.zeros((N, 0))),
            )
        elif corridor and cfg.perception_radius > 0.0:
            normals, offsets = corridor_halfspaces(self.corridors[leg], N, self._face_margin)
        seen = [self.obstacles.obstacles[i] for i, _ in perceived]
        aim = progress.target
        if not corridor and not (progress.finished or hover):
            aim = reference_aim(p, progress.target, mission, seen)
        runs = (math.inf, math.inf)
        if moving_perceived and stage is not None:
            runs = stage_braking_runs(
                stage, [i for i, _ in moving_perceived], p, mission.waypoints[aim], x[3:]
            )
        limits = braking_limits(
            self.mode,
            p,
            x[3:],
            progress.target,
            mission,
            self.braking_box if braking_box is None else braking_box,
            cfg.braking_fraction,
            self._face_margin + BRAKING_BUFFER,
            obstacles=seen,
            corridor=self.corridors[leg] if corridor and cfg.perception_radius > 0.0 else None,
            aim=aim,
            moving_runs=runs,
        )
        reference, speed = braking_reference(
            p,
            mission.waypoints[aim],
            mission.speed,
            cfg.period,
            N,
            progress.finished or hover,
            limits,
        )
        qp = dataclasses.replace(
            self._qp(z, reference.reshape(-1), ()),
            env_lower=self._env_lower + self._face_margin,
            env_upper=self._env_upper - self._face_margin,
            stage_normals=normals,
            stage_offsets=offsets,
        )
        return AvoidingStep(
            progress,
            leg,
            selected,
            dict(perceived),
            reference,
            speed,
            limits,
            qp,
            moving,
            dict(moving_perceived),
        )

    def build_qp(
        self,
        position: ArrayLike,
        velocity: ArrayLike,
        disturbance: ArrayLike | None = None,
        stage_obstacles: StageObstacles | None = None,
    ) -> GuidanceQP:
        """The QP the next :meth:`step` would solve, without changing any state."""
        if stage_obstacles is not None and len(stage_obstacles):
            self._refuse_stage_obstacles()
        p = np.asarray(position, dtype=float)
        x = np.concatenate([p, np.asarray(velocity, dtype=float)])
        previous, brake = None, None
        if disturbance is not None:
            previous, brake = self.disturbed_memory(p, x[3:], _disturbance(disturbance))
        if self.mode is AvoidanceMode.FACE:
            return self._prepare(p, x, previous)[3]
        return self._prepare_avoiding(p, x, previous, brake, stage_obstacles).qp

    # --- offset-free MPC (docs/method.md §13.4) -------------------------------------------

    def disturbed_memory(
        self, p: FloatArray, v: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, AccelerationBox]:
        """The previous state ``x~_{k-1} = A^-1 (x_k - B (u_{k-1} + d))`` (6,) that makes the
        incremental model's free response the model's own under ``u_{k-1} + d`` (eq. 13.7),
        and the braking box shifted by ``d`` (eq. 13.8), for the estimate ``x_k = [p; v]``
        and the disturbance acceleration ``d`` [m/s^2] (3,)."""
        T = self.config.period
        w = self._memory[6:] + d
        previous = np.concatenate([p - T * v + 0.5 * T * T * w, v - T * w])
        return previous, self.acceleration_box.shifted(d)

    def _use_disturbance(self, p: FloatArray, v: FloatArray, disturbance: ArrayLike | None) -> None:
        """Hand the compiled step the disturbed previous state and braking box (eq. 13.7,
        13.8), or (without a disturbance, after one was given) the configured braking box
        back. ``braking_box`` stays the configured box: the readable twin takes the
        shifted one from :meth:`disturbed_memory`."""
        limits = self._avoid_limits
        if disturbance is None:
            if self._disturbed:
                brake = self.braking_box
                limits[4], limits[5], limits[6] = brake.rows_lower, brake.rows_upper, brake.apex
                self._disturbed = False
            return
        d = _disturbance(disturbance)
        T = self.config.period
        memory = self._memory
        w = memory[6:] + d
        memory[:3] = p - T * v + (0.5 * T * T) * w
        memory[3:6] = v - T * w
        box = self.acceleration_box
        np.add(box.rows_lower, d, out=limits[4])
        np.add(box.rows_upper, d, out=limits[5])
        np.add(box.apex, d, out=limits[6])
        self._disturbed = True

    def _choices(self, n_perceived: int) -> tuple[FaceChoice, ...]:
        rows = self._perceived[:n_perceived].tolist()
        distances = self._distances[:n_perceived].tolist()
        return tuple(
            [
                FaceChoice(row[0], row[1], _RULES[row[2]], d)  # obstacle, face, rule, distance
                for row, d in zip(rows, distances, strict=True)
            ]
        )

    def _general_faces(self, n_perceived: int) -> tuple[object, FloatArray]:
        """Key and unit normals (n_g, 3) of the chosen faces that have rows of their own."""
        rows = self._perceived[:n_perceived]
        general = rows[rows[:, 3] == 1]
        key = tuple((o, f) for o, f in general[:, :2].tolist())
        return key, self._normals[self._starts[general[:, 0]] + general[:, 1]]

    def step(
        self,
        position: ArrayLike,
        velocity: ArrayLike,
        disturbance: ArrayLike | None = None,
        stage_obstacles: StageObstacles | None = None,
    ) -> ControlOutput:
        """One sample of the law from the measured position [m] and velocity [m/s] (3,).

        ``disturbance``: an estimate of the disturbance acceleration ``d`` [m/s^2] (3,)
        (offset-free MPC, docs/method.md §13.4): the prediction starts from the model under
        ``u_{k-1} + d`` instead of the last measured increment, and the braking reference
        plans with the acceleration box shifted by ``d`` (in place of
        ``known_disturbance``). ``None``: the law as without one.

        ``stage_obstacles``: shapes whose translation is known at every predicted stage
        (moving obstacles, other vehicles; ``guidance.moving``): in ``separating`` mode the
        nearest ``max_moving_obstacles`` perceived get per-stage rows against their pose at
        each stage and brake the reference at their predicted path. ``None`` or no shapes:
        the law as without them, bit for bit. The ``face`` and ``corridor`` modes refuse
        shapes (ConfigError), as do offsets not covering the horizon.

        The measured state is checked first: a position or velocity that is not a finite
        3-vector, or beyond any flight (``|position| > MAX_MEASURED_POSITION_M`` = 1e6 m or
        ``|velocity| > MAX_MEASURED_SPEED_MPS`` = 1e3 m/s on some axis), raises ConfigError
        naming the measured state, and leaves the controller as it was (a caller may skip
        the sample, or command its own failsafe). There is no silent fallback for it: the
        braking fallback itself needs a finite velocity, and a sensor fault is the caller's
        to see. Any state within those bounds, inside the environment or not, gets a finite
        command (method.md §10.3).
        """
        started = time.perf_counter()
        self._lean = None
        p, v = _measured_state(position, velocity)
        if (
            disturbance is None
            and stage_obstacles is None
            and self._compiled is not None
            and self.mode is AvoidanceMode.FACE
            and not self._timed
            and not self._disturbed
        ):
            return self._step_face_call(p, v, started)  # the state is checked inside
        px, py, pz = p.tolist()
        vx, vy, vz = v.tolist()
        lp, lv = MAX_MEASURED_POSITION_M, MAX_MEASURED_SPEED_MPS
        # `not (... <= ...)` is also true for NaN, unlike `... > ...`.
        if not (
            abs(px) <= lp
            and abs(py) <= lp
            and abs(pz) <= lp
            and abs(vx) <= lv
            and abs(vy) <= lv
            and abs(vz) <= lv
        ):
            _refuse_measured_state(p, v)
        if stage_obstacles is not None and len(stage_obstacles):
            self._refuse_stage_obstacles()
        self._use_disturbance(p, v, disturbance)
        if self._compiled is not None:
            return self._step_compiled(p, v, started, stage_obstacles)
        if self.mode is not AvoidanceMode.FACE:
            return self._step_avoiding(p, v, started, stage_obstacles)
        reference = np.empty((self._N, 3))
        waypoints = self._waypoints
        if self._timed:
            timed = self._before_kernel(p)
            waypoints = self._waypoints[: timed.stop + 1]
        n_perceived, n_general, crossing = prepare_step(p, v, waypoints, reference, self._face_step)
        progress, holding = self._progress_after_kernel(timed if self._timed else None)
        self._faces = faces = self._choices(n_perceived) if n_perceived else ()
        self._pending_faces = -1
        key, normals = self._general_faces(n_perceived) if n_general else ((), self._no_faces[0])
        upper, lower = self._bound_views[n_general]
        solution = self._solver.solve_rows(self._linear, upper, lower, key, normals, crossing)
        fallback = solution.status is SolveStatus.FAILED
        command, predicted = self._command(p, v, solution.dU, fallback)
        if solution.status is SolveStatus.SOFTENED:
            solution = self._face_slacks(solution, predicted, faces)
        self._steps += 1
        diagnostics = StepDiagnostics(
            progress.target,
            progress.finished,
            faces,
            solution,
            fallback,
            reference,
            predicted,
            time.perf_counter() - started,  # step_time_s
        )
        if holding:
            diagnostics = dataclasses.replace(diagnostics, holding=True)
        return ControlOutput(command, diagnostics)

    def _step_compiled(
        self, p: FloatArray, v: FloatArray, started: float, stage: StageObstacles | None
    ) -> ControlOutput:
        """One step in one compiled call (``compiled_step``), any mode; the readable
        ``step`` / ``_step_avoiding`` give the same outputs."""
        compiled = self._compiled
        assert compiled is not None
        N = self._N
        reference = np.empty((N, 3))
        outputs = (np.empty((N, 3)), np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3)))
        waypoints = self._waypoints
        face = self.mode is AvoidanceMode.FACE
        moving = None if face else self._stage_record(stage)
        if self._timed:
            timed = self._before_kernel(p)
            waypoints = self._waypoints[: timed.stop + 1]
        arrays, command_arrays = compiled.arrays, self._command_arrays
        if face:
            code = compiled_step.face_step(
                p, v, waypoints, reference, self._face_step, arrays, command_arrays, outputs
            )
        else:
            code = compiled_step.avoiding_step(
                p, v, waypoints, reference, self._avoiding_step, moving, arrays, command_arrays,
                outputs,
            )  # fmt: skip
        while code != compiled_step.DONE:  # a new key: set its workspace up (rare)
            self._set_up_compiled(code)
            resume = compiled_step.face_resume if face else compiled_step.avoiding_resume
            record = self._face_step if face else self._avoiding_step
            code = resume(code, p, v, record, arrays, command_arrays, outputs)
        counts = compiled.counts.tolist()
        progress, holding = self._progress_after_kernel(timed if self._timed else None)
        solution = compiled.solution()
        out = compiled.outputs
        predicted, acceleration, thrust_vector, tilt_axis, attitude = outputs
        command = ThrustCommand(
            acceleration,
            thrust_vector,
            float(out[compiled_step.THRUST]),
            float(out[compiled_step.TILT]),
            tilt_axis,
            self._heading,
            attitude,
        )
        self._steps += 1
        if face:
            n_perceived = counts[compiled_step.N_PERCEIVED]
            return self._face_output(
                command, solution, reference, predicted, n_perceived, holding, started
            )
        self._leg = leg = int(self._codes[LEG])
        self._n_perceived = counts[compiled_step.N_PERCEIVED]
        self._n_moving_perceived = counts[compiled_step.N_MOVING_PERCEIVED]
        self._has_plan = True
        n_selected, n_moving = counts[compiled_step.N_SELECTED], counts[compiled_step.N_MOVING]
        diagnostics = self._avoiding_diagnostics(
            progress, solution, reference, predicted, started, (n_selected, n_moving, leg), holding
        )
        return ControlOutput(command, diagnostics)

    def step_into(self, position: FloatArray, velocity: FloatArray, command: FloatArray) -> None:
        """The lean step: :meth:`step` ``(position, velocity)`` writing the command into
        ``command`` (``compiled_step.COMMAND_SIZE`` = 21 floats: ``ThrustCommand``'s fields
        in order, acceleration (3), thrust vector (3), thrust, tilt, tilt axis (3), heading,
        attitude row by row (9); slots ``compiled_step.ACCELERATION`` etc.), with no
        diagnostics built: :meth:`last_diagnostics` builds them on demand. The same
        commands and controller state as :meth:`step`, bit for bit, and the same
        ConfigError for a refused measured state.

        A plain face-mode step (compiled solve, untimed mission, no disturbance estimate)
        is one compiled call and a few hundred nanoseconds of Python, the step a vehicle's
        own loop would make (``waypoint-mpc bench``: ``lean_step_ratio_median``); any
        other step goes through :meth:`step` and packs its command.
        """
        started = time.perf_counter()
        if not (
            isinstance(command, np.ndarray)
            and command.shape == (compiled_step.COMMAND_SIZE,)
            and command.dtype == np.float64
            and command.flags.writeable
        ):
            raise ConfigError(
                "command",
                (np.shape(command), str(getattr(command, "dtype", type(command).__name__))),
                f"must be a writable float64 array of {compiled_step.COMMAND_SIZE} values",
            )
        if not (
            self._compiled is not None
            and self.mode is AvoidanceMode.FACE
            and not self._timed
            and not self._disturbed
        ):
            out = self.step(position, velocity)
            c = out.command
            command[:] = np.concatenate(
                [c.acceleration, c.thrust_vector, [c.thrust, c.tilt], c.tilt_axis, [c.heading],
                 c.attitude.reshape(-1)]
            )  # fmt: skip
            self._lean = out.diagnostics
            return
        p, v = _measured_state(position, velocity)
        call = self._loaded_face_call(p, v)
        buffers = call.buffers
        code = compiled_step.face_call_into(call.record, self._heading, command)
        if code != compiled_step.DONE:
            self._finish_face_call(code, p, v, buffers)
            compiled_step.pack_command(call.record, self._heading, command)
        self._progress_after_kernel(None)
        self._steps += 1
        self._pending_faces = int(self._compiled.counts[compiled_step.N_PERCEIVED])
        self._lean = time.perf_counter() - started

    def last_diagnostics(self) -> StepDiagnostics:
        """The diagnostics of the last :meth:`step_into` (as :meth:`step` would have given
        them; built now, from buffers the next step overwrites), or ConfigError before
        one."""
        lean = self._lean
        if lean is None:
            raise ConfigError(
                "last_diagnostics", None, "no step_into since the controller was reset"
            )
        if isinstance(lean, StepDiagnostics):
            return lean
        compiled, call = self._compiled, self._call
        assert compiled is not None and call is not None
        buffers = call.buffers
        faces = self._kept_faces()
        solution = compiled.solution()
        predicted = buffers[3].copy()
        if solution.status is SolveStatus.SOFTENED:
            solution = self._face_slacks(solution, predicted, faces)
        return StepDiagnostics(
            self._progress.target, self._progress.finished, faces, solution,
            solution.status is SolveStatus.FAILED, buffers[2].copy(), predicted, lean,
        )  # fmt: skip

    def _kept_faces(self) -> tuple[FaceChoice, ...]:
        """The faces of the last step (after a :meth:`step_into`, built now)."""
        n_perceived = self._pending_faces
        if n_perceived >= 0:
            self._faces = self._choices(n_perceived) if n_perceived else ()
            self._pending_faces = -1
        return self._faces

    def _finish_face_call(
        self, code: int, p: FloatArray, v: FloatArray, buffers: tuple[FloatArray, ...]
    ) -> None:
        """A face call that stopped: refused (ConfigError), or set up its workspaces and
        resume until done."""
        if code == compiled_step.REFUSED:
            _refuse_measured_state(p, v)
        compiled = self._compiled
        assert compiled is not None
        while code != compiled_step.DONE:  # a new key: set its workspace up (rare)
            self._set_up_compiled(code)
            code = compiled_step.face_resume(
                code, buffers[0], buffers[1], self._face_step, compiled.arrays,
                self._command_arrays, (buffers[3], buffers[4], buffers[5], buffers[6], buffers[7]),
            )  # fmt: skip

    def _step_face_call(self, p: FloatArray, v: FloatArray, started: float) -> ControlOutput:
        """A plain face-mode step (untimed mission, no disturbance estimate, no stage
        obstacles) in one compiled call on one record (``compiled_step.face_call``), the
        measured state checked inside: the same outputs as :meth:`_step_compiled`, ~10 us
        less Python a step."""
        call = self._loaded_face_call(p, v)
        buffers = call.buffers
        code = compiled_step.face_call(call.record)
        if code != compiled_step.DONE:
            self._finish_face_call(code, p, v, buffers)
        compiled = self._compiled
        assert compiled is not None
        self._progress_after_kernel(None)
        # Fresh copies: the record's buffers are overwritten by the next step.
        reference, predicted, acceleration, thrust_vector, tilt_axis, attitude = (
            buffers[2].copy(),
            buffers[3].copy(),
            buffers[4].copy(),
            buffers[5].copy(),
            buffers[6].copy(),
            buffers[7].copy(),
        )
        out = compiled.outputs.tolist()
        command = ThrustCommand(
            acceleration,
            thrust_vector,
            out[compiled_step.THRUST],
            out[compiled_step.TILT],
            tilt_axis,
            self._heading,
            attitude,
        )
        self._steps += 1
        n_perceived = int(compiled.counts[compiled_step.N_PERCEIVED])
        return self._face_output(
            command, compiled.solution(), reference, predicted, n_perceived, False, started
        )

    def _loaded_face_call(self, p: FloatArray, v: FloatArray) -> _FaceCall:
        """The face call's record (built at the first plain step) with this measured state."""
        call = self._call
        if call is None:
            call = self._call = self._face_call()
        call.buffers[0][:] = p
        call.buffers[1][:] = v
        return call

    def _face_call(self) -> _FaceCall:
        """The record of :meth:`_step_face_call` on this controller's records and buffers."""
        compiled = self._compiled
        assert compiled is not None
        N = self._N
        buffers = (
            np.zeros(3),  # position
            np.zeros(3),  # velocity
            np.zeros((N, 3)),  # reference
            np.zeros((N, 3)),  # predicted
            np.zeros(3),  # acceleration
            np.zeros(3),  # thrust vector
            np.zeros(3),  # tilt axis
            np.zeros((3, 3)),  # attitude
        )
        record = compiled_step.make_face_call(
            self._face_step,
            compiled.arrays,
            self._command_arrays,
            buffers[0],
            buffers[1],
            self._waypoints,
            *buffers[2:],
            np.array([MAX_MEASURED_POSITION_M, MAX_MEASURED_SPEED_MPS]),
        )
        return _FaceCall(record, buffers)

    def _face_output(
        self,
        command: ThrustCommand,
        solution: QPSolution,
        reference: FloatArray,
        predicted: FloatArray,
        n_perceived: int,
        holding: bool,
        started: float,
    ) -> ControlOutput:
        """A compiled face-mode step's faces, diagnostics and output."""
        self._faces = faces = self._choices(n_perceived) if n_perceived else ()
        self._pending_faces = -1
        if solution.status is SolveStatus.SOFTENED:
            solution = self._face_slacks(solution, predicted, faces)
        diagnostics = StepDiagnostics(
            self._progress.target, self._progress.finished, faces, solution,
            solution.status is SolveStatus.FAILED, reference, predicted,
            time.perf_counter() - started,
        )  # fmt: skip
        if holding:
            diagnostics = dataclasses.replace(diagnostics, holding=True)
        return ControlOutput(command, diagnostics)

    def _set_up_compiled(self, code: int) -> None:
        """The workspace a compiled step asked for, from this step's rows."""
        compiled = self._compiled
        assert compiled is not None
        counts = compiled.counts
        if self.mode is AvoidanceMode.FACE:
            n_general = int(counts[compiled_step.N_GENERAL])
            normals = (
                self._general_faces(int(counts[compiled_step.N_PERCEIVED]))[1]
                if n_general
                else self._no_faces[0]
            )
            upper, lower = self._bound_views[n_general]
            compiled.set_up(code, self._linear, upper, lower, normals)
            return
        n_rows = int(counts[compiled_step.N_ROWS])
        if self.mode is AvoidanceMode.SEPARATING:
            rows = self._rows[:n_rows]
        elif n_rows:
            rows = self._corridor_rows[int(self._codes[LEG])]
        else:
            rows = self._no_rows
        upper, lower = self._views(n_rows)
        compiled.set_up(code, self._linear_w, upper, lower, rows)

    def _refuse_stage_obstacles(self) -> None:
        """Stage obstacles are a ``separating`` mode facility (``guidance.moving``)."""
        if self.mode is not AvoidanceMode.SEPARATING:
            raise ConfigError(
                "stage_obstacles",
                self.mode.value,
                "moving (per-stage) obstacles need controller.avoidance: separating; the "
                "face rule's single face and a corridor have no per-stage pose",
            )

    def _command(
        self, p: FloatArray, v: FloatArray, dU: FloatArray, fallback: bool
    ) -> tuple[ThrustCommand, FloatArray]:
        """Apply the first increment (or the braking fallback) and turn it into the thrust
        and attitude command (docs/method.md §6, §7), with the predicted positions (N, 3) [m]; the
        compiled ``finish_step`` fills buffers allocated here."""
        predicted = np.empty((self._N, 3))
        acceleration = np.empty(3)
        thrust_vector = np.empty(3)
        tilt_axis = np.empty(3)
        attitude = np.empty((3, 3))
        thrust, tilt = finish_step(
            p,
            v,
            dU,
            fallback,
            self._command_arrays,
            predicted,
            acceleration,
            thrust_vector,
            tilt_axis,
            attitude,
        )
        # Positional arguments, in field order: keywords cost ~0.3 us per object here.
        command = ThrustCommand(
            acceleration, thrust_vector, thrust, tilt, tilt_axis, self._heading, attitude
        )
        return command, predicted

    def _face_slacks(
        self, solution: QPSolution, predicted: FloatArray, faces: tuple[FaceChoice, ...]
    ) -> QPSolution:
        """Face mode: each kind's largest violation [m] by the softened plan ``predicted``."""
        lower, upper = self._env_lower, self._env_upper
        ground = float(np.max(lower[2] - predicted[:, 2], initial=0.0))
        below = np.max(lower[:2] - predicted[:, :2], initial=0.0)
        walls = float(max(below, np.max(predicted - upper, initial=0.0)))
        obstacles = 0.0
        for c in faces:
            n = self.obstacles.face_normal(c)
            offset = self.obstacles.face_offset(c) + self._face_margin
            obstacles = max(obstacles, float(np.max(offset - predicted @ n, initial=0.0)))
        return dataclasses.replace(
            solution, slack_obstacles_m=obstacles, slack_ground_m=ground, slack_walls_m=walls
        )

    def _step_avoiding(
        self, p: FloatArray, v: FloatArray, started: float, stage: StageObstacles | None = None
    ) -> ControlOutput:
        """One step of the separating or corridor mode (``prepare_avoiding_step``)."""
        reference = np.empty((self._N, 3))
        waypoints = self._waypoints
        moving = self._stage_record(stage)
        if self._timed:
            timed = self._before_kernel(p)
            waypoints = self._waypoints[: timed.stop + 1]
        n_selected, n_rows, changed, self._n_perceived, n_moving, self._n_moving_perceived = (
            prepare_avoiding_step(p, v, waypoints, reference, self._avoiding_step, moving)
        )
        progress, holding = self._progress_after_kernel(timed if self._timed else None)
        leg = int(self._codes[LEG])
        self._leg = leg
        rows: FloatArray
        if self.mode is AvoidanceMode.SEPARATING:
            if changed:
                self._rows_id += 1
            key: int = n_rows
            view = self._row_views.get(n_rows)
            if view is None:
                view = self._row_views[n_rows] = self._rows[:n_rows]
            rows = view
            rows_id: object = self._rows_id
        elif n_rows:
            key, rows, rows_id = -1 - leg, self._corridor_rows[leg], leg
        else:
            key, rows, rows_id = 0, self._no_rows, None
        upper, lower = self._views(n_rows)
        solver = self._solver
        assert isinstance(solver, PrioritySoftenedSolver)
        solution = solver.solve_rows(self._linear_w, upper, lower, key, rows, rows_id)
        fallback = solution.status is SolveStatus.FAILED
        command, predicted = self._command(p, v, solution.dU, fallback)
        self._plan[:] = predicted
        self._has_plan = True
        self._codes[HAS_PLAN] = 1
        diagnostics = self._avoiding_diagnostics(
            progress, solution, reference, predicted, started, (n_selected, n_moving, leg), holding
        )
        self._steps += 1
        return ControlOutput(command, diagnostics)

    def _avoiding_diagnostics(
        self,
        progress: TargetState,
        solution: QPSolution,
        reference: FloatArray,
        predicted: FloatArray,
        started: float,
        counts: tuple[int, int, int],
        holding: bool,
    ) -> StepDiagnostics:
        """A separating or corridor step's diagnostics (``counts``: the obstacles and stage
        obstacles with rows, the leg)."""
        n_selected, n_moving, leg = counts
        obstacles = tuple(self._selected[:n_selected].tolist()) if n_selected else ()
        moving_selected = tuple(self._moving.selected[:n_moving].tolist()) if n_moving else ()
        return StepDiagnostics(
            progress.target,
            progress.finished,
            (),  # faces
            solution,
            solution.status is SolveStatus.FAILED,  # fallback
            reference,
            predicted,
            time.perf_counter() - started,  # step_time_s
            obstacles,
            leg if self.mode is AvoidanceMode.CORRIDOR else -1,
            float(self._speeds[0]),
            holding,
            moving_selected,
        )


class _FaceCall(NamedTuple):
    """A controller's ``compiled_step.FaceCall`` record and the buffers it holds: position,
    velocity, reference, predicted, acceleration, thrust vector, tilt axis, attitude."""

    record: Any
    buffers: tuple[FloatArray, ...]


def _measured_state(position: ArrayLike, velocity: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The measured state as fresh writable float64 3-vectors, or ConfigError."""
    try:
        # Fresh writable copies: numba compiles one specialisation of each step kernel
        # per read-only/writable combination of p and v (~10-15 s each); a copy keeps it
        # to one, whatever arrays the caller holds (a frozen state's, a test's).
        p = np.array(position, dtype=np.float64, order="C")
        v = np.array(velocity, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            "measured state", (position, velocity), f"must be numbers: {exc}"
        ) from None
    if p.shape != (3,) or v.shape != (3,):
        raise ConfigError(
            "measured state", (p.shape, v.shape), "position and velocity must be 3-vectors"
        )
    return p, v


def _refuse_measured_state(p: FloatArray, v: FloatArray) -> None:
    """The ConfigError of a measured state beyond any flight (``GuidanceController.step``)."""
    lp, lv = MAX_MEASURED_POSITION_M, MAX_MEASURED_SPEED_MPS
    raise ConfigError(
        "measured state",
        {"position": p.tolist(), "velocity": v.tolist()},
        f"must be finite, with |position| <= {lp:g} m and |velocity| <= {lv:g} m/s "
        "on every axis (a sensor fault?); the controller was left unchanged",
    )


class _MovingBuffers(NamedTuple):
    """A controller's stage-obstacle record and the arrays it holds (``_moving_arrays``)."""

    shapes: tuple[Polytope, ...]
    record: Any
    poses: FloatArray
    perceived: NDArray[np.int64]
    distances: FloatArray
    selected: NDArray[np.int64]


def obstacle_record(obstacles: ObstacleSet) -> tuple[Any, FloatArray, NDArray[np.int64], Any]:
    """The ``kernel_state.ObstacleArrays`` record of ``obstacles`` and three of its arrays
    (face normals, face starts, face axis codes), private contiguous copies."""
    normals = own(obstacles.normals)
    starts = own(obstacles.face_starts, np.int64)
    face_axis = face_axis_codes(normals)
    # A ball about each obstacle's centre holding its vertices (a quick distance bound).
    spheres = np.zeros((len(obstacles), 4))
    if len(obstacles):
        spheres[:, :3] = obstacles.centres
        owner = np.repeat(np.arange(len(obstacles)), np.diff(obstacles.vertex_starts))
        spread = np.linalg.norm(obstacles.vertices - obstacles.centres[owner], axis=1)
        radius = np.maximum.reduceat(spread, obstacles.vertex_starts[:-1])
        spheres[:, 3] = radius * (1 + 1e-9) + 1e-9
    record = make_obstacle_arrays(
        normals,
        own(obstacles.offsets),
        starts,
        # Box corners where is_box (the closed-form distance), else the bounding box.
        own(np.stack([obstacles.lower, obstacles.upper], axis=1).reshape(-1, 2, 3)),
        own(obstacles.is_box, np.bool_),
        face_axis,
        own(obstacles.centres),
        own(spheres),
    )
    return record, normals, starts, face_axis


def _disturbance(value: ArrayLike) -> FloatArray:
    """A disturbance acceleration estimate as a finite (3,) [m/s^2], or ConfigError."""
    try:
        d = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        d = np.full(1, np.nan)
    if d.shape == (3,):
        dx, dy, dz = d.tolist()
        if abs(dx) <= 1e3 and abs(dy) <= 1e3 and abs(dz) <= 1e3:  # False for NaN too
            return d
    raise ConfigError(
        "disturbance estimate",
        value,
        "must be 3 finite numbers [m/s^2], |d| <= 1e3 on every axis",
    )


@dataclass(frozen=True, slots=True, eq=False)
class AvoidingStep:
    """What the readable twin of a separating or corridor step decided (for tests).

    Attributes:
        progress: target and finished after switching.
        corridor: the active corridor's leg (corridor mode; 0 otherwise).
        obstacles: the obstacles given separating rows (index order).
        distances: every perceived obstacle's exact distance [m] by index.
        reference: the braking reference (N, 3) [m].
        speed_limit: its first stage's speed [m/s].
        limits: the braking rule's limits.
        qp: the QP (stage rows in ``stage_normals``, ``stage_offsets``).
        moving: the stage obstacles given rows (index order).
        moving_distances: every perceived stage obstacle's distance [m] by index.
    """

    progress: TargetState
    corridor: int
    obstacles: tuple[int, ...]
    distances: dict[int, float]
    reference: FloatArray
    speed_limit: float
    limits: Any
    qp: GuidanceQP
    moving: tuple[int, ...] = ()
    moving_distances: dict[int, float] = field(default_factory=dict)


def _stage_slots(
    static: tuple[FloatArray, FloatArray], moving: tuple[FloatArray, FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """The stage rows of static and stage obstacles in the kernel's slot order: own
    half-spaces (static, then moving), then the previous stage's (static, then moving)."""
    (sn, so), (mn, mo) = static, moving
    ks, km = sn.shape[1] // 2, mn.shape[1] // 2
    normals = np.concatenate([sn[:, :ks], mn[:, :km], sn[:, ks:], mn[:, km:]], axis=1)
    offsets = np.concatenate([so[:, :ks], mo[:, :km], so[:, ks:], mo[:, km:]], axis=1)
    return normals, offsets
