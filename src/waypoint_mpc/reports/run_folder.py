"""A run's results folder: ``summary.json``, the CSV logs, the scenario as run, ``run.png``
and, on request, ``run.html``, written through a staging folder so nothing is half-written.

A run claims its folder before it flies (:func:`claim_results_folder`, :func:`claim_new_folder`):
an exclusive ``mkdir`` and a locked ``.waypoint-mpc.lock`` inside, so that two runs never
share a folder and ``--overwrite`` never replaces the folder of a live run."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import secrets
import shutil
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.simulation import SimulationResult


def package_version() -> str:
    try:
        return version("waypoint-mpc")
    except PackageNotFoundError:  # running from a source tree
        return "0+unknown"


def _write_csv(path: Path, columns: dict[str, Any]) -> None:
    names = list(columns)
    # Whole columns to Python values at once (``tolist``: the values ``item`` gives one
    # by one, at a fraction of the cost); floats to 9 significant digits.
    values = [c.tolist() if hasattr(c, "tolist") else c for c in (columns[n] for n in names)]
    rows = zip(*values, strict=True)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        writer.writerows([f"{v:.9g}" if isinstance(v, float) else v for v in row] for row in rows)


def _path_columns(result: SimulationResult) -> dict[str, Any]:
    cols: dict[str, Any] = {"t_s": result.path_times}
    for i, axis in enumerate("xyz"):
        cols[f"{axis}_m"] = result.path_positions[:, i]
    for i, axis in enumerate("xyz"):
        cols[f"v{axis}_mps"] = result.path_velocities[:, i]
    cols.update(result.air_columns(result.path_times))  # with wind only
    return cols


RESULT_FILES = frozenset(
    {"summary.json", "timeseries.csv", "path.csv", "scenario.yaml", "run.png", "run.html"}
    | {"vehicles"}  # a fleet's folder of per-vehicle results (reports.fleet_folder)
)
"""The files :func:`write_outputs` (and a fleet's ``write_fleet_outputs``) write;
``overwrite`` replaces only a folder of these."""

LOCK_FILE = ".waypoint-mpc.lock"
"""The claim inside a results folder while a run holds it (docs/results.md, "The claim")."""

_OURS = ".waypoint-mpc"
"""Prefix of the hidden entries a run makes inside the folder it holds: the lock, the
staging folder and, while results are swapped in, the folder of the results they replace."""


def visible_entries(out_dir: Path) -> list[Path]:
    """The entries of ``out_dir`` other than the hidden ones a run makes while it holds it."""
    return sorted(p for p in out_dir.iterdir() if not p.name.startswith(_OURS))


def check_out_dir(out_dir: Path, overwrite: bool = False) -> None:
    """Refuse an ``out_dir`` that would lose data: one that already holds results (unless
    ``overwrite``), and, even with ``overwrite``, a file or a folder holding anything other
    than a run's results (``--overwrite`` must never delete unrelated files). The lock and
    staging entries of a claim (:func:`claim_results_folder`) do not count."""
    out_dir = Path(out_dir)
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if not out_dir.is_dir():
        raise ConfigError("--out", str(out_dir), "is a file, not a results directory")
    entries = [p.name for p in visible_entries(out_dir)]
    if not entries:
        return
    if not overwrite:
        raise ConfigError(
            "--out",
            str(out_dir),
            "already holds results; choose a new directory or pass --overwrite",
        )
    foreign = [name for name in entries if name not in RESULT_FILES]
    if foreign or out_dir.is_symlink():
        raise ConfigError(
            "--out",
            str(out_dir),
            f"holds files that are not a run's results ({', '.join(foreign) or 'a link'}); "
            "--overwrite only replaces an earlier run's results: choose a new directory",
        )


def default_run_directory(name: str, root: Path = Path("runs")) -> Path:
    """``runs/NAME``, or ``runs/NAME-2``, ``-3``... so that no earlier run is touched.

    Only a name: another process may take it before this one does. To take it, use
    :func:`claim_new_folder`, which claims the first free name by exclusive creation."""
    candidate = root / name
    n = 2
    while candidate.exists():
        candidate = root / f"{name}-{n}"
        n += 1
    return candidate


# --- the claim -------------------------------------------------------------------------


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, someone else's
        return True
    return True


if sys.platform == "win32":  # pragma: no cover - no flock: a live recorded PID holds it

    def _try_lock(fd: int) -> None:
        """Raise BlockingIOError if the lock file ``fd`` names another live process."""
        text = os.read(fd, 4096).decode(errors="replace")
        with contextlib.suppress(ValueError, KeyError, TypeError):
            pid = int(json.loads(text)["pid"])
            if pid != os.getpid() and _process_alive(pid):
                raise BlockingIOError

else:
    import fcntl

    def _try_lock(fd: int) -> None:
        """Lock ``fd`` (exclusive, non-blocking: BlockingIOError if another process holds
        it). The kernel drops the lock when its process ends, however it ends."""
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _holder(lock: Path) -> str:
    """Who holds ``lock``, in words, from what it records (may be unreadable or empty)."""
    try:
        info = json.loads(lock.read_text())
        return f"pid {int(info['pid'])}, since {info['started']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "pid unknown"


def _os_reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


class ResultsClaim:
    """A results folder this process holds: made by it (``created``) or taken over, with
    the lock file ``.waypoint-mpc.lock`` inside, open and locked (``fcntl.flock``), for as
    long as the claim lasts. See :func:`claim_results_folder`."""

    def __init__(self, path: Path, created: bool, created_parents: list[Path]) -> None:
        self.path = path
        self.created = created
        self.created_parents = created_parents
        self.committed = False
        self._fd: int | None = None

    def _lock(self) -> None:
        """Take the lock file, or raise ConfigError naming who holds it. A lock file left
        by a process that is gone (killed) is stale: its kernel lock went with it."""
        lock = self.path / LOCK_FILE
        for _ in range(20):
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise ConfigError(
                    "--out", str(self.path), f"cannot be written: {_os_reason(exc)}"
                ) from None
            try:
                _try_lock(fd)
            except BlockingIOError:
                os.close(fd)
                raise ConfigError(
                    "--out",
                    str(self.path),
                    f"is in use by another waypoint-mpc run ({_holder(lock)}); wait for it "
                    "to finish or choose another directory",
                ) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:  # its holder removed it as we opened it
                same = False
            if not same:
                os.close(fd)
                continue
            record = {
                "pid": os.getpid(),
                "started": datetime.now(UTC).isoformat(timespec="seconds"),
                "host": socket.gethostname(),
                "command": sys.argv,
            }
            os.ftruncate(fd, 0)
            os.write(fd, (json.dumps(record) + "\n").encode())
            self._fd = fd
            return
        raise ConfigError("--out", str(self.path), "its lock file keeps changing; try again")

    def _remove_stale(self) -> None:
        """Staging folders a killed run left (incomplete by definition) go."""
        for entry in self.path.iterdir():
            if entry.name.startswith(_OURS) and entry.name != LOCK_FILE and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)

    def release(self) -> None:
        """Give the folder up: the lock file goes; so does the folder, if this process made
        it and nothing was committed to it (its parents made for it too)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path / LOCK_FILE)
            os.close(self._fd)
            self._fd = None
        _CLAIMS.pop(_key(self.path), None)
        if self.created and not self.committed:
            self._remove_stale()
            try:
                self.path.rmdir()
            except OSError:  # something was put there meanwhile: leave it
                return
            remove_empty_folders(self.created_parents)

    @contextlib.contextmanager
    def staging(self) -> Iterator[Path]:
        """A hidden folder inside the claim to write into; on success its entries replace
        the folder's visible ones (those the caller's check allowed to go)."""
        staging = self.path / f"{_OURS}-staging-{secrets.token_hex(4)}"
        staging.mkdir()
        try:
            yield staging
            with _signals_deferred():
                self._commit(staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)

    def _commit(self, staging: Path) -> None:
        """Swap the staged entries in; on an error put everything back as it was."""
        old = visible_entries(self.path)
        trash = self.path / f"{_OURS}-replaced-{secrets.token_hex(4)}"
        trash.mkdir()
        moved_old: list[Path] = []
        moved_new: list[Path] = []
        try:
            for entry in old:
                os.replace(entry, trash / entry.name)
                moved_old.append(entry)
            for entry in sorted(staging.iterdir()):
                os.replace(entry, self.path / entry.name)
                moved_new.append(entry)
        except BaseException:
            for entry in reversed(moved_new):
                with contextlib.suppress(OSError):
                    os.replace(self.path / entry.name, entry)
            for entry in reversed(moved_old):
                with contextlib.suppress(OSError):
                    os.replace(trash / entry.name, entry)
            shutil.rmtree(trash, ignore_errors=True)
            raise
        self.committed = True
        shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold ``folder``'s lock file, as a results claim does, for a command that writes the
    folder itself as it goes (``sweep``): while this one lives, another command on the same
    folder is refused (ConfigError naming the holder); a killed holder's lock is stale."""
    claim = ResultsClaim(Path(folder), created=False, created_parents=[])
    claim._lock()
    try:
        yield
    finally:
        claim.release()


