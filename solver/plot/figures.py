"""Saving matplotlib figures as PNG and SVG side by side (the project's figure format)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["save_png_svg"]


def save_png_svg(fig, path, dpi: int = 130) -> list[Path]:
    """Write ``fig`` to ``path`` with suffixes ``.png`` and ``.svg`` and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        Any suffix is replaced.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    list of Path
        ``[png, svg]``.
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".png", ".svg"):
        p = path.with_suffix(suffix)
        fig.savefig(p, dpi=dpi)
        out.append(p)
    plt.close(fig)
    return out
