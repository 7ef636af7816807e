"""Shared fixtures: recorded QPs from real closed-loop runs, a second QP solver, and one
real local Dask cluster for the session."""

from __future__ import annotations

import os

# One BLAS thread per process, set before numpy loads (here, then inherited by the xdist
# workers and by every process a test starts): the suite runs one worker per core, so
# OpenBLAS's own threads only contend for the same cores, and busy-wait doing it (a
# 200x200 solve took 5 ms instead of 1 ms on two loaded cores; the Clarabel cross-checks'
# KKT solves four times their single-thread CPU). Dask's workers do the same by default.
for _blas_threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_blas_threads, "1")

import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import RunOutcome, run_scenario
from waypoint_mpc.experiments.sweeps.executors import (
    Executor,
    open_executor,
    reusing_local_cluster,
)
from waypoint_mpc.guidance.controller import StepDiagnostics
from waypoint_mpc.guidance.qp import GuidanceQP
from waypoint_mpc.scenarios.loading import load_scenario

REQUIRED_KEYS = {
    "collided",
    "waypoints_reached",
    "waypoints_total",
    "mission_time_s",
    "min_clearance_m",
    "max_penetration_m",
    "softened_steps",
    "fallback_steps",
    "step_us_median",
    "step_us_p99",
}
"""Keys every ``summary.json`` must hold (the core issue's list)."""

SHORT_SCENARIO_YAML = """\
name: short
plant: point-mass
controller: {avoidance: face}
planning: {enabled: false}
mission:
  speed: 3.0
  detection_radius: 0.5
  waypoints: [[0, 0, 1], [4, 0, 1], [4, 4, 1]]
environment: {min: [-5, -5, -5], max: [10, 10, 10]}
obstacles:
  - name: post
    box: {min: [1.5, 1.0, 0], max: [2.5, 2.0, 3]}
disturbance: {force: [0.05, 0, 0]}
simulation: {max_time: 20}
"""
"""A short point-mass mission past one post, flown with the study's method (the face rule,
waypoints as given): flies in a fraction of a second. ``PLANNED_SCENARIO_YAML`` is the
same mission with the defaults of a new file: a planned route and separating constraints
(with the study's thrust box, whose braking sizes the route's clearance)."""

PLANNED_SCENARIO_YAML = SHORT_SCENARIO_YAML.replace("name: short", "name: planned").replace(
    "controller: {avoidance: face}\nplanning: {enabled: false}\n",
    # The study's box: its 1 m/s^2 sizes a clearance that puts via-points round the post.
    "controller: {thrust: {min: [-1, -1, 2], max: [1, 1, 19.81]}}\n",
)


@pytest.fixture(scope="session")
def outcome(tmp_path_factory: pytest.TempPathFactory) -> RunOutcome:
    """The short scenario flown once on the point mass (a frozen result tests only read)."""
    path = tmp_path_factory.mktemp("scenario") / "short.yaml"
    path.write_text(SHORT_SCENARIO_YAML)
    return run_scenario(load_scenario(str(path)))


@pytest.fixture(scope="session")
def planned_outcome(tmp_path_factory: pytest.TempPathFactory) -> RunOutcome:
    """The short mission with planning and separating constraints (the defaults)."""
    path = tmp_path_factory.mktemp("scenario") / "planned.yaml"
    path.write_text(PLANNED_SCENARIO_YAML)
    return run_scenario(load_scenario(str(path)))


def pytest_sessionstart(session: pytest.Session) -> None:
    """On an empty numba cache (a fresh clone, as CI has), compile the kernels once, in two
    processes at once, before any test or xdist worker starts (tests/kernel_warmup.py)."""
    import kernel_warmup

    if hasattr(session.config, "workerinput") or not kernel_warmup.cache_is_empty():
        return  # an xdist worker (the controller did it), or kernels already cached
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line("numba's cache is empty: compiling the kernels first (~1 min)")
    for process in kernel_warmup.start_all():
        process.wait()  # a failure shows again in the tests that use those kernels


CLUSTER_WORKERS = 2
"""Worker processes of the session's local cluster: what the commands start by default on
a 2-core machine, and what the tests ask for with ``workers=2``."""


@pytest.fixture(scope="session")
def local_cluster() -> Iterator[Executor]:
    """A local Dask cluster started as every command starts one (``open_executor``: a
    scheduler and 2 worker processes on localhost, warmed up), once per test session. The
    tests that start, stop or interrupt a cluster start their own; the others borrow this
    one (``reused_cluster``) instead of paying 5-10 s of start-up each."""
    with open_executor(workers=CLUSTER_WORKERS) as executor:
        yield executor


@pytest.fixture
def reused_cluster(local_cluster: Executor) -> Iterator[Executor]:
    """Within the test, every call that would start a local cluster of 2 workers
    (``reproduce``, ``campaign``, ``sweep``, in-process) flies on ``local_cluster``."""
    with reusing_local_cluster(local_cluster, CLUSTER_WORKERS):
        yield local_cluster


@dataclass
class RecordedStep:
    qp: GuidanceQP
    diagnostics: StepDiagnostics


