"""The one way a figure becomes a file: matplotlib without a screen (Agg), PNG at one resolution, written
atomically (a reader never sees half a figure). Every figure module imports ``plt`` and :func:`save_figure`
from here."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no screen on a build machine
import matplotlib.pyplot as plt  # noqa: E402

from dmpctl.io.atomic import atomic_write_bytes  # noqa: E402

__all__ = ["DPI", "plt", "save_figure"]

#: Resolution of every PNG dmpctl writes [dots per inch] (the report's figures were drawn at it before the
#: fit's were; a 10 x 6 inch figure is 1200 x 720 pixels).
DPI = 120


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` as a PNG (tight bounding box) atomically, close it and return the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)
