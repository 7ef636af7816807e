"""A sweep's folder on disk: the parquet part files written as batches finish, what an
earlier (interrupted or finished) sweep left, and the merge into ``results.parquet``.

The folder ``DIR`` of a sweep::

    DIR/results.parquet   one row per run of the spec, in spec order (rows.py)
    DIR/spec.yaml         the spec as run, every base resolved
    DIR/REPORT.md         success rates by parameter, figures
    DIR/figures/*.png     the report's figures
    DIR/runs/RUN/         each run's results folder, with --keep-runs
    DIR/parts/            only while a sweep is under way, or after it was interrupted

Every finished batch is written at once as ``parts/sSESSION-bINDEX.parquet`` (to a hidden
temporary name first, then renamed: a part file is whole or absent). At the end the parts
and an earlier ``results.parquet`` are merged, the report is written and ``parts/`` is
removed. So a folder without ``parts/`` is a finished sweep, and one with ``parts/`` holds
the runs finished so far, which ``--resume`` does not fly again.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.experiments.sweeps.plan import SweepPlan
from waypoint_mpc.experiments.sweeps.rows import ERROR_COLUMN, IDENTITY_COLUMNS, WORLD_COLUMNS
from waypoint_mpc.reports.run_folder import LOCK_FILE

RESULTS = "results.parquet"
PARTS = "parts"
SWEEP_ENTRIES = frozenset({"spec.yaml", RESULTS, "REPORT.md", "figures", PARTS, "runs"})
"""What a sweep writes at the top of its folder."""

_PART = re.compile(r"^s(\d{4,})-b(\d+)\.parquet$")
SCRATCH_PREFIXES = (".tmp-", ".figures-")
"""Hidden files a write in progress uses (left behind only if the process was killed)."""


def _scratch(path: Path) -> bool:
    return path.name.startswith(SCRATCH_PREFIXES)


def _lock_file(path: Path) -> bool:
    """The folder's lock (reports.run_folder.folder_lock): never foreign, never scratch."""
    return path.name == LOCK_FILE


def remove_scratch(out_dir: Path) -> None:
    """Remove what writes killed half-way left (hidden temporary files and folders)."""
    for folder in (out_dir, out_dir / PARTS):
        if folder.is_dir():
            for path in folder.iterdir():
                if _scratch(path):
                    if path.is_dir() and not path.is_symlink():
                        shutil.rmtree(path, ignore_errors=True)
                    else:
                        path.unlink(missing_ok=True)


def check_sweep_dir(out_dir: Path, resume: bool) -> None:
    """Refuse an ``out_dir`` a sweep must not write to: a file or link; a non-empty folder
    unless ``resume``; with ``resume``, a folder holding anything a sweep does not write."""
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if out_dir.is_symlink() or not out_dir.is_dir():
        raise ConfigError("--out", str(out_dir), "is a file or a link, not a results folder")
    entries = sorted(e for e in out_dir.iterdir() if not _lock_file(e))
    if not entries:
        return
    if not resume:
        raise ConfigError(
            "--out",
            str(out_dir),
            "already holds results; choose a new folder, or pass --resume to continue "
            "(or extend) the sweep in it",
        )
    foreign = [
        e.name
        for e in entries
        if (e.name not in SWEEP_ENTRIES or e.is_symlink()) and not _scratch(e)
    ]
    if foreign or not any(e.name in ("spec.yaml", RESULTS, PARTS) for e in entries):
        shown = ", ".join(foreign[:5]) or "no results.parquet, spec.yaml or parts/"
        raise ConfigError(
            "--out",
            str(out_dir),
            f"is not a sweep's folder ({shown}); --resume continues a sweep's own folder only",
        )


