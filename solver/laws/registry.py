"""The names of the design laws and of their methods, without the algorithms.

:mod:`mancal.laws.dispatch` registers one function under each ``(law, method)`` pair of
:data:`METHOD_NAMES`; the command line's parsers list the names in their ``--help`` without
loading the numerics.

Examples
--------
>>> from mancal.laws.registry import LAWS, available_methods
>>> LAWS
('lqr', 'lqrd', 'pd2p', 'structured')
>>> available_methods("pd2p")
['fixed-point', 'nlp', 'nlp-reduced']
"""
from __future__ import annotations

__all__ = ["LAWS", "DEFAULT_METHODS", "METHOD_NAMES", "available_methods"]

LAWS = ("lqr", "lqrd", "pd2p", "structured")

#: Method used when none is given.
DEFAULT_METHODS = {"lqr": "riccati", "lqrd": "nlp-reduced", "pd2p": "nlp-reduced", "structured": "nlp-reduced"}

#: Every ``(law, method)`` pair that a design takes (``fixed-point`` on lqr is the Riccati solution).
METHOD_NAMES: tuple[tuple[str, str], ...] = (
    ("lqr", "fixed-point"), ("lqr", "riccati"), ("lqrd", "fixed-point"), ("pd2p", "fixed-point"),
    *((law, m) for law in ("lqrd", "pd2p", "structured") for m in ("nlp-reduced", "nlp")),
)


def available_methods(law: str | None = None) -> list[str]:
    """Method names registered (for ``law``, or all).

    Parameters
    ----------
    law : str, optional
        A design law (``"lqr"``, ``"lqrd"``, ``"pd2p"``, ``"structured"``); ``None``: every law.

    Returns
    -------
    list of str
        The method names, sorted; empty for an unknown law.

    Examples
    --------
    >>> available_methods("lqr")
    ['fixed-point', 'riccati']
    >>> available_methods("lqrd")
    ['fixed-point', 'nlp', 'nlp-reduced']
    """
    return sorted({m for (l, m) in METHOD_NAMES if law is None or l == law})
