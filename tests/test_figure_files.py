"""Figures laid out once (reports/figure_files.py) are the files ``savefig`` writes, byte for
byte: a run's ``run.png`` and a study figure's PNG then SVG, each against its twin saved
by ``savefig`` (the second implementation here is matplotlib's own two-pass save)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.figure_files import save_png, save_svg
from waypoint_mpc.reports.run_figure import build_run_png


def _run_png(outcome: RunOutcome) -> Callable[[], Any]:
    return lambda: build_run_png(
        outcome.result,
        outcome.mission,
        outcome.obstacles,
        outcome.acceleration_box,
        "short (point-mass)",
        outcome.summary,
    )


def _panels() -> Any:
    """A figure whose constrained layout matters: panels of unequal labels, a 3-D axes, a
    figure legend outside, a title over all."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 5.0), layout="constrained")
    t = np.linspace(0.0, 12.0, 400)
    for k in range(3):
        ax = fig.add_subplot(3, 2, 2 * k + 2)
        ax.step(t, np.sin((k + 1) * t), where="post", label=f"u_{'xyz'[k]}")
        ax.set_ylabel(f"u_{'xyz'[k]} [m/s²]" + " (gravity included)" * (k == 1))
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    ax3d.plot(np.cos(t), np.sin(t), t, label="path")
    ax3d.set_xlabel("x [m]")
    fig.suptitle("FAILED: waypoints missed (2/3)", fontweight="bold")
    fig.legend(loc="outside lower center", ncols=3)
    return fig


def _svg(fig: Any, path: Path, save: Callable[..., Any]) -> None:
    with matplotlib.rc_context({"svg.hashsalt": "waypoint-mpc"}):
        save(fig, path, metadata={"Date": None})


def test_run_png_laid_out_once_is_the_file_savefig_writes(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    build = _run_png(outcome)
    build().savefig(tmp_path / "savefig.png", dpi=110)
    fig = build()
    engine = fig.get_layout_engine()
    save_png(fig, tmp_path / "once.png", 110)
    assert (tmp_path / "once.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    assert fig.get_layout_engine() is engine  # put back


def test_png_then_svg_laid_out_once_are_the_files_savefig_writes(tmp_path: Path) -> None:
    """As the study's figures are saved: the PNG, then the SVG of the same figure."""
    twin = _panels()
    twin.savefig(tmp_path / "savefig.png", dpi=110)
    _svg(twin, tmp_path / "savefig.svg", lambda f, p, **kw: f.savefig(p, **kw))
    fig = _panels()
    canvas = fig.canvas
    save_png(fig, tmp_path / "once.png", 110)
    _svg(fig, tmp_path / "once.svg", save_svg)
    assert (tmp_path / "once.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    assert (tmp_path / "once.svg").read_bytes() == (tmp_path / "savefig.svg").read_bytes()
    assert fig.canvas is canvas
    # The comparison sees the layout: the same figure saved without it differs.
    bare = _panels()
    bare.set_layout_engine(None)
    bare.savefig(tmp_path / "bare.png", dpi=110)
    assert (tmp_path / "bare.png").read_bytes() != (tmp_path / "savefig.png").read_bytes()