def _atomic_write(path: Path, write: Any) -> None:
    """Call ``write(tmp)`` for a hidden temporary path beside ``path``, then rename it."""
    tmp = path.with_name(f".tmp-{secrets.token_hex(4)}-{path.name}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda tmp: tmp.write_text(text))


# --- tables ------------------------------------------------------------------------------------


def _as_text(value: Any) -> str | None:
    if value is None or isinstance(value, str):
        return value
    return json.dumps(value)


def rows_table(rows: Sequence[Mapping[str, Any]]) -> Any:
    """A pyarrow table of ``rows`` (missing keys are nulls; a column whose values mix
    types that arrow cannot hold in one column is written as text)."""
    import pyarrow as pa

    names = list(dict.fromkeys(k for r in rows for k in r))
    arrays = []
    for name in names:
        values = [r.get(name) for r in rows]
        try:
            arrays.append(pa.array(values))
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            arrays.append(pa.array([_as_text(v) for v in values], pa.string()))
    return pa.Table.from_arrays(arrays, names=names)


def concat(tables: Sequence[Any]) -> Any:
    """Tables stacked, columns united (nulls where a table lacks one); a column that is a
    number in one table and text in another becomes text."""
    import pyarrow as pa

    try:
        return pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        pass
    types: dict[str, set[Any]] = {}
    for t in tables:
        for f in t.schema:
            if f.type != pa.null():
                types.setdefault(f.name, set()).add(f.type)
    mixed = {name for name, ts in types.items() if len(ts) > 1}
    fixed = []
    for t in tables:
        for name in mixed & set(t.column_names):
            i = t.column_names.index(name)
            text = pa.array([_as_text(v) for v in t.column(name).to_pylist()], pa.string())
            t = t.set_column(i, name, text)
        fixed.append(t)
    return pa.concat_tables(fixed, promote_options="permissive")


def write_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    _atomic_write(path, lambda tmp: pq.write_table(table, tmp))


class PartWriter:
    """Writes each finished batch to ``out_dir/parts/`` (one session number per sweep)."""

    def __init__(self, out_dir: Path) -> None:
        self.folder = out_dir / PARTS
        numbers = [
            int(m.group(1)) for p in _part_files(out_dir) if (m := _PART.match(p.name)) is not None
        ]
        self.session = max(numbers, default=0) + 1
        self.written = 0

    def write(self, rows: Sequence[Mapping[str, Any]], first: int) -> Path:
        """Write one batch's ``rows`` (``first``: the plan index of its first run)."""
        self.folder.mkdir(exist_ok=True)
        path = self.folder / f"s{self.session:04d}-b{first:07d}.parquet"
        write_parquet(rows_table(rows), path)
        self.written += 1
        return path


def _part_files(out_dir: Path) -> list[Path]:
    folder = out_dir / PARTS
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.suffix == ".parquet" and p.name[0] != ".")


def stored_tables(out_dir: Path, columns: Sequence[str] | None = None) -> list[Any]:
    """An earlier ``results.parquet``, then the part files in the order they were written."""
    import pyarrow.parquet as pq

    paths = [out_dir / RESULTS] if (out_dir / RESULTS).is_file() else []
    paths += _part_files(out_dir)
    out = []
    for path in paths:
        table = pq.read_table(path)
        if columns is not None:
            table = table.select([c for c in columns if c in table.column_names])
        out.append(table)
    return out


def finished_runs(out_dir: Path) -> dict[str, str]:
    """Run id -> fingerprint of every run whose latest stored row has no error."""
    done: dict[str, str] = {}
    for table in stored_tables(out_dir, ["run", "fingerprint", ERROR_COLUMN]):
        if "run" not in table.column_names or "fingerprint" not in table.column_names:
            continue
        runs = table.column("run").to_pylist()
        prints = table.column("fingerprint").to_pylist()
        errors = (
            table.column(ERROR_COLUMN).to_pylist()
            if ERROR_COLUMN in table.column_names
            else [None] * len(runs)
        )
        for run, fingerprint, error in zip(runs, prints, errors, strict=True):
            if error is None:
                done[run] = fingerprint
            else:
                done.pop(run, None)
    return done


def kept_runs(out_dir: Path) -> int:
    """How many finished runs an interrupted sweep left in ``out_dir`` (0 if none)."""
    try:
        return len(finished_runs(out_dir)) if out_dir.is_dir() else 0
    except Exception:
        return 0


def merge(plan: SweepPlan, tables: Sequence[Any]) -> tuple[Any, int]:
    """One row per run of ``plan`` in spec order (each run's latest stored row), columns
    in order (identity, parameters, world, error, summary); and how many stored runs are
    not in the plan (an earlier spec's, dropped)."""
    table = concat(tables)
    runs = table.column("run").to_pylist()
    prints = table.column("fingerprint").to_pylist()
    wanted = {r.run: r.fingerprint for r in plan.runs}
    latest: dict[str, int] = {}
    for i, (run, fingerprint) in enumerate(zip(runs, prints, strict=True)):
        if wanted.get(run) == fingerprint:
            latest[run] = i
    missing = [r.run for r in plan.runs if r.run not in latest]
    if missing:
        raise RuntimeError(f"no result for {len(missing)} run(s), e.g. {missing[0]}")
    dropped = len(set(runs) - set(latest))
    table = table.take([latest[r.run] for r in plan.runs])
    first = [*IDENTITY_COLUMNS, *plan.parameters, *WORLD_COLUMNS, ERROR_COLUMN]
    order = [c for c in first if c in table.column_names]
    order += [c for c in table.column_names if c not in order]
    return table.select(order), dropped


def finish(out_dir: Path) -> None:
    """Remove ``parts/`` (after the merge is written)."""
    shutil.rmtree(out_dir / PARTS, ignore_errors=True)
