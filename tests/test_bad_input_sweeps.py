"""Hostile sweeps and thin obstacles (issue 25): a spec too large is refused from its size
before anything is expanded, a scheduler that accepts and never answers is refused within
seconds, a Ctrl-C while the local workers start stays pending instead of being lost; and
the clearance of thin obstacles is exact (against shapely's distances)."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
import pytest
import yaml
from shapely.geometry import Point, Polygon
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.evaluation.analysis import _path_collisions
from waypoint_mpc.experiments.sweeps import executors
from waypoint_mpc.experiments.sweeps.plan import MAX_SWEEP_RUNS, load_plan, spec_size
from waypoint_mpc.experiments.sweeps.spec import SpecError, load_spec
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope

runner = CliRunner()

KEYS = [
    "mission.speed",
    "controller.perception_radius",
    "controller.control_weight",
    "controller.slack_penalty",
    "mission.detection_radius",
    "mission.heading_deg",
    "simulation.settle_speed",
]


def spec_file(tmp_path: Path, data: dict[str, Any]) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def invoke(*args: str) -> tuple[int, str, float]:
    started = time.perf_counter()
    result = runner.invoke(app, list(args))
    elapsed = time.perf_counter() - started
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, " ".join(result.output.split()), elapsed


# --- the size of a sweep ------------------------------------------------------------------


def test_a_grid_of_ten_million_runs_is_refused_from_its_size_at_once(tmp_path: Path) -> None:
    grid = {key: [0.5 + 0.1 * k for k in range(10)] for key in KEYS}
    spec = spec_file(tmp_path, {"base": "thesis-a2", "grid": grid})
    out = tmp_path / "sweep"
    code, output, elapsed = invoke("sweep", str(spec), "--out", str(out))
    assert code == EXIT_BAD_INPUT, output
    assert elapsed < 2.0, elapsed
    assert "10000000 runs" in output and f"at most {MAX_SWEEP_RUNS}" in output
    assert "--max-runs" in output and "10 (mission.speed)" in output
    assert not out.exists()


def test_repeats_count_towards_the_cap_across_parts(tmp_path: Path) -> None:
    data = {
        "base": "thesis-a2",
        "repeats": 3,
        "grid": {"mission.speed": [3.0, 4.0]},
        "parts": [
            {"name": "a"},
            {"name": "b", "grid": {"controller.perception_radius": [1.0, 2.0, 3.0]}, "repeats": 5},
        ],
    }
    spec = load_spec(spec_file(tmp_path, data))
    assert spec_size(spec) == 2 * 3 + 2 * 3 * 5
    with pytest.raises(SpecError, match="36 runs"):
        load_plan(tmp_path / "spec.yaml", check=False, max_runs=35)
    assert len(load_plan(tmp_path / "spec.yaml", check=False, max_runs=36).runs) == 36


def test_max_runs_overrides_the_cap_and_is_refused_out_of_range(tmp_path: Path) -> None:
    spec = spec_file(tmp_path, {"base": "thesis-a2", "grid": {"mission.speed": [3.0, 4.0, 5.0]}})
    code, output, _ = invoke("sweep", str(spec), "--max-runs", "2", "--out", str(tmp_path / "s"))
    assert code == EXIT_BAD_INPUT and "3 runs" in output and "at most 2" in output
    code, output, _ = invoke("sweep", str(spec), "--max-runs", "0")
    assert code == EXIT_BAD_INPUT and "--max-runs = 0" in output
    assert not (tmp_path / "s").exists()


# --- a scheduler that never answers -------------------------------------------------------


@pytest.fixture
def silent_server() -> Iterator[int]:
    """A TCP server on 127.0.0.1 that accepts every connection and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    held: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join(2.0)
        for conn in held:
            conn.close()
        server.close()


@pytest.mark.slow  # waits out the 5 s connection deadline
def test_a_scheduler_that_accepts_and_never_answers_is_refused_within_seconds(
    tmp_path: Path, silent_server: int
) -> None:
    spec = spec_file(tmp_path, {"base": "thesis-a2", "set": ["plant=point-mass"]})
    out = tmp_path / "sweep"
    address = f"tcp://127.0.0.1:{silent_server}"
    code, output, elapsed = invoke("sweep", str(spec), "--scheduler", address, "--out", str(out))
    assert code == EXIT_BAD_INPUT, output
    assert elapsed < executors.CONNECT_TIMEOUT_S + 8.0, elapsed
    assert address in output and "no Dask scheduler answered within 5 s" in output
    assert not out.exists()


# --- Ctrl-C while the local workers start -------------------------------------------------


def test_sigint_while_blocked_stays_pending_and_is_delivered_after() -> None:
    delivered = []
    with (
        pytest.raises(KeyboardInterrupt),
        executors._signals_held(),
        executors._sigint_blocked(),
    ):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        delivered.append("inside")  # not interrupted here
    assert delivered == ["inside"]


class _FakeCluster:
    """A LocalCluster stand-in that takes a real Ctrl-C while its workers start."""

    made: ClassVar[list[_FakeCluster]] = []

    def __init__(self, **_: Any) -> None:
        self.closed = False
        self.workers: dict[str, Any] = {}
        _FakeCluster.made.append(self)

    def scale(self, count: int) -> None:
        os.kill(os.getpid(), signal.SIGINT)  # in the spawn window
        time.sleep(0.05)

    def close(self) -> None:
        self.closed = True


