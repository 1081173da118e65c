"""Creating and saving matplotlib figures without pyplot (the project's figure format).

Figures are :class:`matplotlib.figure.Figure` objects made directly, not through
:mod:`matplotlib.pyplot`: no global figure registry, no backend selection (``matplotlib.use``),
nothing left open. ``Figure.savefig`` picks the canvas for the file format itself (Agg for PNG,
the SVG canvas for SVG), so this works headless whatever backend the process has.

Examples
--------
>>> fig = new_figure((3.0, 2.0))
>>> ax = fig.add_subplot()
>>> _ = ax.plot([0, 1], [0, 1])
>>> [p.name for p in save_png_svg(fig, "line.png", dpi=50)]
['line.png', 'line.svg']
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["new_figure", "save_png_svg", "figure_stem"]


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A new figure of ``figsize`` inches, not registered with pyplot.

    Parameters
    ----------
    figsize : (float, float)
        Width and height in inches.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> new_figure((4, 3)).get_size_inches().tolist()
    [4.0, 3.0]
    """
    # loaded on use: matplotlib costs ~0.2 s of start-up to the commands that draw nothing
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def figure_stem(path: str | Path) -> Path:
    """``path`` without a figure suffix (``.png``, ``.svg``, ``.pdf``); other suffixes are kept.

    Examples
    --------
    >>> figure_stem("out/region.png").as_posix(), figure_stem("out/region").as_posix()
    ('out/region', 'out/region')
    """
    path = Path(path)
    return path.with_suffix("") if path.suffix.lower() in (".png", ".svg", ".pdf") else path


def save_png_svg(fig: Figure, path: str | Path, dpi: int = 130) -> list[Path]:
    """Write ``fig`` to ``path`` with suffixes ``.png`` and ``.svg``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        Any figure suffix (``.png``, ``.svg``, ``.pdf``) is replaced; the folder is created.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    list of Path
        ``[png, svg]``.

    Examples
    --------
    >>> fig = new_figure((2, 2))
    >>> [p.suffix for p in save_png_svg(fig, "empty", dpi=40)]
    ['.png', '.svg']
    """
    stem = figure_stem(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".png", ".svg"):
        p = stem.parent / (stem.name + suffix)
        fig.savefig(p, dpi=dpi)
        out.append(p)
    return out
