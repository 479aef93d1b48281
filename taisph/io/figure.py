"""Figures written whole or not at all.

Matplotlib's ``savefig(path)`` writes the file as it encodes it: a full disk leaves a truncated PNG under
the final name (and an ``OSError`` without a file name, measured with Pillow's PNG writer on a 1.3 MB
tmpfs).  :func:`save_figure` renders into memory and writes the bytes with
:func:`taisph.io.atomic.atomic_path`, so a failure names the file and leaves what was there before.
"""

from __future__ import annotations

import io
from pathlib import Path

from taisph.io.atomic import atomic_path


def save_figure(fig, path: Path | str, dpi: int = 110) -> Path:
    """Write the matplotlib figure ``fig`` to ``path`` (its format from the suffix, PNG if none)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # matplotlib only where a figure is made

    path = Path(path)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getvalue())
    return path
