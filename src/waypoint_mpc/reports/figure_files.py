"""Writing a matplotlib figure to a file with as few layouts and draws as it needs.

``Figure.savefig`` on a figure with a layout engine (constrained layout, as the study's
figures have) draws the figure twice: once with rendering switched off, which runs the
layout, then once more into the file. :func:`save_png` and :func:`save_svg` run the layout
engine themselves, once, as that first pass would (on the canvas the file is drawn on, at
its resolution: the PNG's dots per inch, 72 for SVG), then save with the engine switched
off, so the figure is drawn once; the engine and the canvas are put back afterwards (a
later save lays the figure out again, from where this one left it, as ``savefig`` does).
The axes land where ``savefig`` puts them, so the files have the same bytes
(tests/test_figure_files.py compares them with ``savefig``'s on real figures).
:func:`save_png_and_svg` lays a figure out once for both its files. A figure without an
engine (``run.png``, laid out by hand) is simply saved. PNGs are compressed at
:data:`PNG_COMPRESS_LEVEL`. Where the time goes: docs/results.md, "How long a
reproduction takes".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

PNG_COMPRESS_LEVEL = 3
"""zlib's level for every PNG the package writes: the same pixels as matplotlib's default
(6) in about half the encoding time; a ``run.png`` a few per cent smaller, a plain 2-D
figure 5-15 % larger."""

SVG_DPI = 72.0
"""The resolution every vector backend lays out and draws at (``print_svg`` sets it)."""


def save_png(fig: Any, path: Path, dpi: float) -> Path:
    """Write ``fig`` as ``fig.savefig(path, dpi=dpi, pil_kwargs=...)`` does (a PNG
    compressed at :data:`PNG_COMPRESS_LEVEL`), laying it out once."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    pil_kwargs = {"compress_level": PNG_COMPRESS_LEVEL}
    return _save_laid_out(fig, path, FigureCanvasAgg, dpi, dpi=dpi, pil_kwargs=pil_kwargs)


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


def save_png_and_svg(fig: Any, png: Path, svg: Path, dpi: float, **svg_kwargs: Any) -> None:
    """Write ``fig`` as a PNG at ``dpi`` (:func:`save_png`) and then as an SVG laid out
    where the PNG was: one layout for both files, not one each. The SVG's panels stand
    where the PNG's do, which a layout at the SVG's own 72 dpi would move by a fraction
    of a point (text is measured at whole pixels); the engine is put back afterwards."""
    save_png(fig, png, dpi)
    engine = fig.get_layout_engine()
    fig.set_layout_engine(None)  # None, not "none" (see _save_laid_out)
    try:
        fig.savefig(svg, **svg_kwargs)
    finally:
        fig.set_layout_engine(engine)
