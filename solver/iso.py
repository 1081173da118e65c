"""Limits of the ISO standards mancal judges against (ISO 14839 for magnetic bearings, ISO 1940 balance grades).

ISO 14839-3 (2006) judges a bearing's stability margin by the peak of the sensitivity function
at each channel: zone A (newly commissioned machines) below a peak of 3 (9.5 dB), B below 4
(12 dB), C below 5 (14 dB), D above. The same table serves the state-feedback margins (the
loop broken at each plant input) and the sensitivity at the sensor point of the realistic loop.

ISO 14839-2 (2004, "Evaluation of vibration") judges the displacement of the rotor measured at
the bearings against the minimum radial clearance ``C_min`` of the touchdown (auxiliary)
bearings: zone A (newly commissioned machines) below 0.3 ``C_min``, B below 0.4 ``C_min``
(unrestricted long-term operation), C below 0.5 ``C_min`` (limited operation), D above
(damage may occur) -- the fractions as commonly quoted, not checked here against the
standard's text. ISO 1940-1 (now ISO 21940-11) states a rotor's permissible residual
unbalance as a balance grade ``G = e Omega`` (mm/s): the mass eccentricity ``e`` times the
maximum service speed ``Omega``; the grades form a series of ratio 2.5 from G 0.4 to G 4000.

Examples
--------
>>> from mancal.iso import ZONE_LIMITS, iso_zone
>>> ZONE_LIMITS, iso_zone(2.9), iso_zone(3.0), iso_zone(6.0)
((3.0, 4.0, 5.0), 'A', 'B', 'D')
>>> ZONES["B"]
4.0
>>> displacement_zone(0.25 * 2e-4, 2e-4), DISPLACEMENT_ZONE_LIMITS
('A', (0.3, 0.4, 0.5))
"""
from __future__ import annotations

import math

from mancal.errors import ArgumentError

__all__ = ["ZONE_LIMITS", "ZONES", "iso_zone", "DISPLACEMENT_ZONE_LIMITS", "displacement_zone",
           "BALANCE_GRADES", "balance_eccentricity"]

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


#: Upper limits of zones A, B, C of the displacement at the bearings, as fractions of the minimum
#: touchdown-bearing clearance ``C_min``, ISO 14839-2.
DISPLACEMENT_ZONE_LIMITS: tuple[float, float, float] = (0.3, 0.4, 0.5)

#: The balance grades of ISO 1940-1 (``G = e Omega`` in mm/s), a series of ratio 2.5.
BALANCE_GRADES: tuple[float, ...] = (0.4, 1.0, 2.5, 6.3, 16.0, 40.0, 100.0, 250.0, 630.0, 1600.0, 4000.0)


def displacement_zone(displacement: float, clearance: float) -> str:
    """ISO 14839-2 zone of a displacement amplitude at a bearing.

    Parameters
    ----------
    displacement : float
        Largest displacement of the rotor at the bearing (m, zero to peak), finite and non-negative.
    clearance : float
        Minimum radial clearance ``C_min`` of the touchdown bearings (m), positive.

    Returns
    -------
    str
        ``"A"``, ``"B"``, ``"C"`` or ``"D"``; a boundary value belongs to the worse zone.

    Raises
    ------
    ArgumentError
        A displacement that is negative or not finite, or a clearance that is not positive.

    Examples
    --------
    >>> displacement_zone(3e-5, 1e-4), displacement_zone(4.5e-5, 1e-4), displacement_zone(6e-5, 1e-4)
    ('B', 'C', 'D')
    """
    displacement, clearance = float(displacement), float(clearance)
    if not math.isfinite(clearance) or clearance <= 0:
        raise ArgumentError(f"clearance must be a positive length (m), got {clearance!r}")
    if not math.isfinite(displacement) or displacement < 0:
        raise ArgumentError(f"displacement must be a finite non-negative length (m), got {displacement!r}")
    for zone, limit in zip("ABC", DISPLACEMENT_ZONE_LIMITS):
        if displacement < limit * clearance:
            return zone
    return "D"


def balance_eccentricity(grade: float, speed: float) -> float:
    """Permissible mass eccentricity ``e = G / Omega`` (m) of balance grade ``G`` at service speed ``Omega``.

    Parameters
    ----------
    grade : float
        Balance grade ``G`` (mm/s), positive (any value: the standard's series is
        :data:`BALANCE_GRADES`).
    speed : float
        Maximum service speed ``Omega`` (rad/s), positive.

    Returns
    -------
    float
        The eccentricity of the rotor's centre of mass (m).

    Raises
    ------
    ArgumentError
        A grade or speed that is not a positive finite number.

    Examples
    --------
    >>> round(balance_eccentricity(2.5, 314.159) * 1e6, 3)   # G 2.5 at 3000 rpm: about 8 um
    7.958
    """
    grade, speed = float(grade), float(speed)
    if not math.isfinite(grade) or grade <= 0:
        raise ArgumentError(f"balance grade G must be a positive number (mm/s), got {grade!r}")
    if not math.isfinite(speed) or speed <= 0:
        raise ArgumentError(f"service speed must be a positive number (rad/s), got {speed!r}")
    return grade * 1e-3 / speed