_CLAIMS: dict[str, ResultsClaim] = {}
"""This process's claims, by absolute path: a claim inside one (``write_outputs`` called
by a command that already holds the folder) reuses it."""


def _key(path: Path) -> str:
    return os.path.normpath(os.path.abspath(path))


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM wait (are delivered just after) while results are swapped in, so
    that a folder is never left half old, half new."""
    blocked = {signal.SIGINT, signal.SIGTERM}
    main = threading.current_thread() is threading.main_thread()
    if main and hasattr(signal, "pthread_sigmask"):
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    else:
        yield


CheckFolder = Callable[[Path, bool], None]
"""``check(out_dir, overwrite)``: raise ConfigError for a folder that must not be replaced."""


@contextlib.contextmanager
def claim_results_folder(
    out_dir: Path, overwrite: bool = False, check: CheckFolder | None = check_out_dir
) -> Iterator[ResultsClaim]:
    """Hold ``out_dir`` for one run, from before it flies until its results are in.

    The folder is made with an exclusive ``mkdir`` (its parents as needed) or, if it
    exists, taken over; either way this process then takes its lock file
    ``.waypoint-mpc.lock`` (pid, start time, host, command inside; held with an exclusive
    ``flock`` that the kernel drops when the process ends, so the lock of a killed run is
    stale and is taken over). Refused with ConfigError, before anything flies: a folder
    that cannot be made or written (its parent is a file, no permission, read-only), a
    file or link, a folder held by a live run, and whatever ``check`` refuses (default
    :func:`check_out_dir`: results without ``overwrite``, anything but results with it).

    On leaving, the lock goes; a folder this claim made, and the parents made for it, go
    too unless results were committed (``claim.staging()``): a refused, failed or
    interrupted run leaves nothing, and never touches what was there before.
    """
    out_dir = Path(out_dir)
    held = _CLAIMS.get(_key(out_dir))
    if held is not None:
        yield held
        return
    created_parents = missing_parents(out_dir)
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        remove_empty_folders(created_parents)
        raise ConfigError(
            "--out", str(out_dir), f"its folder cannot be made: {_os_reason(exc)}"
        ) from None
    try:
        os.mkdir(out_dir)
        created = True
    except FileExistsError:
        created = False
        if out_dir.is_symlink() or not out_dir.is_dir():
            raise ConfigError(
                "--out", str(out_dir), "is a file or a link, not a results directory"
            ) from None
    except OSError as exc:
        remove_empty_folders(created_parents)
        raise ConfigError("--out", str(out_dir), f"cannot be made: {_os_reason(exc)}") from None
    claim = ResultsClaim(out_dir, created, created_parents)
    try:
        claim._lock()
        if not created:
            if check is not None:
                check(out_dir, overwrite)
            claim._remove_stale()
    except BaseException:
        claim.release()
        raise
    _CLAIMS[_key(out_dir)] = claim
    try:
        yield claim
    finally:
        claim.release()


def _make_new_folder(name: str, root: Path) -> tuple[Path, list[Path]]:
    """Make ``root/NAME``, or ``NAME-2``, ``NAME-3``, ...: the first name whose exclusive
    ``mkdir`` succeeds. Returns it and the parents made for it."""
    n = 1
    while True:
        candidate = root / (name if n == 1 else f"{name}-{n}")
        n += 1
        if candidate.exists() or candidate.is_symlink():
            continue
        created_parents = missing_parents(candidate)
        try:
            root.mkdir(parents=True, exist_ok=True)
            os.mkdir(candidate)
        except FileExistsError:
            if candidate.exists() or candidate.is_symlink():
                continue  # taken meanwhile by another run: the next name
            raise ConfigError(
                "--out", str(root), "is not a directory: results cannot go there"
            ) from None
        except OSError as exc:
            remove_empty_folders(created_parents)
            raise ConfigError(
                "--out", str(candidate), f"cannot be made: {_os_reason(exc)}"
            ) from None
        return candidate, created_parents


@contextlib.contextmanager
def claim_new_folder(name: str, root: Path = Path("runs")) -> Iterator[ResultsClaim]:
    """Claim ``root/NAME``, or ``NAME-2``, ``NAME-3``, ...: the first name whose exclusive
    ``mkdir`` succeeds, so two runs started together never get the same folder. Given up
    as :func:`claim_results_folder` gives a folder it made up."""
    candidate, created_parents = _make_new_folder(name, Path(root))
    claim = ResultsClaim(candidate, True, created_parents)
    try:
        claim._lock()
    except BaseException:
        claim.release()
        raise
    _CLAIMS[_key(candidate)] = claim
    try:
        yield claim
    finally:
        claim.release()


@contextlib.contextmanager
def reserve_new_folder(name: str, root: Path = Path("runs")) -> Iterator[Path]:
    """Make a new, empty ``root/NAME`` (or ``NAME-2``, ...; as :func:`claim_new_folder`)
    for a caller that claims it later (:func:`staged_results`); on leaving, remove it
    again, and the parents made for it, if it is still empty."""
    candidate, created_parents = _make_new_folder(name, Path(root))
    try:
        yield candidate
    finally:
        try:
            candidate.rmdir()
        except OSError:  # results are in it (or another run holds it): keep it
            pass
        else:
            remove_empty_folders(created_parents)


@contextlib.contextmanager
def staged_results(out_dir: Path) -> Iterator[Path]:
    """Write results into the folder this yields; on success they replace ``out_dir``'s.

    ``out_dir`` is claimed first (:func:`claim_results_folder`, or the claim this process
    already holds on it): a folder held by a live run is refused, with ConfigError. The
    staging folder is hidden inside ``out_dir``; if the body raises, it goes, and so does
    a folder (and its parents) made here, while an existing ``out_dir`` is left as it was:
    a failed write leaves no partial result behind. The caller has already refused an
    ``out_dir`` it must not replace (:func:`check_out_dir`).
    """
    with claim_results_folder(out_dir, overwrite=True, check=None) as claim, claim.staging() as s:
        yield s


def write_outputs(
    outcome: RunOutcome,
    out_dir: Path,
    overwrite: bool = False,
    figure: bool = True,
    html: bool = False,
) -> list[Path]:
    """Write ``summary.json``, ``timeseries.csv``, ``path.csv``, ``scenario.yaml``, ``run.png``
    and, with ``html``, the interactive page ``run.html`` (needs the ``html`` extra).

    ``out_dir`` is claimed (:func:`claim_results_folder`; a claim this process already
    holds is used), files are written to a hidden staging folder inside it and moved into
    place at the end, so a failed write leaves no partial result behind. An existing
    non-empty ``out_dir`` is refused unless ``overwrite`` (results of a different run are
    never replaced silently), and so is a folder another live run holds.
    """
    out_dir = Path(out_dir)
    with claim_results_folder(out_dir, overwrite) as claim, claim.staging() as staging:
        check_out_dir(out_dir, overwrite)  # again: the claim may be the caller's
        summary = outcome.summary.to_dict()
        summary["version"] = package_version()
        summary["wall_time_s"] = outcome.wall_time_s
        (staging / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        _write_csv(staging / "timeseries.csv", outcome.result.table())
        _write_csv(staging / "path.csv", _path_columns(outcome.result))
        (staging / "scenario.yaml").write_text(outcome.scenario.to_yaml())
        if figure:
            from waypoint_mpc.reports.run_figure import run_figure

            run_figure(
                outcome.result,
                outcome.mission,
                outcome.obstacles,
                outcome.acceleration_box,
                f"{outcome.scenario.name} ({outcome.result.plant})",
                staging / "run.png",
                outcome.summary,
                outcome.plan.corridors,
                perception_radius=outcome.scenario.controller.perception_radius,
                moving=outcome.scenario.build_moving_obstacles(),
            )
        if html:
            from waypoint_mpc.reports.interactive import write_run_html

            write_run_html(outcome, staging / "run.html")
    return visible_entries(out_dir)


def missing_parents(path: Path) -> list[Path]:
    """The parents of ``path`` that do not exist yet, outermost first (what making it
    creates, and :func:`remove_empty_folders` may remove again)."""
    return [p for p in reversed(path.parents) if not p.exists()]


def remove_empty_folders(folders: list[Path]) -> None:
    """Remove ``folders`` (outermost first, as :func:`missing_parents` lists them) from the
    innermost out, stopping at the first that is not empty or cannot go."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:  # not empty (someone else wrote there) or already gone
            break


# The CSV writers under public names, for the fleet's folder (reports.fleet_folder).
write_csv = _write_csv
path_columns = _path_columns
