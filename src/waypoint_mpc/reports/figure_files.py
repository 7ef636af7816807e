"""Writing a laid-out matplotlib figure to a file with one draw instead of two.

``Figure.savefig`` on a figure with a layout engine (constrained layout, as every figure of
this package has) draws the figure twice: once with rendering switched off, which runs the
layout, then once more into the file. :func:`save_png` and :func:`save_svg` run the layout
engine themselves, once, as that first pass would (on the canvas the file is drawn on, at
its resolution: the PNG's dots per inch, 72 for SVG), then save with the engine switched
off, so the figure is drawn once; the engine and the canvas are put back afterwards (a
later save lays the figure out again, from where this one left it, as ``savefig`` does).
The axes land where ``savefig`` puts them, so the files have the same bytes
(tests/test_figure_files.py compares them with ``savefig``'s on real figures). About a
quarter of a ``run.png``, a third of the study's figures (docs/results.md, "How long a
reproduction takes").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

SVG_DPI = 72.0
"""The resolution every vector backend lays out and draws at (``print_svg`` sets it)."""


def save_png(fig: Any, path: Path, dpi: float) -> Path:
    """Write ``fig`` as ``fig.savefig(path, dpi=dpi)`` does (a PNG), laying it out once."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return _save_laid_out(fig, path, FigureCanvasAgg, dpi, dpi=dpi)


def save_svg(fig: Any, path: Path, **savefig_kwargs: Any) -> Path:
    """Write ``fig`` as ``fig.savefig(path, **savefig_kwargs)`` does (an SVG), laying it
    out once."""
    from matplotlib.backends.backend_svg import FigureCanvasSVG

    return _save_laid_out(fig, path, FigureCanvasSVG, SVG_DPI, **savefig_kwargs)


def _save_laid_out(
    fig: Any, path: Path, canvas_class: Any, layout_dpi: float, **savefig_kwargs: Any
) -> Path:
    engine = fig.get_layout_engine()
    if engine is None:
        fig.savefig(path, **savefig_kwargs)
        return path
    canvas, dpi = fig.canvas, fig.dpi
    canvas_class(fig)  # savefig draws the file on this canvas, and lays it out on it
    fig.dpi = layout_dpi
    try:
        engine.execute(fig)
    finally:
        fig.dpi = dpi
    # None, not "none": savefig runs its layout pass for any engine, even the placeholder
    # that "none" sets.
    fig.set_layout_engine(None)
    try:
        fig.savefig(path, **savefig_kwargs)
    finally:
        fig.set_layout_engine(engine)
        fig.set_canvas(canvas)
    return path
