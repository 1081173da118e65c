"""Comparing our numbers with the thesis's printed ones, to the printed digits.

Every comparison returns a dict ``{thesis, ours, rel_diff, within_printed, ...}`` that goes into
``merit.json`` as it is; ``within_printed`` says whether our value rounds to what the thesis
printed (its distance is at most half a unit of the last printed digit, times ``slack``).

Examples
--------
>>> compare_scalar(3.13071, "3.1307")["within_printed"], compare_scalar(3.13076, "3.1307")["within_printed"]
(True, False)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from mancal.errors import ArgumentError

__all__ = ["Published", "compare_scalar", "compare_matrix", "compare_eigenvalues", "split_complex", "printed_value",
           "printed_complex"]


@dataclass(frozen=True)
class Published:
    """A number as printed in the thesis: its value and half a unit of its last digit.

    Examples
    --------
    >>> Published("3.1015e-8").value, Published("3.1015e-8").half_unit
    (3.1015e-08, 5e-13)
    """

    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    @property
    def half_unit(self) -> float:
        """Half a unit in the last printed digit (e.g. ``"3.1015e-8"`` -> 5e-13)."""
        t = self.text.strip().lower().lstrip("+-")
        mant, _, exp = t.partition("e")
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        return 0.5 * 10.0 ** (-decimals + (int(exp) if exp else 0))


def printed_value(text: str) -> float:
    """The value of a printed real number (``"-4.3791"`` -> -4.3791)."""
    return Published(text).value


def printed_complex(text: str) -> complex:
    """The value of a printed eigenvalue (``"-0.7852+0.6895j"`` or a real ``"-0.9296"``).

    Examples
    --------
    >>> printed_complex("-0.7852-0.6895j"), printed_complex("2.2470")
    ((-0.7852-0.6895j), (2.247+0j))
    """
    r, i = split_complex(text)
    return complex(float(r), float(i) if i else 0.0)


def _rel(ours: float, theirs: float) -> float:
    return abs(ours - theirs) / abs(theirs) if theirs != 0 else abs(ours - theirs)


def compare_scalar(ours: float, published: str, slack: float = 1.0) -> dict[str, Any]:
    """``{thesis, ours, rel_diff, within_printed}``.

    ``within_printed``: ``|ours - thesis|`` is at most ``slack`` half-units of the last printed
    digit (plus rounding of our value).

    Examples
    --------
    >>> compare_scalar(-4.37914, "-4.3791")["within_printed"]
    True
    """
    pub = Published(published)
    ok = abs(ours - pub.value) <= slack * pub.half_unit * (1 + 1e-9) + 1e-15 * abs(pub.value)
    return {"thesis": pub.value, "ours": float(ours), "rel_diff": _rel(float(ours), pub.value),
            "within_printed": bool(ok)}


def compare_matrix(ours: np.ndarray, published: Sequence[Sequence[str]], slack: float = 1.0) -> dict[str, Any]:
    """Entrywise comparison; ``rel_diff`` is the largest over the nonzero published entries.

    Examples
    --------
    >>> compare_matrix(np.array([[1.0, 2.0001]]), [["1.0000", "2.0000"]])["within_printed"]
    False
    """
    ours = np.asarray(ours, dtype=float)
    pub = np.array([[Published(x).value for x in row] for row in published])
    half = np.array([[Published(x).half_unit for x in row] for row in published])
    if pub.shape != ours.shape:
        raise ArgumentError(f"shape mismatch: ours {ours.shape}, published {pub.shape}")
    nz = pub != 0
    rel = float(np.max(np.abs(ours[nz] - pub[nz]) / np.abs(pub[nz]))) if nz.any() else 0.0
    ok = bool(np.all(np.abs(ours - pub) <= slack * half * (1 + 1e-9)))
    return {"thesis": pub.tolist(), "ours": ours.tolist(), "rel_diff": rel,
            "max_abs_diff": float(np.max(np.abs(ours - pub))), "within_printed": ok}


def compare_eigenvalues(ours: np.ndarray, published: Sequence[str], slack: float = 1.0) -> dict[str, Any]:
    """Match published eigenvalues (strings like ``"-0.7852+0.6895j"``) to ours, one to one.

    Real and imaginary parts are each compared to their printed precision (a printed real
    eigenvalue to 4 decimals in its imaginary part).

    Examples
    --------
    >>> e = compare_eigenvalues(np.array([-1 + 2j, -1 - 2j, -3]), ["-3.0000", "-1.0000+2.0000j", "-1.0000-2.0000j"])
    >>> e["within_printed"], e["rel_diff"] < 1e-12
    (True, True)
    """
    from scipy.optimize import linear_sum_assignment

    ours = np.asarray(ours, dtype=complex)
    parts = [split_complex(s) for s in published]
    pub = np.array([complex(float(r), float(i) if i else 0.0) for r, i in parts])
    cost = np.abs(pub[:, None] - ours[None, :])
    rows, cols = linear_sum_assignment(cost)
    matched = ours[cols[np.argsort(rows)]]
    ok = True
    rel = []
    for (r, i), z, w in zip(parts, pub, matched):
        ok &= abs(w.real - z.real) <= slack * Published(r).half_unit * (1 + 1e-9)
        ok &= abs(w.imag - z.imag) <= slack * (Published(i).half_unit if i else 5e-5) * (1 + 1e-9)
        rel.append(abs(w - z) / abs(z) if z != 0 else abs(w - z))
    return {"thesis": [[z.real, z.imag] for z in pub], "ours": [[w.real, w.imag] for w in matched],
            "rel_diff": float(max(rel)), "within_printed": bool(ok)}


def split_complex(s: str) -> tuple[str, str | None]:
    """Split ``"re+imj"`` into its printed parts; ``(s, None)`` for a real number.

    Examples
    --------
    >>> split_complex("-1.9868-0.9633j"), split_complex("1e-3+2e-4j"), split_complex("0.5550")
    (('-1.9868', '-0.9633'), ('1e-3', '+2e-4'), ('0.5550', None))
    """
    s = s.strip().replace(" ", "")
    if not s.endswith("j"):
        return s, None
    body = s[:-1]
    k = max(body.rfind("+"), body.rfind("-"))
    while k > 0 and body[k - 1] in "eE":
        k = max(body.rfind("+", 0, k - 1), body.rfind("-", 0, k - 1))
    return body[:k], body[k:]
