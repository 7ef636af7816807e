"""Sweeps flown on real Dask clusters: a LocalCluster (the session's, conftest), ``dask
scheduler`` + ``dask worker`` processes on localhost giving the same results, a run that
raises (an error row, the sweep goes on), resume after an interruption and after the spec
grew, and the command line end to end. Tiny point-mass missions (2 s of flight)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from waypoint_mpc.cli import EXIT_BAD_INPUT, app
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.sweeps import executors
from waypoint_mpc.experiments.sweeps.executors import (
    Executor,
    SerialExecutor,
    Task,
    open_executor,
    reusing_local_cluster,
)
from waypoint_mpc.experiments.sweeps.plan import SweepPlan, load_plan
from waypoint_mpc.experiments.sweeps.rows import TIMING_COLUMNS
from waypoint_mpc.experiments.sweeps.runner import run_sweep

pytestmark = pytest.mark.xdist_group("test_sweep_engine")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): the reference sweep
(module fixture) is flown once."""

SPEC: dict[str, Any] = {
    "name": "tiny",
    "seed": 3,
    "set": ["plant=point-mass", "simulation.max_time=2"],
    "parts": [
        {
            "name": "grid",
            "base": "thesis-a2",
            "grid": {"mission.speed": [3.0, 5.0], "controller.perception_radius": [0.0, 1.0]},
            "random": {"disturbance.force": {"choice": [[0, 0, 0], [0.2, 0, 0]]}},
        },
        {
            "name": "worlds",
            "worlds": {"n_obstacles": [1, 2], "size": [30, 30, 15], "leg_class": "any"},
            "set": ["planning.enabled=false", "mission.speed=3.0"],
            "repeats": 2,
        },
    ],
}
"""4 grid runs and 2 random-world runs."""

RAISES = {
    "name": "raises",
    "base": "thesis-a2",
    "set": ["plant=point-mass", "simulation.max_time=1"],
    # (N = 10, M = 20) is refused when flown: M <= N. Every value alone is valid.
    "grid": {"controller.horizon": [20, 10], "controller.control_horizon": [5, 20]},
}


