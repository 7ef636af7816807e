"""Progress of a sweep: the protocol the runner reports to, and a rich progress bar."""

from __future__ import annotations

from typing import Any, Protocol


class SweepProgress(Protocol):
    """Receives progress: ``start`` once (runs in all, runs already done, where they fly),
    ``advance`` once per finished batch (its runs, how many of them raised)."""

    def start(self, total: int, done: int, where: str) -> None: ...

    def advance(self, runs: int, errors: int) -> None: ...


class RichSweepProgress:
    """A rich progress bar (runs done of all, errors, elapsed and remaining time), on the
    given console (the command line's standard error)."""

    def __init__(self, console: Any | None = None) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._bar = Progress(
            TextColumn("runs"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[errors]}"),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
            console=console,
        )
        self._task: Any = None
        self._errors = 0

    def __enter__(self) -> RichSweepProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._task is not None:
            self._bar.stop()

    def start(self, total: int, done: int, where: str) -> None:
        self._bar.console.print(
            f"flying {total - done} of {total} runs on {where}"
            + (f" ({done} done earlier)" if done else ""),
            highlight=False,
        )
        self._bar.start()
        self._task = self._bar.add_task("runs", total=total, completed=done, errors="")

    def advance(self, runs: int, errors: int) -> None:
        self._errors += errors
        text = f"{self._errors} raised" if self._errors else ""
        self._bar.update(self._task, advance=runs, errors=text)