def test_ctrl_c_in_the_worker_spawn_window_is_not_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing

    fake = SimpleNamespace(
        LocalCluster=_FakeCluster, Client=lambda cluster, **_: SimpleNamespace(close=lambda: None)
    )
    monkeypatch.setattr(executors, "_distributed", lambda: fake)
    workers = [SimpleNamespace(pid=-k) for k in range(1, 3)]
    calls = iter([[], workers])  # before the cluster, then its two workers
    monkeypatch.setattr(multiprocessing, "active_children", lambda: next(calls, workers))
    _FakeCluster.made.clear()
    with pytest.raises(KeyboardInterrupt), executors.open_executor(workers=2):
        pytest.fail("the Ctrl-C was lost: the sweep went on")
    assert _FakeCluster.made and _FakeCluster.made[0].closed


# --- the clearance of thin obstacles ------------------------------------------------------


def _prism(corners: np.ndarray, low: float, high: float) -> Polytope:
    k = corners.shape[0]
    return Polytope.from_vertices(
        np.vstack(
            [
                np.column_stack([corners, np.full(k, low)]),
                np.column_stack([corners, np.full(k, high)]),
            ]
        )
    )


@pytest.mark.parametrize("width", [1e-1, 1e-3, 1e-6])
def test_the_clearance_of_slivers_is_exact(width: float) -> None:
    # A turned wall (a prism) and an axis-aligned thin box, both `width` thick and 14 m
    # long; a flight past them at z = 5, inside their heights, so the 3-D distance is the
    # 2-D distance of shapely's polygon to each sample.
    angle = 0.4
    u = np.array([np.cos(angle), np.sin(angle)])
    n = np.array([-u[1], u[0]])
    start = np.array([10.0, 5.0])
    wall = np.array([start, start + 14 * u, start + 14 * u + width * n, start + width * n])
    box_lo, box_hi = np.array([40.0, 0.0, 0.0]), np.array([40.0 + width, 14.0, 10.0])
    obstacles = ObstacleSet.from_polytopes(
        [_prism(wall, 0.0, 10.0), Polytope.from_box(box_lo, box_hi)]
    )
    t = np.linspace(0.0, 1.0, 2001)
    a, b = np.array([0.0, 30.0, 5.0]), np.array([60.0, 25.0, 5.0])
    path = a + t[:, None] * (b - a)
    result = SimpleNamespace(path_positions=path, path_times=t * 30.0)
    reports, clearance = _path_collisions(result, obstacles)  # type: ignore[arg-type]
    shapes = [Polygon(wall), Polygon([(40, 0), (40 + width, 0), (40 + width, 14), (40, 14)])]
    exact = [min(shape.distance(Point(p[:2])) for p in path) for shape in shapes]
    assert clearance == pytest.approx(min(exact), abs=1e-9)
    by_name = {r.name: r.min_clearance_m for r in reports}
    for name, expected in zip(obstacles.names, exact, strict=True):
        if name in by_name:
            assert by_name[name] == pytest.approx(expected, abs=1e-9)
    assert all(not r.collided for r in reports)


@pytest.mark.parametrize("width", [1e-4, 1e-5, 1e-6])
def test_the_clearance_of_a_thin_wedge_is_that_of_its_corners_hull(width: float) -> None:
    # Three corners, the middle one `width` off the line of the others: the faces of such a
    # wedge are nearly parallel, and its H-form may run far past its corners; the clearance
    # is the distance to the corners' hull all the same (shapely's triangle, exactly).
    corners = np.array([[5.0, 3.0], [12.0, 3.0 + width], [19.0, 3.0]])
    obstacles = ObstacleSet.from_polytopes([_prism(corners, 0.0, 10.0)])
    t = np.linspace(0.0, 1.0, 1001)
    a, b = np.array([40.0, -20.0, 5.0]), np.array([48.0, 30.0, 5.0])  # beyond the tip
    path = a + t[:, None] * (b - a)
    result = SimpleNamespace(path_positions=path, path_times=t * 20.0)
    _, clearance = _path_collisions(result, obstacles)  # type: ignore[arg-type]
    triangle = Polygon(corners)
    exact = min(triangle.distance(Point(p[:2])) for p in path)
    assert exact > 20.0
    assert clearance == pytest.approx(exact, abs=1e-6)


def test_the_hull_distance_agrees_with_the_exact_projection() -> None:
    from waypoint_mpc.evaluation.analysis import _hull_distance

    rng = np.random.default_rng(7)
    for _ in range(5):
        points = rng.normal(size=(12, 3))
        solid = Polytope.from_vertices(points)
        samples = rng.normal(size=(50, 3)) * 4.0
        samples = samples[[not solid.contains(p) for p in samples]]
        expected = min(solid.distance(p) for p in samples)
        bound = np.zeros(samples.shape[0])
        assert _hull_distance(solid.vertices, samples, bound) == pytest.approx(expected, abs=1e-9)


def _sigint_held(pid: int) -> bool:
    """SIGINT blocked or ignored in process ``pid`` (Linux: /proc/PID/status)."""
    fields = dict(
        line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
    )
    bit = 1 << (signal.SIGINT - 1)
    return bool(int(fields["SigBlk"], 16) & bit or int(fields["SigIgn"], 16) & bit)


# In the fast selection although it starts a (1-worker) cluster: worker_setup runs only in
# Dask's worker processes, and no other test of the fast selection starts one.
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc (Linux)")
def test_local_workers_start_with_sigint_held_and_the_parent_takes_it_again() -> None:
    import multiprocessing

    before = {p.pid for p in multiprocessing.active_children()}
    with executors.open_executor(workers=1) as executor:
        started = [
            p
            for p in multiprocessing.active_children()
            if p.pid not in before and "Worker" in p.name
        ]
        assert started, "no worker process was started"
        # Born with SIGINT blocked (then ignored by worker_setup): a Ctrl-C at the
        # terminal never kills a worker mid-start.
        assert all(_sigint_held(p.pid) for p in started)
        assert executor.workers == 1
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())
