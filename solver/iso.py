"""Limits of the ISO 14839 standards for active magnetic bearings, in one place.

ISO 14839-3 (2006) judges a bearing's stability margin by the peak of the sensitivity function
at each channel: zone A (newly commissioned machines) below a peak of 3 (9.5 dB), B below 4
(12 dB), C below 5 (14 dB), D above. The same table serves the state-feedback margins (the
loop broken at each plant input) and the sensitivity at the sensor point of the realistic loop.

Examples
--------
>>> from mancal.iso import ZONE_LIMITS, iso_zone
>>> ZONE_LIMITS, iso_zone(2.9), iso_zone(3.0), iso_zone(6.0)
((3.0, 4.0, 5.0), 'A', 'B', 'D')
>>> ZONES["B"]
4.0
"""
from __future__ import annotations

import math

from mancal.errors import ArgumentError

__all__ = ["ZONE_LIMITS", "ZONES", "iso_zone"]

#: Upper limits of zones A, B, C for the peak sensitivity (linear magnitude), ISO 14839-3.
ZONE_LIMITS: tuple[float, float, float] = (3.0, 4.0, 5.0)
#: The same limits by zone name: a peak within zone ``Z`` is below ``ZONES[Z]``.
ZONES: dict[str, float] = dict(zip("ABC", ZONE_LIMITS))


def iso_zone(peak: float) -> str:
    """ISO 14839-3 zone of a peak sensitivity.

    Parameters
    ----------
    peak : float
        Peak of the sensitivity magnitude (linear, not dB), finite and non-negative.

    Returns
    -------
    str
        ``"A"``, ``"B"``, ``"C"`` or ``"D"``; a boundary value belongs to the worse zone (a peak of
        exactly 3 is zone B).

    Examples
    --------
    >>> iso_zone(1.76), iso_zone(3.63)
    ('A', 'B')
    """
    peak = float(peak)
    if not math.isfinite(peak) or peak < 0:
        raise ArgumentError(f"peak sensitivity must be a finite non-negative number, got {peak!r}")
    for zone, limit in zip("ABC", ZONE_LIMITS):
        if peak < limit:
            return zone
    return "D"
