"""Figure files (reports/figure_files.py) against matplotlib's own ``savefig`` (the second
implementation): a PNG laid out once is savefig's file byte for byte, with the pixels of
matplotlib's default compression; an SVG laid out once likewise; a PNG and an SVG sharing
one layout; and run.png's fixed layout keeps its text inside the figure and apart."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.reports.figure_files import (
    PNG_COMPRESS_LEVEL,
    save_png,
    save_png_and_svg,
    save_svg,
)
from waypoint_mpc.reports.run_figure import _layout, build_run_png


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


PNG_KWARGS = {"compress_level": PNG_COMPRESS_LEVEL}


def _pixels(path: Path) -> Any:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image)


def test_run_png_has_a_fixed_layout_with_its_text_inside_and_apart(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    """run.png is laid out by hand (no engine): every panel's labels and ticks lie inside
    the figure, and no two panels' boxes (labels included) overlap."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = _run_png(outcome)()
    assert fig.get_layout_engine() is None
    save_png(fig, tmp_path / "run.png", 110)
    renderer = FigureCanvasAgg(fig).get_renderer()
    page = fig.bbox
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes]
    assert len(boxes) == 4  # the scene and three command panels
    for box in boxes:
        assert page.x0 <= box.x0 and box.x1 <= page.x1
        assert page.y0 <= box.y0 and box.y1 <= page.y1
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            assert not boxes[a].overlaps(boxes[b]), (a, b)


def test_run_png_layout_leaves_room_for_titled_panels() -> None:
    """With the estimate's and the wind's panels (4 and 5 rows), each stacked panel keeps
    the commands' height, and the gap above a titled panel is wider than between commands."""
    for rows in (3, 4, 5):
        height, scene, panels = _layout(rows)
        assert len(panels) == rows
        tops = [(p[1] + p[3]) * height for p in panels]
        bottoms = [p[1] * height for p in panels]
        gaps = [bottoms[k] - tops[k + 1] for k in range(rows - 1)]
        assert gaps[:2] == pytest.approx([0.32, 0.32])
        assert all(g > 0.7 for g in gaps[2:])
        assert bottoms[-1] == pytest.approx(scene[1] * height)  # both sides end together
        assert tops[0] == pytest.approx((scene[1] + scene[3]) * height)


def test_png_is_savefigs_file_at_the_package_compression_and_the_same_pixels(
    outcome: RunOutcome, tmp_path: Path
) -> None:
    build = _run_png(outcome)
    build().savefig(tmp_path / "savefig.png", dpi=110, pil_kwargs=PNG_KWARGS)
    build().savefig(tmp_path / "default.png", dpi=110)
    save_png(build(), tmp_path / "ours.png", 110)
    assert (tmp_path / "ours.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    assert np.array_equal(_pixels(tmp_path / "ours.png"), _pixels(tmp_path / "default.png"))


def test_a_laid_out_png_is_the_file_savefig_writes(tmp_path: Path) -> None:
    twin = _panels()
    twin.savefig(tmp_path / "savefig.png", dpi=110, pil_kwargs=PNG_KWARGS)
    fig = _panels()
    engine, canvas = fig.get_layout_engine(), fig.canvas
    save_png(fig, tmp_path / "once.png", 110)
    assert (tmp_path / "once.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    assert fig.get_layout_engine() is engine  # put back
    assert fig.canvas is canvas
    # The comparison sees the layout: the same figure saved without it differs.
    bare = _panels()
    bare.set_layout_engine(None)
    bare.savefig(tmp_path / "bare.png", dpi=110, pil_kwargs=PNG_KWARGS)
    assert (tmp_path / "bare.png").read_bytes() != (tmp_path / "savefig.png").read_bytes()


def test_svg_laid_out_once_is_the_file_savefig_writes(tmp_path: Path) -> None:
    twin = _panels()
    _svg(twin, tmp_path / "savefig.svg", lambda f, p, **kw: f.savefig(p, **kw))
    fig = _panels()
    _svg(fig, tmp_path / "once.svg", save_svg)
    assert (tmp_path / "once.svg").read_bytes() == (tmp_path / "savefig.svg").read_bytes()


def test_png_and_svg_share_one_layout_within_a_point_of_the_svgs_own(tmp_path: Path) -> None:
    """As the study's figures are saved: the PNG as savefig writes it, and the SVG with the
    panels where the PNG has them, within a point of where a layout of its own puts them."""
    png_twin, svg_twin = _panels(), _panels()
    png_twin.savefig(tmp_path / "savefig.png", dpi=110, pil_kwargs=PNG_KWARGS)
    _svg(svg_twin, tmp_path / "savefig.svg", lambda f, p, **kw: f.savefig(p, **kw))
    fig = _panels()
    engine = fig.get_layout_engine()
    with matplotlib.rc_context({"svg.hashsalt": "waypoint-mpc"}):
        save_png_and_svg(fig, tmp_path / "a.png", tmp_path / "a.svg", 110, metadata={"Date": None})
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    assert fig.get_layout_engine() is engine
    points = 72.0 * np.array(fig.get_size_inches().tolist() * 2)
    for ours, png_ax, svg_ax in zip(fig.axes, png_twin.axes, svg_twin.axes, strict=True):
        assert np.array_equal(ours.get_position().bounds, png_ax.get_position().bounds)
        shift = np.abs(np.subtract(ours.get_position().bounds, svg_ax.get_position().bounds))
        assert (shift * points).max() < 1.0
    assert (tmp_path / "a.svg").read_text().rstrip().endswith("</svg>")
