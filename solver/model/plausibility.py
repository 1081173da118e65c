"""Physical plausibility of motor-bearing parameters: one criterion for the loader and the audit.

Two kinds of bound, per parameter (SI units):

*plausible range*
    What built magnetic-bearing machines span, with margin (micro-rotors of a gram to
    turbomachinery of a hundred tonnes, air gaps of 10 um to 10 mm, ...). Outside it the loader
    warns (:class:`mancal.errors.ParameterWarning`): the value is legal but likely a unit slip
    (mm for m, g for kg) or a typo.
*meaningful range*
    Where the model stops meaning anything: a gap below 1 nm is of atomic size, where the
    reluctance ``h / (mu0 S_a)`` of a continuum magnetic circuit does not apply; a rotor of
    1e11 kg or a current of 1e7 A is not a bearing; and values so large (``1e300``) that the
    model's products overflow double precision. The bounds sit at least two decades beyond
    the plausible range (mostly four to twelve), so a plain unit slip warns but does not
    fail. Outside it the loader raises :class:`mancal.errors.ParameterError` naming the key.

The spin inertia gets a computed criterion of its own (:func:`check_spin_inertia`), shared by
the loader's warning and the derivation audit, because the thesis's printed ``I_zz`` is the
known oddity (SPEC 8.1 item 6).

Examples
--------
>>> v = check_spin_inertia(m=4.91, I_xx=5.03e-2, I_zz=2.26e-6, w_r=358.14)
>>> v.plausible, round(1e3 * v.radius_m, 2)
(False, 0.96)
>>> check_range("magnetic.h", 4e-4).verdict
'plausible'
>>> check_range("magnetic.h", 1e-12).verdict
'meaningless'
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "RHO_MAX",
    "SPIN_INERTIA_FACTOR",
    "SpinInertiaVerdict",
    "spin_inertia_lower_bound",
    "check_spin_inertia",
    "Range",
    "RANGES",
    "BEARING_RANGES",
    "MATRIX_ENTRY_LIMIT",
    "RangeVerdict",
    "check_range",
]

#: Density of osmium (kg/m^3), the densest element at room conditions: no rotor material is denser.
RHO_MAX: float = 22_590.0

#: ``3 / (10 sqrt(5) pi)``: the constant of the spin-inertia lower bound (see :func:`spin_inertia_lower_bound`).
SPIN_INERTIA_FACTOR: float = 3.0 / (10.0 * math.sqrt(5.0) * math.pi)


def spin_inertia_lower_bound(m: float, I_t: float, rho_max: float = RHO_MAX) -> float:
    """Smallest spin inertia any rigid body of mass ``m`` and transverse inertia ``I_t`` can have.

    A body whose density nowhere exceeds ``rho_max`` carries, in the slice at height ``z`` along
    the spin axis, the mass ``lambda(z) dz``; that slice's moment about the axis is at least
    ``lambda^2 / (2 pi rho_max) dz`` (a full disc centred on the axis is the most compact
    section). The transverse inertia bounds how far the mass can spread along the axis:
    ``I_t >= int z^2 lambda dz``. Minimizing ``int lambda^2 dz`` under ``int lambda dz = m`` and
    that constraint gives the parabolic profile ``lambda ~ 1 - z^2/Z^2`` with ``Z^2 = 5 I_t / m``,
    hence

    ``I_zz >= 3 m^(5/2) / (10 sqrt(5) pi rho_max sqrt(I_t))``.

    Parameters
    ----------
    m : float
        Mass (kg), positive.
    I_t : float
        Transverse inertia about the centre of mass (kg m^2), positive; use the smaller of
        ``I_xx`` and ``I_yy``.
    rho_max : float
        Largest density of the material (kg/m^3), default :data:`RHO_MAX` (osmium).

    Returns
    -------
    float
        The lower bound on ``I_zz`` (kg m^2).

    Examples
    --------
    >>> round(spin_inertia_lower_bound(4.91, 5.03e-2), 7)  # the prototype's rotor
    0.0004503
    """
    return SPIN_INERTIA_FACTOR * m ** 2.5 / (rho_max * math.sqrt(I_t))


@dataclass(frozen=True)
class SpinInertiaVerdict:
    """Whether a rotor's spin inertia ``I_zz`` is physically possible, with the numbers.

    Attributes
    ----------
    plausible : bool
        ``I_zz`` lies between :func:`spin_inertia_lower_bound` (densest material) and the
        triangle inequality ``I_zz <= 2 I_xx`` of an axisymmetric rigid body.
    radius_m : float
        Radius of a solid cylinder of mass ``m`` with this ``I_zz``: ``sqrt(2 I_zz / m)`` (m).
    ratio : float
        ``I_zz / I_xx``.
    gyroscopic_rate : float
        ``I_zz w_r / I_xx`` (rad/s), the rate of the gyroscopic coupling in the tilt equations.
    lower_bound : float
        The smallest ``I_zz`` possible for this mass and transverse inertia (kg m^2).
    upper_bound : float
        ``2 I_xx`` (kg m^2).
    criterion : str
        One sentence stating the rule with the numbers.
    """

    plausible: bool
    radius_m: float
    ratio: float
    gyroscopic_rate: float
    lower_bound: float
    upper_bound: float
    criterion: str


def check_spin_inertia(m: float, I_xx: float, I_zz: float, w_r: float) -> SpinInertiaVerdict:
    """Check the spin inertia ``I_zz`` of a rotor against the bounds of rigid-body physics.

    The rule: a rotor of mass ``m`` and transverse inertia ``I_xx`` made of material no denser
    than osmium (:data:`RHO_MAX`) has ``I_zz >= spin_inertia_lower_bound(m, I_xx)`` (the mass
    cannot be packed closer to the spin axis), and an axisymmetric rigid body has
    ``I_zz <= I_xx + I_yy = 2 I_xx`` (triangle inequality of principal moments). The
    solid-cylinder radius and the gyroscopic rate are reported to make the verdict readable.

    Parameters
    ----------
    m : float
        Rotor mass (kg), positive.
    I_xx : float
        Transverse inertia about the centre of mass (kg m^2), positive (the smaller of
        ``I_xx``, ``I_yy`` when they differ).
    I_zz : float
        Spin inertia (kg m^2), positive.
    w_r : float
        Rotor speed (rad/s).

    Returns
    -------
    SpinInertiaVerdict
        Whether ``I_zz`` is within the bounds, the bounds (kg m^2), ``I_zz / I_xx``, the
        solid-cylinder radius (m) and the gyroscopic rate ``I_zz w_r / I_xx`` (rad/s).

    Examples
    --------
    >>> v = check_spin_inertia(4.91, 5.03e-2, 2.26e-6, 358.14)   # as the thesis printed it
    >>> v.plausible, round(v.ratio, 6), round(v.gyroscopic_rate, 4)
    (False, 4.5e-05, 0.0161)
    >>> check_spin_inertia(4.91, 5.03e-2, 4.91 * 0.02 ** 2 / 2, 358.14).plausible  # 20 mm radius
    True
    """
    low = spin_inertia_lower_bound(m, I_xx)
    high = 2.0 * I_xx
    radius = math.sqrt(2.0 * I_zz / m)
    ratio = I_zz / I_xx
    gyro = I_zz * w_r / I_xx
    plausible = low <= I_zz <= high
    if I_zz < low:
        criterion = (
            f"I_zz = {I_zz:.3g} kg m^2 is below {low:.3g} kg m^2, the least spin inertia a rigid body "
            f"of mass {m:.3g} kg and transverse inertia {I_xx:.3g} kg m^2 can have when no part of it "
            f"is denser than osmium ({RHO_MAX:.0f} kg/m^3), by a factor {low / I_zz:.3g}; a solid "
            f"cylinder of that mass would need a radius of {1e3 * radius:.2g} mm; I_zz/I_xx = {ratio:.2g}, "
            f"gyroscopic rate I_zz w_r/I_xx = {gyro:.3g} rad/s"
        )
    elif I_zz > high:
        criterion = (
            f"I_zz = {I_zz:.3g} kg m^2 exceeds I_xx + I_yy = {high:.3g} kg m^2, which no rigid body "
            f"can (triangle inequality of principal moments); I_zz/I_xx = {ratio:.3g}"
        )
    else:
        criterion = (
            f"I_zz = {I_zz:.3g} kg m^2 lies between {low:.3g} kg m^2 (least possible for mass {m:.3g} kg, "
            f"I_xx = {I_xx:.3g} kg m^2, density <= {RHO_MAX:.0f} kg/m^3) and 2 I_xx = {high:.3g} kg m^2; "
            f"solid-cylinder radius {1e3 * radius:.3g} mm, gyroscopic rate {gyro:.3g} rad/s"
        )
    return SpinInertiaVerdict(plausible=plausible, radius_m=radius, ratio=ratio, gyroscopic_rate=gyro,
                              lower_bound=low, upper_bound=high, criterion=criterion)


@dataclass(frozen=True)
class Range:
    """Plausible and meaningful bounds of one parameter (SI units; magnitudes for ``signed``).

    Attributes
    ----------
    unit : str
    plausible : tuple of float
        ``(low, high)``: outside, the loader warns.
    meaningful : tuple of float
        ``(low, high)``: outside, the loader fails. ``low`` may be 0 (no lower failure).
    signed : bool
        The bounds apply to ``abs(value)``; zero is allowed (positions along the axis).
    why : str
        Why the model stops being meaningful beyond ``meaningful``.
    """

    unit: str
    plausible: tuple[float, float]
    meaningful: tuple[float, float]
    signed: bool = False
    why: str = ""


_POS = "a position along the rotor longer than any machine"
#: The bounds of each motor-bearing parameter, by ``table.key``.
RANGES: dict[str, Range] = {
    **{f"geometry.{k}": Range("m", (0.0, 10.0), (0.0, 1e3), signed=True, why=_POS) for k in "abcdg"},
    "rotor.m": Range("kg", (1e-3, 1e5), (1e-9, 1e9), why="not a rotor a bearing can carry"),
    "rotor.I_xx": Range("kg m^2", (1e-9, 1e5), (1e-21, 1e12), why="not a rotor's inertia"),
    "rotor.I_yy": Range("kg m^2", (1e-9, 1e5), (1e-21, 1e12), why="not a rotor's inertia"),
    "rotor.I_zz": Range("kg m^2", (0.0, math.inf), (1e-21, 1e12), why="not a rotor's inertia"),
    "axial_bearing.K_h": Range("N/m", (0.0, 1e9), (0.0, 1e15), why="stiffer than steel contact"),
    "axial_bearing.C_h": Range("N s/m", (0.0, 1e6), (0.0, 1e12), why="not a bearing's damping"),
    "winding.n": Range("turns", (1.0, 1e5), (1e-3, 1e8), why="not a winding"),
    # A pole winding of the prototype's size: 165 turns of 0.25 .. 1.6 mm wire, mean turn 0.2 .. 0.5 m,
    # spans about 0.3 .. 20 ohm; the meaningful bounds are a winding's (coils.resistance below).
    "winding.R_coil": Range("Ohm", (0.1, 20.0), (1e-9, 1e9), why="not a winding's resistance"),
    "magnetic.h": Range("m", (1e-5, 1e-2), (1e-9, 1.0),
                        why="below 1 nm the gap is of atomic size and a reluctance h/(mu0 S_a) has no meaning; "
                            "above 1 m it is not a bearing"),
    "magnetic.S_a": Range("m^2", (1e-6, 1.0), (1e-14, 1e3), why="not a pole face"),
    "magnetic.I_0": Range("A", (1e-3, 1e3), (1e-9, 1e7), why="not a coil current"),
    # mu0 is a constant: the loader warns on any other value by itself (not through this range).
    "magnetic.mu0": Range("H/m", (1e-7, 1e-5), (1e-9, 1e-3), why="mu0 is a constant, 4 pi 1e-7 H/m"),
    "motor.L_r": Range("H", (1e-6, 10.0), (1e-12, 1e4), why="not a winding's inductance"),
    "motor.L_mag": Range("H", (1e-6, 10.0), (1e-12, 1e4), why="not a winding's inductance"),
    "motor.R_r": Range("Ohm", (1e-3, 1e4), (1e-9, 1e8), why="not a winding's resistance"),
    "motor.tau_r": Range("s", (1e-6, 10.0), (1e-12, 1e4), why="not an electrical time constant"),
    "motor.tau_mag": Range("s", (1e-6, 10.0), (1e-12, 1e4), why="not an electrical time constant"),
    "motor.w": Range("rad/s", (1.0, 1e5), (1e-6, 1e9), why="not an electrical supply frequency"),
    "motor.pole_pairs": Range("", (1.0, 64.0), (1.0, 1e4), why="not a machine winding"),
}

_TURN = "a pole position (angle modulo 360 deg): beyond 1e6 deg a double resolves it only to 1e-10 deg"
#: The bounds of the keys of topology and machine files (:mod:`mancal.model.topology`,
#: :mod:`mancal.model.machine`) and of the model-package parameters derived from them, by
#: ``table.key`` (``poles.area`` for every ``poles[k].area``). Gaps, areas, turns and currents
#: share the motor-bearing bounds of the same quantity above.
BEARING_RANGES: dict[str, Range] = {
    "magnetic.gap": RANGES["magnetic.h"],
    "magnetic.mu0": RANGES["magnetic.mu0"],
    # No soft magnetic material saturates above 2.45 T (cobalt-iron); 100 T is beyond any magnet.
    "magnetic.B_sat": Range("T", (0.1, 2.5), (1e-3, 100.0), why="not a saturation flux density"),
    "magnetic.leakage_factor": Range("", (1.0, 3.0), (1.0, 100.0), why="a coil linking 100 times its gap flux"),
    "magnetic.fringing_factor": Range("", (1.0, 3.0), (1.0, 100.0), why="a gap area 100 times the pole face"),
    "magnetic.leakage_permeance": Range("H", (1e-12, 1e-3), (1e-20, 1.0), why="not a leakage path's permeance"),
    "coils.bias": Range("A", (0.0, 1e3), (0.0, 1e7), signed=True, why="not a coil current"),
    "coils.control": Range("A", (0.0, 1e3), (0.0, 1e7), signed=True, why="not a coil current per unit input"),
    # From a few milliohm (a few turns of thick wire) to a few hundred ohm (thousands of thin turns).
    "coils.resistance": Range("ohm", (1e-3, 1e3), (1e-9, 1e9), why="not a winding's resistance"),
    "poles.angle": Range("deg", (0.0, 360.0), (0.0, 1e6), signed=True, why=_TURN),
    "poles.area": RANGES["magnetic.S_a"],
    "poles.turns": RANGES["winding.n"],
    "iron.length": Range("m", (1e-4, 10.0), (1e-9, 1e3), why="not an iron path of a bearing"),
    "iron.area": RANGES["magnetic.S_a"],
    "iron.mu_r": Range("", (1.0, 1e6), (1.0, 1e9), why="no material is that permeable"),
    # A reluctance l / (mu0 mu_r A) of the iron bounds above: 1e-4 m / (mu0 1e6 1 m^2) .. 10 m / (mu0 1e-6 m^2).
    "iron.reluctance": Range("1/H", (0.0, 1e13), (0.0, 1e27), why="not an iron path's reluctance"),
    "rotor.mass": RANGES["rotor.m"],
    "rotor.I_xx": RANGES["rotor.I_xx"],
    "rotor.I_yy": RANGES["rotor.I_yy"],
    # A machine file's I_zz may be 0 (no spin inertia given); the thesis's parameter file's may not.
    "machine.rotor.I_zz": Range("kg m^2", (0.0, 1e5), (0.0, 1e12), why="not a rotor's inertia"),
    "rotor.spin": Range("rad/s", (0.0, 1e5), (0.0, 1e9), signed=True, why="not a rotor speed"),
    "position": Range("m", (0.0, 10.0), (0.0, 1e3), signed=True, why=_POS),
    "supports.stiffness": RANGES["axial_bearing.K_h"],
    "supports.damping": RANGES["axial_bearing.C_h"],
    "excitation.w": RANGES["motor.w"],
    "excitation.slip": Range("", (0.0, 0.5), (0.0, 1.0), why="a slip of 1 or more is no motor"),
    "excitation.tau_r": RANGES["motor.tau_r"],
    "excitation.tau_mag": RANGES["motor.tau_mag"],
    "excitation.pole_pairs": RANGES["motor.pole_pairs"],
}

#: Largest magnitude of a matrix entry (A, B, Q, R): the designs multiply entries (Riccati, Lyapunov,
#: eigenvalues), and products of entries beyond 1e100 approach the double-precision limit 1.8e308.
MATRIX_ENTRY_LIMIT: float = 1e100


@dataclass(frozen=True)
class RangeVerdict:
    """The verdict of :func:`check_range`.

    Attributes
    ----------
    verdict : str
        ``"plausible"``, ``"implausible"`` (warn) or ``"meaningless"`` (fail).
    message : str
        A sentence naming the key, value, unit and bound.
    """

    verdict: str
    message: str


def check_range(key: str, value: float, rule: str | None = None) -> RangeVerdict:
    """Check one parameter against its :data:`RANGES` (or :data:`BEARING_RANGES`) entry.

    Keys without an entry are plausible.

    Parameters
    ----------
    key : str
        ``table.key``, e.g. ``"magnetic.h"``; named in the message.
    value : float
        The value in SI units.
    rule : str, optional
        The entry to apply when it is not ``key`` (``"poles.turns"`` for ``poles[3].turns``).

    Returns
    -------
    RangeVerdict
        ``verdict`` (``'plausible'``, ``'implausible'`` or ``'meaningless'``) and the message
        naming the key, the value and the range.

    Examples
    --------
    >>> check_range("rotor.m", 4.91).verdict
    'plausible'
    >>> v = check_range("rotor.m", 4910.0e3)
    >>> v.verdict, v.message
    ('implausible', 'rotor.m = 4.91e+06 kg is outside the plausible range 0.001..1e+05 kg')
    >>> check_range("rotor.m", 1e300).verdict
    'meaningless'
    >>> check_range("poles[0].angle", 1e20, "poles.angle").verdict
    'meaningless'
    """
    rule = key if rule is None else rule
    rng = RANGES.get(rule, BEARING_RANGES.get(rule))
    if rng is None:
        return RangeVerdict("plausible", f"{key} = {value:.6g}")
    mag = abs(value) if rng.signed else value
    unit = f" {rng.unit}" if rng.unit else ""
    lo, hi = rng.meaningful
    if not (mag <= hi and (mag >= lo or (rng.signed and mag == 0.0))):
        bound = f"|{key}| <= {hi:.3g}{unit}" if rng.signed else f"{lo:.3g}..{hi:.3g}{unit}"
        return RangeVerdict("meaningless", f"{key} = {value:.6g}{unit} is outside {bound}, where the model "
                                           f"has a meaning ({rng.why})")
    lo, hi = rng.plausible
    if not (mag <= hi and (mag >= lo or (rng.signed and mag == 0.0))):
        bound = f"|{key}| <= {hi:.3g}{unit}" if rng.signed else f"{lo:.3g}..{hi:.3g}{unit}"
        return RangeVerdict("implausible", f"{key} = {value:.6g}{unit} is outside the plausible range {bound}")
    return RangeVerdict("plausible", f"{key} = {value:.6g}{unit}")
