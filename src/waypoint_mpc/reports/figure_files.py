"""Writing a laid-out matplotlib figure to PNG with one draw instead of two.

``Figure.savefig`` on a figure with a layout engine (constrained layout, as every figure of
this package has) draws the figure twice: once with rendering switched off, which runs the
layout, then once more into the file. :func:`save_png` runs the layout engine itself, once,
at the file's resolution and on the Agg canvas the file is drawn on, then saves with the
engine switched off, so the figure is drawn once; the engine is put back afterwards (a
later ``savefig``, e.g. the SVG of the same figure, lays it out as before). The axes land
where ``savefig`` would put them, so the file has the same bytes
(tests/test_figure_files.py compares them with ``savefig``'s on real figures). About a
quarter of a ``run.png`` (docs/results.md, "How long a reproduction takes").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def save_png(fig: Any, path: Path, dpi: float) -> Path:
    """Write ``fig`` as a PNG of ``dpi`` dots per inch to ``path``, as
    ``fig.savefig(path, dpi=dpi)`` does, laying it out once (module docstring)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    engine = fig.get_layout_engine()
    if engine is None:
        fig.savefig(path, dpi=dpi)
        return path
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)  # savefig would draw the PNG on this canvas
    original_dpi = fig.dpi
    fig.set_dpi(dpi)
    try:
        engine.execute(fig)
        # None, not "none": savefig runs its layout draw for any engine, even the
        # placeholder that "none" sets.
        fig.set_layout_engine(None)
        fig.savefig(path, dpi=dpi)
    finally:
        fig.set_layout_engine(engine)
        fig.set_dpi(original_dpi)
    return path