def write(folder: Path, data: dict[str, Any], name: str = "spec.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def plan_of(folder: Path, data: dict[str, Any]) -> SweepPlan:
    return load_plan(write(folder, data))


def reproducible(path: Path) -> list[dict[str, Any]]:
    """results.parquet's rows without the columns that measure time."""
    return [
        {k: v for k, v in row.items() if k not in TIMING_COLUMNS}
        for row in pq.read_table(path).to_pylist()
    ]


@pytest.fixture(scope="module")
def local(local_cluster: Executor) -> Executor:
    """The session's local cluster (conftest): 2 worker processes."""
    return local_cluster


@pytest.fixture(scope="module")
def reference(local: Executor, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("reference")
    run_sweep(plan_of(folder, SPEC), folder / "out", executor=local, batch=2)
    return folder / "out"


@pytest.mark.slow
def test_a_local_cluster_sweep_writes_rows_report_and_spec(reference: Path) -> None:
    assert sorted(p.name for p in reference.iterdir()) == [
        "REPORT.md",
        "figures",
        "results.parquet",
        "spec.yaml",
    ]
    rows = pq.read_table(reference / "results.parquet").to_pylist()
    assert [r["part"] for r in rows] == ["grid"] * 4 + ["worlds"] * 2
    assert [(r["mission.speed"], r["controller.perception_radius"]) for r in rows[:4]] == [
        (3.0, 0.0),
        (3.0, 1.0),
        (5.0, 0.0),
        (5.0, 1.0),
    ]
    for row in rows:
        assert row["error"] is None
        assert row["scenario"] == row["run"]  # the run id is the scenario's name
        assert row["verdict"] == "waypoints-missed"  # 2 s are too short for any mission
        assert row["passed"] is False
        assert isinstance(row["collided"], bool)
        assert row["axes.z.limit_max"] > 0
        assert row["wall_time_s"] > 0
    assert {r["disturbance.force"] for r in rows[:4]} <= {"[0,0,0]", "[0.2,0,0]"}
    worlds = rows[4:]
    assert all(1 <= r["world.obstacles"] <= 2 for r in worlds)
    assert worlds[0]["seed"] != worlds[1]["seed"]
    assert worlds[0]["obstacles"] != worlds[1]["obstacles"]  # two worlds
    report = (reference / "REPORT.md").read_text()
    assert "success rate (95 % CI)" in report
    assert "### `mission.speed` (grid)" in report
    assert "### `world.obstacles` (world drawn)" in report
    figures = {p.name for p in (reference / "figures").iterdir()}
    assert "heatmap-grid-mission.speed-controller.perception_radius.png" in figures
    assert "success-mission.speed.png" in figures
    for name in figures:
        assert f"figures/{name}" in report
    # spec.yaml is the spec as run: it plans the same runs.
    again = load_plan(reference / "spec.yaml")
    assert [r.run for r in again.runs] == [r["run"] for r in rows]


@pytest.mark.slow
def test_a_run_that_raises_is_an_error_row_and_the_sweep_goes_on(
    local: Executor, tmp_path: Path
) -> None:
    summary = run_sweep(plan_of(tmp_path, RAISES), tmp_path / "out", executor=local)
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(rows) == 4 and summary.errors == 1
    (bad,) = [r for r in rows if r["error"] is not None]
    assert (bad["controller.horizon"], bad["controller.control_horizon"]) == (10, 20)
    assert "control horizon" in bad["error"] and bad["verdict"] == "error"
    assert bad["passed"] is False and bad["collided"] is None
    assert all(r["verdict"] != "error" for r in rows if r is not bad)
    assert "## Errors" in (tmp_path / "out" / "REPORT.md").read_text()


@pytest.mark.slow
def test_identical_tasks_and_runs_are_never_merged(local: Executor, tmp_path: Path) -> None:
    counted = list(local.submit([("same", os.getpid, ())] * 3))
    assert len(counted) == 3  # pure=False, unique keys: three tasks, not one
    repeated = {**RAISES, "grid": {"controller.horizon": [20]}, "repeats": 3}
    summary = run_sweep(plan_of(tmp_path, repeated), tmp_path / "out", executor=local, batch=1)
    rows = reproducible(tmp_path / "out" / "results.parquet")
    assert summary.flown == 3 and len({r["run"] for r in rows}) == 3
    drop = {"run", "repeat", "seed", "fingerprint", "scenario"}
    assert all(
        {k: v for k, v in r.items() if k not in drop}
        == {k: v for k, v in rows[0].items() if k not in drop}
        for r in rows
    )  # a deterministic flight, flown three times


class StopAfter:
    """Progress that interrupts the sweep (as Ctrl-C does) after ``batches`` batches."""

    def __init__(self, batches: int) -> None:
        self.batches = batches

    def start(self, total: int, done: int, where: str) -> None:
        self.total, self.done = total, done

    def advance(self, runs: int, errors: int) -> None:
        self.batches -= 1
        if self.batches == 0:
            raise KeyboardInterrupt


@pytest.mark.slow
def test_resume_flies_only_the_runs_an_interruption_left(
    local: Executor, reference: Path, tmp_path: Path
) -> None:
    plan = plan_of(tmp_path, SPEC)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(plan, out, executor=local, batch=2, progress=StopAfter(1))
    assert sorted(p.name for p in out.iterdir()) == ["parts"]  # no results, no report
    assert len(list((out / "parts").glob("*.parquet"))) == 1
    summary = run_sweep(plan, out, executor=local, batch=2, resume=True)
    assert (summary.reused, summary.flown) == (2, 4)
    assert not (out / "parts").exists()
    assert reproducible(out / "results.parquet") == reproducible(reference / "results.parquet")
    # Resuming a finished sweep flies nothing and starts no cluster.
    again = run_sweep(plan, out, resume=True)
    assert (again.reused, again.flown) == (6, 0)
    assert again.where == "no cluster (nothing left to fly)"


@pytest.mark.slow
def test_resume_with_a_grown_or_shrunk_spec(local: Executor, tmp_path: Path) -> None:
    small = {**RAISES, "grid": {"controller.horizon": [20], "controller.control_horizon": [5]}}
    out = tmp_path / "out"
    run_sweep(plan_of(tmp_path, small), out, executor=local)
    grown = {**small, "grid": {"controller.horizon": [20, 15], "controller.control_horizon": [5]}}
    summary = run_sweep(plan_of(tmp_path, grown), out, executor=local, resume=True)
    assert (summary.runs, summary.reused, summary.flown, summary.dropped) == (2, 1, 1, 0)
    shrunk = {**small, "grid": {"controller.horizon": [15], "controller.control_horizon": [5]}}
    summary = run_sweep(plan_of(tmp_path, shrunk), out, executor=local, resume=True)
    assert (summary.runs, summary.reused, summary.dropped) == (1, 1, 1)
    assert len(pq.read_table(out / "results.parquet")) == 1
    assert "1 earlier runs not in this spec were left out" in (out / "REPORT.md").read_text()


def _dask(tool: str) -> list[str]:
    """The ``dask`` command of this environment (``dask scheduler``, ``dask worker``)."""
    return [str(Path(sys.executable).parent / "dask"), tool]


@contextlib.contextmanager
def dask_cluster(folder: Path) -> Iterator[str]:
    """``dask scheduler`` and ``dask worker`` (2 processes) on localhost, on free ports."""
    started: list[subprocess.Popen[bytes]] = []
    children: list[psutil.Process] = []
    scheduler_file = folder / "scheduler.json"
    try:
        started.append(
            subprocess.Popen(
                [
                    *_dask("scheduler"),
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(scheduler_file),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        deadline = time.monotonic() + 60
        address = None
        while address is None:
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert started[0].poll() is None, "the scheduler exited"
            with contextlib.suppress(OSError, ValueError, KeyError):
                address = json.loads(scheduler_file.read_text())["address"]
            time.sleep(0.1)
        started.append(
            subprocess.Popen(
                [
                    *_dask("worker"),
                    address,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        # Both joined before the sweep connects: its own wait (5 s, for one) is the
        # command's, and a loaded machine can take longer to start two spawned workers.
        from distributed import Client

        with Client(address, timeout="60s") as probe:
            probe.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for process in reversed(started):
            with contextlib.suppress(psutil.Error):
                children += psutil.Process(process.pid).children(recursive=True)
            process.terminate()
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(5)
        _, alive = psutil.wait_procs(children, timeout=10)
        for child in alive:
            child.kill()


@pytest.mark.slow
def test_a_dask_scheduler_and_workers_give_the_local_results(
    reference: Path, tmp_path: Path
) -> None:
    plan = plan_of(tmp_path, SPEC)
    with dask_cluster(tmp_path) as address:
        summary = run_sweep(plan, tmp_path / "out", scheduler=address, batch=2)
    assert summary.where == f"the Dask scheduler at {address}"
    assert reproducible(tmp_path / "out" / "results.parquet") == reproducible(
        reference / "results.parquet"
    )


def test_an_unreachable_scheduler_is_refused_at_once_with_its_address(tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = write(tmp_path, RAISES)
    started = time.monotonic()
    address = f"tcp://127.0.0.1:{port}"
    result = CliRunner().invoke(
        app, ["sweep", str(spec), "--scheduler", address, "--out", str(tmp_path / "out")]
    )
    assert result.exit_code == EXIT_BAD_INPUT
    assert address in " ".join(result.stderr.split())
    assert time.monotonic() - started < 10
    assert not (tmp_path / "out").exists()


def test_a_lent_cluster_serves_only_requests_of_its_own_size_and_stays_open() -> None:
    """``reusing_local_cluster``: the executor lent for 5 workers (here one that runs in
    this process, so no cluster starts) is what ``open_executor`` gives for 5 local
    workers, and it still works after the block; a scheduler address, one worker in this
    process and the end of the loan are served as without it."""
    lent = SerialExecutor()
    double: Task = ("double", lambda x: 2 * x, (21,))
    with reusing_local_cluster(lent, 5):
        with open_executor(workers=5) as executor:
            assert executor is lent
        assert list(lent.submit([double])) == [("double", 42)]
        with open_executor(workers=1, serial_if_one=True) as executor:
            assert executor is not lent
        with (
            pytest.raises(ConfigError, match="cannot reach"),
            open_executor("tcp://127.0.0.1:9"),
        ):
            pass
    with pytest.raises(ConfigError, match="--workers"), open_executor(workers=0):
        pass
    assert not executors._REUSED


@pytest.mark.slow
def test_a_lent_cluster_works_in_the_borrowers_directory(
    local: Executor, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """As the workers of a cluster the borrower started would (they start in its working
    directory): relative paths given to tasks mean the same on both sides."""
    monkeypatch.chdir(tmp_path)
    with reusing_local_cluster(local, 2), open_executor(workers=2) as executor:
        assert executor is local
        where = [found for _, found in executor.submit([("cwd", os.getcwd, ())] * 4)]
    assert where == [str(tmp_path)] * 4


def _worker_facts(opener_pid: int) -> dict[str, Any]:
    """Run on a worker: where it is, and whether it holds the fork server's warm-up."""
    return {
        "cwd": os.getcwd(),
        "forked_warm": executors.SERVER_PRELOAD in sys.modules,
        "spawned_by_the_opener": os.getppid() == opener_pid,
    }


@pytest.mark.slow
def test_a_local_clusters_workers_are_forked_warm_into_the_openers_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The workers come from the fork server, which imported the warm-up module (nothing
    else imports it: a spawned worker never holds it), and work in the directory of the
    process that opened the cluster, as spawned ones would start in it (docs/sweeps.md §5)."""
    monkeypatch.chdir(tmp_path)
    with open_executor(workers=1) as executor:
        assert executor.workers == 1
        client = executor.client  # type: ignore[attr-defined]
        facts = list(client.run(_worker_facts, os.getpid()).values())
    assert facts == [{"cwd": str(tmp_path), "forked_warm": True, "spawned_by_the_opener": False}]


@pytest.mark.slow
# The session's cluster, as `sweep --workers 2` would start one: the SIGINT tests below run
# the command in its own process, starting its own cluster.
@pytest.mark.usefixtures("reused_cluster")
def test_the_command_flies_a_sweep_on_a_local_cluster(tmp_path: Path) -> None:
    small = {**RAISES, "grid": {"controller.horizon": [20], "controller.control_horizon": [5, 20]}}
    spec = write(tmp_path, small)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["sweep", str(spec), "--out", str(out), "--workers", "2", "--keep-runs"]
    )
    assert result.exit_code == 0, result.output
    assert "2 runs (2 flown)" in " ".join(result.stdout.split())
    assert "local Dask cluster of 2 worker processes" in " ".join(result.stdout.split())
    assert "runs" in result.stderr  # the progress bar
    rows = pq.read_table(out / "results.parquet").to_pylist()
    for row in rows:
        summary = json.loads((out / "runs" / row["run"] / "summary.json").read_text())
        assert summary["min_clearance_m"] == row["min_clearance_m"]


def _console_script() -> str:
    return str(Path(sys.executable).parent / "waypoint-mpc")


@pytest.mark.slow
@pytest.mark.parametrize("to", ["group", "process"])
def test_sigint_exits_130_leaves_no_worker_and_keeps_the_finished_runs(
    tmp_path: Path, to: str
) -> None:
    """``group``: Ctrl-C at a terminal (the workers get SIGINT too); ``process``: ``kill -INT``."""
    # A run of 1 s, then one that never ends (until interrupted); one run per task.
    spec = write(
        tmp_path,
        {
            "base": "thesis-a1",
            "set": ["plant=point-mass", "simulation.settle_time=100000"],
            "grid": {"simulation.max_time": [1, 200000]},
        },
    )
    out = tmp_path / "out"
    process = subprocess.Popen(
        [
            _console_script(),
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
            "--batch",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
        start_new_session=True,  # its own process group, as a terminal gives it
    )
    try:
        deadline = time.monotonic() + 90
        while not (list((out / "parts").glob("*.parquet")) if (out / "parts").is_dir() else []):
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the first run never finished"
            time.sleep(0.2)
        children = psutil.Process(process.pid).children(recursive=True)
        assert len(children) >= 2  # the two workers (and multiprocessing's tracker)
        if to == "group":
            os.killpg(process.pid, signal.SIGINT)
        else:
            process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "interrupted" in stderr and "1 finished runs are kept" in " ".join(stderr.split())
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [p.cmdline() for p in alive]
    assert sorted(p.name for p in out.iterdir()) == ["parts"]