def record_run(name: str, overrides: list[str], max_steps: int = 10_000) -> list[RecordedStep]:
    """Fly a built-in scenario on the point mass, keeping each step's QP and answer."""
    scenario = load_scenario(name, ["plant=point-mass", *overrides])
    controller = scenario.build_controller()
    plant = scenario.build_plant()
    start = controller.mission.waypoints[0]
    controller.reset(start, np.zeros(3))
    state = plant.initial_state(start, np.zeros(3))
    steps = []
    for k in range(max_steps):
        qp = controller.build_qp(state.position, state.velocity)
        out = controller.step(state.position, state.velocity)
        steps.append(RecordedStep(qp, out.diagnostics))
        state = plant.fly(
            state, out.command, k * controller.config.period, controller.config.period
        ).state
        if out.diagnostics.finished and np.linalg.norm(state.velocity) < 0.05:
            break
    return steps


@pytest.fixture(scope="session")
def roof_run() -> list[RecordedStep]:
    return record_run("roof-inspection", ["controller.perception_radius=1.5"])


@pytest.fixture(scope="session")
def softened_run() -> list[RecordedStep]:
    """Sequence A2 at 5 m/s with perception 0.1 m: the vehicle cannot stop before the roof."""
    return record_run("thesis-a2", ["mission.speed=5", "controller.perception_radius=0.1"])


def clarabel_solve(
    qp: GuidanceQP, softened_penalty: tuple[float, float] | None = None
) -> tuple[str, np.ndarray]:
    """Solve ``qp`` with Clarabel (interior point): the hard QP of docs/method.md §3, or, with
    ``softened_penalty = (mu, w)``, the softened one of ``solver``'s docstring built here
    independently from ``Xi`` and ``xi``. Returns (status, x)."""
    import clarabel
    from scipy import sparse

    H, b, Xi, xi = qp.H, qp.b, qp.Xi, qp.xi
    n = H.shape[0]
    if softened_penalty is None:
        P, q, A, rhs = 2.0 * H, -2.0 * b, Xi, xi
    else:
        mu, w = softened_penalty
        N = qp.model.horizon
        blocks = qp.row_blocks()
        # One slack per predicted step on every position row of that step.
        S = np.zeros((Xi.shape[0], N))
        for name in ("env_upper", "env_lower"):
            rows = blocks[name]
            for r in range(rows.start, rows.stop):
                S[r, (r - rows.start) // 3] = -1.0
        rows = blocks["obstacles"]
        n_o = qp.face_offsets.shape[0]
        for r in range(rows.start, rows.stop):
            S[r, (r - rows.start) // max(n_o, 1)] = -1.0
        A = np.vstack([np.hstack([Xi, S]), np.hstack([np.zeros((N, n)), -np.eye(N)])])
        rhs = np.concatenate([xi, np.zeros(N)])
        P = np.zeros((n + N, n + N))
        P[:n, :n] = 2.0 * H
        P[n:, n:] = w * np.eye(N)
        q = np.concatenate([-2.0 * b, np.full(N, mu)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = 1e-10
    settings.tol_gap_rel = 1e-10
    settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sparse.triu(sparse.csc_matrix(P)).tocsc(),
        q,
        sparse.csc_matrix(A),
        rhs,
        [clarabel.NonnegativeConeT(A.shape[0])],
        settings,
    )
    sol = solver.solve()
    x = np.asarray(sol.x)
    if str(sol.status) == "Solved":
        x = _polish(P, q, A, rhs, x)
    return str(sol.status), x


def _polish(
    P: np.ndarray, q: np.ndarray, A: np.ndarray, rhs: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """Refine an interior-point answer by a primal active-set loop started from the rows it
    found nearly tight: solve the KKT system of ``min 0.5 x'Px + q'x`` with the working
    rows as equalities, add violated rows, drop rows with negative multipliers. Interior
    point stops ~1e-6 from the optimum on ill-conditioned Hessians; this recovers the vertex
    exactly, independently of DAQP. Falls back to Clarabel's answer if it does not settle."""
    scale = 1.0 + np.abs(rhs)
    working = set(np.nonzero(rhs - A @ x < 1e-7 * scale)[0].tolist())
    n = P.shape[0]
    for _ in range(50):
        rows = np.array(sorted(working), dtype=int)
        Aa = A[rows]
        m = rows.size
        kkt = np.block([[P, Aa.T], [Aa, np.zeros((m, m))]])
        try:
            sol = np.linalg.solve(kkt, np.concatenate([-q, rhs[rows]]))
        except np.linalg.LinAlgError:  # dependent working rows: least squares
            sol = np.linalg.lstsq(kkt, np.concatenate([-q, rhs[rows]]), rcond=None)[0]
        refined, multipliers = sol[:n], sol[n:]
        violation = (A @ refined - rhs) / scale
        if violation.max() > 1e-10:
            working.add(int(np.argmax(violation)))
        elif m and multipliers.min() < -1e-9:
            working.discard(int(rows[np.argmin(multipliers)]))
        else:
            return refined
    return x


def wait_for_sigterm_handler(pid: int, timeout_s: float = 60.0) -> None:
    """Block until process ``pid`` has installed its own SIGTERM handler (bit 15 of
    ``SigCgt`` in /proc/PID/status): the command's signal handling is in place from then
    on, however slowly a loaded machine got it through its imports."""
    deadline = time.monotonic() + timeout_s
    bit = 1 << (signal.SIGTERM - 1)
    while time.monotonic() < deadline:
        try:
            status = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return  # gone: the caller's poll() reports it
        caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
        if int(caught.split()[1], 16) & bit:
            return
        time.sleep(0.05)
    raise AssertionError(f"process {pid} installed no SIGTERM handler in {timeout_s} s")
