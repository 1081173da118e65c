"""Flexible rotors from ROSS: the plant, its modal truncation, and the way back to ROSS.

ROSS (``ross-rotordynamics``, installed by ``pip install 'mancal[ross]'``) assembles a
finite-element rotor, ``M q'' + (C + Omega G) q' + K q = f``, six degrees of freedom per node
(``x, y, z, alpha, beta, theta``). The lateral ones ``(x, y, alpha, beta)`` decouple from the
axial and torsional ones in linear beam theory (checked here, not assumed), so the plant uses
only them.

The plant
---------
A mancal bearing at node ``b`` acts with the force ``f_b = K_s q_b + K_i i`` (``K_s`` the
linearised stiffness, positive = destabilizing, ``K_i`` the current gain: the figures of a
bearing topology, ``stiffness`` and ``current_gain`` of ``mancal model --json``). With
``B_f`` placing each bearing's ``(f_x, f_y)`` at its node's ``(x, y)``:

    M q'' + (C + Omega G) q' + (K - B_f K_s B_f') q = B_f K_i i,       y = C_s q

(``C_s`` reads ``(x, y)`` at the sensor nodes). The negative stiffness makes the rigid-body
modes unstable. **Modal truncation:** with ``K_t = K - B_f K_s B_f'`` the mass-normalized modes
``K_t phi = lambda M phi`` (``lambda < 0`` for the unstable rigid-body modes) are kept up to
``max_frequency`` (``sqrt(|lambda|)/2pi``); in modal coordinates ``q = Phi eta`` the state is
``x = [eta; eta']`` with ``A = [[0, I], [-Lambda, -Phi'(C + Omega G) Phi]]``,
``B = [0; Phi' B_f K_i]`` and the sensor readings ``C_s Phi eta``. What is dropped is stated
(:attr:`FlexiblePlant.truncation`): the modes above the cut, whose effect on the loop
(spillover) is checked by closing the designed loop on the full-order model
(:meth:`FlexiblePlant.full_order`).

The way back to ROSS
--------------------
ROSS's ``MagneticBearingElement`` models a bearing with a *collocated* sensor and one SISO
controller ``C(s)`` for both axes: its force is ``-(k_eq(w) q + c_eq(w) q')`` with
``k_eq = k_s + k_i k_amp k_sense Re C(jw)`` and ``c_eq = k_i k_amp k_sense Im C(jw) / w``, the
electromagnet's ``k_s < 0``, ``k_i`` computed by ROSS's own formula from the gap, bias, area,
turns and pole angle. :func:`to_ross_bearing` passes electromagnet parameters that make ROSS's
``k_s`` and ``k_i`` *equal* to mancal's derived ones (ROSS's formula puts a ``cos(alpha)`` on
``k_s`` that the derivation does not find; see the claims audit of the 8-pole bearing), so the
comparison tests the dynamics, not the formula, and the controller ``C(s) = -K(s)`` (mancal's
``u = K(s) y``, ROSS's restoring convention). A non-collocated controller has no exact
``MagneticBearingElement`` form; it is compared on mancal's side only.

ROSS's frequency response (``Rotor.run_freq_response``) is the *synchronous* one: the rotor
spins at the excitation frequency and the bearing coefficients are evaluated there, as for an
unbalance. :func:`synchronous_response` computes the same quantity from mancal's closed loop in
state space (a different formulation: the plant and controller realizations, not ROSS's
dynamic-stiffness matrix), so the two agree only if both are right.

Examples
--------
>>> import numpy as np
>>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
>>> ex = example_rotor()
>>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
>>> plant = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, max_frequency=600.0)
>>> plant.system.n, plant.system.m, plant.positions.shape
(24, 4, (4, 24))
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla

from mancal.errors import ArgumentError, NumericalError, ParameterError

__all__ = ["BearingCoefficients", "bearing_coefficients", "FlexiblePlant", "FlexibleDesign", "design_filtered_pd",
           "ExampleRotor", "example_rotor", "lateral_dofs", "rotor_plant", "to_ross_bearing", "synchronous_response",
           "channel_controller", "comparison_figure", "ross_synchronous_response", "MU0_ROSS"]

#: ROSS's vacuum permeability (hard-coded in its MagneticBearingElement).
MU0_ROSS = 4.0 * math.pi * 1e-7
_LATERAL = (0, 1, 3, 4)
#: Stiffness-proportional damping of the example rotor's shaft (s).
STRUCTURAL_DAMPING = 1e-5   # x, y, alpha, beta among ROSS's six node DOFs


def _ross():
    try:
        import ross
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise ArgumentError("flexible rotors need ROSS: pip install 'mancal[ross]'") from exc
    return ross


@dataclass(frozen=True)
class BearingCoefficients:
    """A bearing's linearised coefficients at its rotor node (SI, mancal's sign convention).

    Attributes
    ----------
    node : int
        ROSS node index.
    stiffness : ndarray, shape (2, 2)
        ``df/d(x, y)`` (N/m); positive = destabilizing (the magnets pull).
    current_gain : ndarray, shape (2, m_b)
        ``df/di`` (N/A) for the bearing's ``m_b`` control inputs.
    name : str
    """

    node: int
    stiffness: np.ndarray = field(repr=False)
    current_gain: np.ndarray = field(repr=False)
    name: str = ""

    def __post_init__(self) -> None:
        Ks = np.asarray(self.stiffness, dtype=float)
        Ki = np.asarray(self.current_gain, dtype=float)
        if Ks.shape != (2, 2) or not np.all(np.isfinite(Ks)):
            raise ParameterError(f"bearing at node {self.node}: stiffness must be a finite 2x2 matrix (N/m)")
        if Ki.ndim != 2 or Ki.shape[0] != 2 or Ki.shape[1] == 0 or not np.all(np.isfinite(Ki)):
            raise ParameterError(f"bearing at node {self.node}: current_gain must be a finite 2 x m matrix (N/A)")
        if not isinstance(self.node, (int, np.integer)) or self.node < 0:
            raise ParameterError(f"bearing node must be a nonnegative integer, got {self.node!r}")
        object.__setattr__(self, "stiffness", Ks)
        object.__setattr__(self, "current_gain", Ki)


def bearing_coefficients(system, nodes: Sequence[int]) -> list[BearingCoefficients]:
    """The bearings of a model package (``mancal derive --topology``) as ROSS-node coefficients.

    Parameters
    ----------
    system : mancal.System
        A model-package system (``mancal.load_system(DIR)``); its bearings' ``stiffness`` and
        ``current_gain`` at the centre and bias (:func:`mancal.model.package.bearing_figures`)
        become the coefficients, in the package's bearing order.
    nodes : sequence of int
        The ROSS node of each bearing, in the same order.

    Returns
    -------
    list of BearingCoefficients

    Raises
    ------
    ArgumentError
        Not a model package, or not one node per bearing.

    Examples
    --------
    See ``tests/test_ross.py`` (it generates the shipped 8-pole rotor machine).
    """
    from mancal.model.package import bearing_figures

    reports = bearing_figures(system)
    nodes = list(nodes)
    if len(nodes) != len(reports):
        raise ArgumentError(f"give one ROSS node per bearing ({len(reports)}: "
                            f"{', '.join(r.name for r in reports)}), got {len(nodes)}")
    return [BearingCoefficients(int(n), r.stiffness, r.current_gain, name=r.name) for n, r in zip(nodes, reports)]


@dataclass(frozen=True)
class FlexiblePlant:
    """The modal plant of a flexible rotor on mancal bearings.

    Attributes
    ----------
    system : mancal.System
        ``x = [eta; eta']`` (modal coordinates and velocities), inputs the bearings' currents,
        ``Q`` weighting the sensor displacements (``(C_s Phi)'(C_s Phi)``), ``R = I``.
    positions : ndarray, shape (q, n)
        The sensor readings ``[C_s Phi, 0]`` (pass as ``positions=`` to
        :func:`mancal.loop.plant.realistic_plant`).
    frequencies : ndarray, shape (k,)
        ``sqrt(|lambda|)/2pi`` (Hz) of the kept modes (the first are the unstable rigid-body ones).
    unstable : int
        Number of kept modes with ``lambda < 0``.
    dropped : float
        Frequency of the first dropped mode (Hz; ``inf`` if none).
    truncation : str
        What was kept and dropped, in words.
    speed : float
        Rotor speed (rad/s) of ``G``.
    matrices : dict
        The full-order lateral matrices ``M, D (= C + speed G), K_t, K_free (K without the
        bearings' negative stiffness), B_f, K_i, C_s``.
    """

    system: Any = field(repr=False)
    positions: np.ndarray = field(repr=False)
    frequencies: np.ndarray = field(repr=False)
    unstable: int
    dropped: float
    truncation: str
    speed: float
    matrices: dict = field(repr=False)

    def full_order(self) -> tuple[Any, np.ndarray]:
        """The untruncated lateral model in physical coordinates ``x = [q; q']``.

        Returns
        -------
        system : mancal.System
        positions : ndarray, shape (q, 2 N)
            Sensor readings.
        """
        mt = self.matrices
        A, B = _second_order(mt["M"], mt["D"], mt["K_t"], mt["B_f"] @ mt["K_i"])
        Cs = mt["C_s"]
        N = mt["M"].shape[0]
        Cpos = np.hstack([Cs, np.zeros_like(Cs)])
        Q = np.zeros((2 * N, 2 * N))
        Q[:N, :N] = Cs.T @ Cs
        return _matrix_system("ross-full-order", A, B, Q, np.eye(B.shape[1])), Cpos


def _second_order(M: np.ndarray, D: np.ndarray, K: np.ndarray, Bq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    N = M.shape[0]
    Mi_K = np.linalg.solve(M, K)
    Mi_D = np.linalg.solve(M, D)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi_K, -Mi_D]])
    B = np.vstack([np.zeros_like(Bq), np.linalg.solve(M, Bq)])
    return A, B


def _matrix_system(name: str, A, B, Q, R):
    from mancal.model.params import MatrixSystemParameters
    from mancal.model.systems import load_system

    n, m = B.shape
    return load_system(MatrixSystemParameters(name=name, A=A, B=B, Q=Q, R=R, kind="second-order",
                                              description="flexible rotor from ROSS (modal)"))


def lateral_dofs(rotor) -> np.ndarray:
    """Global indices of the lateral DOFs ``(x, y, alpha, beta)`` of every node, node by node.

    Parameters
    ----------
    rotor : ross.Rotor

    Returns
    -------
    ndarray of int, shape (4 * nodes,)

    Examples
    --------
    >>> from mancal.interop.ross import example_rotor, lateral_dofs
    >>> lateral_dofs(example_rotor().rotor)[:8].tolist()
    [0, 1, 3, 4, 6, 7, 9, 10]
    """
    nd = int(rotor.number_dof)
    if nd != 6:
        raise ArgumentError(f"expected ROSS's six DOFs per node, got {nd}")
    return np.array([nd * k + j for k in range(len(rotor.nodes)) for j in _LATERAL])


def _node_rows(nodes: Sequence[int], n_nodes: int, what: str) -> np.ndarray:
    """``(2 len(nodes), 4 n_nodes)`` selector of ``x`` then ``y`` at the nodes, in the thesis's order
    (all x readings by node, then all y readings)."""
    rows = np.zeros((2 * len(nodes), 4 * n_nodes))
    for j, node in enumerate(nodes):
        if not isinstance(node, (int, np.integer)) or not 0 <= node < n_nodes:
            raise ParameterError(f"{what} node {node!r} is not a node of the rotor (0..{n_nodes - 1})")
        rows[j, 4 * node + 0] = 1.0
        rows[len(nodes) + j, 4 * node + 1] = 1.0
    return rows


def rotor_plant(rotor, speed: float, bearings: Sequence[BearingCoefficients], sensor_nodes: Sequence[int], *,
                max_frequency: float | None = None, modes: int | None = None) -> FlexiblePlant:
    """The modal plant of a ROSS rotor on mancal bearings (see the module docstring).

    Parameters
    ----------
    rotor : ross.Rotor
        Shaft and disks; its own bearing elements (passive supports) are kept as they are.
    speed : float
        Rotor speed (rad/s) for the gyroscopic matrix.
    bearings : sequence of BearingCoefficients
        Mancal bearings; the inputs are ordered like the thesis: the x-acting inputs of every
        bearing, then the y-acting ones, for bearings whose current gain is diagonal
        (one input per axis); otherwise bearing by bearing.
    sensor_nodes : sequence of int
        Nodes whose ``(x, y)`` are measured.
    max_frequency : float, optional
        Keep the modes up to this frequency (Hz).
    modes : int, optional
        Or keep this many lowest modes. One of the two is required.

    Returns
    -------
    FlexiblePlant

    Raises
    ------
    ParameterError
        A node outside the rotor, bad coefficients.
    ArgumentError
        Neither or both of ``max_frequency`` and ``modes``; ROSS missing.
    NumericalError
        The lateral DOFs couple to the axial or torsional ones in this rotor.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import BearingCoefficients, example_rotor, rotor_plant
    >>> ex = example_rotor()
    >>> brg = [BearingCoefficients(n, np.diag([1.0e6, 1.0e6]), np.diag([200.0, 200.0])) for n in ex.bearing_nodes]
    >>> plant = rotor_plant(ex.rotor, 0.0, brg, ex.sensor_nodes, modes=6)
    >>> plant.unstable, len(plant.frequencies)
    (4, 6)
    """
    if (max_frequency is None) == (modes is None):
        raise ArgumentError("give exactly one of max_frequency (Hz) and modes (a count)")
    speed = float(speed)
    if not math.isfinite(speed):
        raise ArgumentError(f"speed must be finite (rad/s), got {speed!r}")
    if not bearings:
        raise ArgumentError("bearings: at least one bearing is needed")
    lat = lateral_dofs(rotor)
    M_full, K_full, C_full, G_full = (np.asarray(rotor.M(speed)), np.asarray(rotor.K(speed)),
                                      np.asarray(rotor.C(speed)), np.asarray(rotor.G()))
    other = np.setdiff1d(np.arange(M_full.shape[0]), lat)
    coupling = max(float(np.abs(X[np.ix_(lat, other)]).max(initial=0.0)) for X in (M_full, K_full, C_full, G_full))
    if coupling > 0.0:
        raise NumericalError(f"this rotor couples its lateral DOFs to the axial/torsional ones (largest entry "
                             f"{coupling:.3g}); the lateral plant would not be exact")
    M = M_full[np.ix_(lat, lat)]
    K = K_full[np.ix_(lat, lat)]
    D = C_full[np.ix_(lat, lat)] + speed * G_full[np.ix_(lat, lat)]
    n_nodes = len(rotor.nodes)
    nodes = [b.node for b in bearings]
    if len(set(nodes)) != len(nodes):
        raise ParameterError("two bearings at the same node")
    Sel_b = _node_rows(nodes, n_nodes, "bearing")             # (2 nb, N): [x_b...; y_b...]
    nb = len(bearings)
    Ks = np.zeros((2 * nb, 2 * nb))
    for j, b in enumerate(bearings):
        idx = [j, nb + j]
        Ks[np.ix_(idx, idx)] = b.stiffness
    B_f = Sel_b.T                                             # forces at the bearing nodes
    diagonal = all(b.current_gain.shape == (2, 2) and b.current_gain[0, 1] == 0 and b.current_gain[1, 0] == 0
                   for b in bearings)
    if diagonal:
        Ki = np.zeros((2 * nb, 2 * nb))
        for j, b in enumerate(bearings):
            Ki[j, j] = b.current_gain[0, 0]
            Ki[nb + j, nb + j] = b.current_gain[1, 1]
    else:
        mcount = sum(b.current_gain.shape[1] for b in bearings)
        Ki = np.zeros((2 * nb, mcount))
        col = 0
        for j, b in enumerate(bearings):
            mb = b.current_gain.shape[1]
            Ki[j, col:col + mb] = b.current_gain[0]
            Ki[nb + j, col:col + mb] = b.current_gain[1]
            col += mb
    K_t = K - B_f @ Ks @ B_f.T
    C_s = _node_rows(list(sensor_nodes), n_nodes, "sensor")
    if C_s.shape[0] == 0:
        raise ArgumentError("sensor_nodes: at least one sensor node is needed")
    lam, Phi = sla.eigh(K_t, M)
    freq = np.sqrt(np.abs(lam)) / (2 * math.pi)
    order = np.argsort(np.where(lam < 0, -np.inf, lam))      # unstable first, then by frequency
    lam, Phi, freq = lam[order], Phi[:, order], freq[order]
    if modes is not None:
        if not isinstance(modes, (int, np.integer)) or not 1 <= modes <= lam.size:
            raise ArgumentError(f"modes must be an integer in 1..{lam.size}, got {modes!r}")
        keep = int(modes)
    else:
        if not (math.isfinite(max_frequency) and max_frequency > 0):
            raise ArgumentError(f"max_frequency must be positive (Hz), got {max_frequency!r}")
        keep = int(np.sum((lam < 0) | (freq <= max_frequency)))
    unstable = int(np.sum(lam[:keep] < 0))
    if keep == 0:
        raise ArgumentError(f"no mode below max_frequency = {max_frequency} Hz")
    P = Phi[:, :keep]
    k = keep
    Am = np.block([[np.zeros((k, k)), np.eye(k)], [-np.diag(lam[:k]), -(P.T @ D @ P)]])
    Bm = np.vstack([np.zeros((k, Ki.shape[1])), P.T @ B_f @ Ki])
    Cy = C_s @ P
    positions = np.hstack([Cy, np.zeros_like(Cy)])
    Q = np.zeros((2 * k, 2 * k))
    Q[:k, :k] = Cy.T @ Cy
    system = _matrix_system("ross-modal", Am, Bm, Q, np.eye(Bm.shape[1]))
    dropped = float(freq[keep]) if keep < lam.size else math.inf
    text = (f"kept {k} of {lam.size} lateral modes ({unstable} unstable rigid-body, {k - unstable} up to "
            f"{freq[keep - 1]:.1f} Hz); dropped {lam.size - k} from {dropped:.1f} Hz up")
    return FlexiblePlant(system=system, positions=positions, frequencies=freq[:k], unstable=unstable,
                         dropped=dropped, truncation=text, speed=speed,
                         matrices={"M": M, "D": D, "K_t": K_t, "K_free": K, "B_f": B_f, "K_i": Ki, "C_s": C_s})


@dataclass(frozen=True)
class ExampleRotor:
    """The shipped example rotor and where its bearings and sensors are.

    Attributes
    ----------
    rotor : ross.Rotor
        Free-free (no ROSS bearing elements).
    bearing_nodes : tuple of int
    sensor_nodes : tuple of int
    description : str
    """

    rotor: Any = field(repr=False)
    bearing_nodes: tuple[int, ...]
    sensor_nodes: tuple[int, ...]
    description: str


def example_rotor(*, collocated: bool = False) -> ExampleRotor:
    """A flexible rotor on two magnetic bearings, built from ROSS elements.

    The shaft and disks are those of ROSS's own ``rotor_example()`` (its documentation's
    standard rotor: a solid steel shaft of 1.5 m and 50 mm diameter, two steel disks 70 mm wide,
    280 mm outer and 50 mm inner diameter, at a third and two thirds of the length), with a
    stiffness-proportional structural damping :data:`STRUCTURAL_DAMPING`, meshed in
    12 elements of 0.125 m instead of 6 so that sensors can sit between nodes of the original.
    Its two fluid bearings are replaced by magnetic bearings at 0.25 m from each end
    (nodes 2 and 10) with the position sensors at the shaft ends (nodes 0 and 12), outboard
    of the bearings, as they often are in practice; ``collocated=True`` puts the sensors at the
    bearings instead (the only form ROSS's ``MagneticBearingElement`` can represent).

    Parameters
    ----------
    collocated : bool

    Returns
    -------
    ExampleRotor

    Examples
    --------
    >>> from mancal.interop.ross import example_rotor
    >>> ex = example_rotor()
    >>> ex.bearing_nodes, ex.sensor_nodes, len(ex.rotor.nodes)
    ((2, 10), (0, 12), 13)
    """
    rs = _ross()
    steel = rs.Material(name="Steel", rho=7810, E=211e9, G_s=81.2e9)
    # Stiffness-proportional (Rayleigh) structural damping beta = 1e-5 s: zeta = beta w / 2, about
    # 0.2 % at the first bending mode and 1 % at 300 Hz, the range measured on steel shafts.
    # (ROSS's rotor_example has none; an undamped bending mode is destabilized by any phase lag.)
    shaft = [rs.ShaftElement(0.125, idl=0.0, odl=0.05, material=steel, shear_effects=True, rotary_inertia=True,
                             gyroscopic=True, beta=STRUCTURAL_DAMPING) for _ in range(12)]
    disks = [rs.DiskElement.from_geometry(n=n, material=steel, width=0.07, i_d=0.05, o_d=0.28) for n in (4, 8)]
    rotor = rs.Rotor(shaft, disks, [])
    bearing_nodes = (2, 10)
    sensor_nodes = bearing_nodes if collocated else (0, 12)
    return ExampleRotor(rotor=rotor, bearing_nodes=bearing_nodes, sensor_nodes=sensor_nodes,
                        description="ROSS rotor_example geometry (1.5 m x 50 mm shaft, two 280 mm disks), "
                                    "magnetic bearings at 0.25 m from the ends, sensors "
                                    + ("at the bearings" if collocated else "at the shaft ends"))


def _ross_electromagnet(bearing: BearingCoefficients, gap: float, pole_area: float, alpha: float) -> dict:
    """ROSS MagneticBearingElement parameters whose ``ks``, ``ki`` equal the bearing's derived ones."""
    Ks, Ki = bearing.stiffness, bearing.current_gain
    if Ki.shape != (2, 2) or abs(Ks[0, 1]) > 1e-9 * abs(Ks[0, 0]) or abs(Ks[0, 0] - Ks[1, 1]) > 1e-9 * abs(Ks[0, 0]) \
            or abs(Ki[0, 1]) > 1e-9 * abs(Ki[0, 0]) or abs(Ki[0, 0] - Ki[1, 1]) > 1e-9 * abs(Ki[0, 0]):
        raise ArgumentError(f"bearing at node {bearing.node}: ROSS's MagneticBearingElement is isotropic with one "
                            "input per axis; this bearing's coefficients are not (diag(k_s, k_s), diag(k_i, k_i))")
    k_s, k_i = float(Ks[0, 0]), float(Ki[0, 0])
    if not (k_s > 0 and k_i > 0):
        raise ArgumentError(f"bearing at node {bearing.node}: needs k_s > 0 (destabilizing) and k_i > 0, "
                            f"got {k_s:.4g} N/m, {k_i:.4g} N/A")
    # ROSS: ks = -mu0 nw^2 ag i0^2 cos(a) / g0^3, ki = mu0 nw^2 ag i0 cos(a) / g0^2, so
    # ks/ki = -i0/g0 fixes i0, then nw from ki.
    i0 = gap * k_s / k_i
    nw = math.sqrt(k_i * gap**2 / (MU0_ROSS * pole_area * i0 * math.cos(alpha)))
    return {"g0": gap, "i0": i0, "ag": pole_area, "nw": nw, "alpha": alpha}


def to_ross_bearing(bearing: BearingCoefficients, controller, frequency, *, gap: float = 5e-4,
                    pole_area: float = 8e-4, alpha: float = math.pi / 8, tag: str | None = None):
    """A ROSS ``MagneticBearingElement`` for a mancal bearing and a collocated SISO controller.

    Parameters
    ----------
    bearing : BearingCoefficients
        Isotropic (``diag(k_s, k_s)``, ``diag(k_i, k_i)``).
    controller : control.TransferFunction or control.StateSpace
        Mancal's SISO controller ``K(s)`` from the bearing node's displacement (m) to the
        current command (A), ``u = K(s) y``, applied to both axes. ROSS gets ``C(s) = -K(s)``.
    frequency : array_like, shape (N,)
        Frequencies (rad/s) at which ROSS tabulates the equivalent coefficients. ROSS reads the
        table back through ``scipy.interpolate.UnivariateSpline`` with its default smoothing
        (``s = N``: a squared residual of order one *absolute* per point, i.e. about 1 N s/m on
        damping coefficients of 1e3 N s/m), so the table must be dense where the coefficients
        vary: a few hundred to a thousand points over the band of interest.
    gap, pole_area, alpha : float
        The electromagnet's gap (m), pole area (m^2) and pole angle (rad); only the turns and
        the bias are then chosen (:func:`_ross_electromagnet`) so that ROSS's ``k_s`` and
        ``k_i`` equal the bearing's.
    tag : str, optional

    Returns
    -------
    ross.MagneticBearingElement
        With ``sensors_axis_rotation = 0`` (mancal's axes), ``k_amp = k_sense = 1``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from mancal.interop.ross import BearingCoefficients, to_ross_bearing
    >>> b = BearingCoefficients(2, np.diag([1e6, 1e6]), np.diag([200.0, 200.0]))
    >>> K = control.tf([-2e-2 * 1e4, -1e4 * 1e4], [1.0, 1e4])        # a lead, A/m
    >>> amb = to_ross_bearing(b, K, np.linspace(1.0, 1000.0, 5))
    >>> round(float(amb.ks) / -1e6, 9), round(float(amb.ki) / 200.0, 9)
    (1.0, 1.0)
    """
    import control

    _ross()
    from ross import MagneticBearingElement

    if isinstance(controller, control.StateSpace):
        controller = control.ss2tf(controller)
    if not isinstance(controller, control.TransferFunction) or controller.ninputs != 1 or controller.noutputs != 1:
        raise ArgumentError("controller must be a SISO control.TransferFunction or StateSpace")
    freq = np.asarray(frequency, dtype=float).reshape(-1)
    if freq.size < 2 or np.any(freq <= 0) or not np.all(np.isfinite(freq)):
        raise ArgumentError("frequency must hold at least two positive frequencies (rad/s)")
    em = _ross_electromagnet(bearing, gap, pole_area, alpha)
    return MagneticBearingElement(n=int(bearing.node), frequency=list(freq), controller_transfer_function=-controller,
                                  k_amp=1.0, k_sense=1.0, sensors_axis_rotation=0.0,
                                  tag=tag or f"AMB{bearing.node}", **em)


def synchronous_response(plant_matrices: dict, controllers: Sequence[Any], rotor, frequency, force_node: int,
                         response_node: int) -> np.ndarray:
    """Mancal's synchronous closed-loop response ``x_out / f_x,in`` (m/N) at each frequency.

    The rotor spins at the excitation frequency (as in ROSS's ``run_freq_response``); the
    loop is the full-order lateral plant with each bearing's collocated SISO controller on its
    x and y readings, built as one state-space closed loop and solved at ``j w``.

    Parameters
    ----------
    plant_matrices : dict
        :attr:`FlexiblePlant.matrices` of a plant (its ``D`` is rebuilt at each speed).
    controllers : sequence of control.StateSpace or TransferFunction
        One SISO ``K(s)`` per bearing, in the plant's bearing order.
    rotor : ross.Rotor
        The same rotor (for ``C`` and ``G``).
    frequency : array_like, shape (N,)
        rad/s.
    force_node, response_node : int
        Nodes of the x-force input and the x-displacement output.

    Returns
    -------
    ndarray, complex, shape (N,)

    Examples
    --------
    See ``tests/test_ross.py``: the response agrees with ROSS's ``run_freq_response`` to 1e-8.
    """
    import control

    mt = plant_matrices
    lat = lateral_dofs(rotor)
    M, K_t, B_f, Ki = mt["M"], mt["K_t"], mt["B_f"], mt["K_i"]
    N = M.shape[0]
    nb = B_f.shape[1] // 2
    if len(controllers) != nb:
        raise ArgumentError(f"give one controller per bearing ({nb}), got {len(controllers)}")
    # One realization per channel, ordered like the inputs: the x of every bearing, then the y.
    ss_list = [control.ss(c) for c in controllers]
    blocks = ss_list + ss_list
    nks = [b.nstates for b in blocks]
    Ak = sla.block_diag(*[np.asarray(b.A) for b in blocks]) if sum(nks) else np.zeros((0, 0))
    Bk = sla.block_diag(*[np.asarray(b.B).reshape(b.nstates, 1) for b in blocks]) if sum(nks) else np.zeros((0, 2 * nb))
    Ck = sla.block_diag(*[np.asarray(b.C).reshape(1, b.nstates) for b in blocks]) if sum(nks) else np.zeros((2 * nb, 0))
    Dk = np.diag([float(np.asarray(b.D).ravel()[0]) for b in blocks])
    if Ki.shape != (2 * nb, 2 * nb):
        raise ArgumentError("synchronous_response needs one input per bearing axis (a diagonal current gain)")
    Sel = B_f.T                                          # bearing readings (collocated)
    fin = np.zeros(N)
    fin[4 * force_node] = 1.0
    out = np.zeros(N)
    out[4 * response_node] = 1.0
    C_full, G_full = np.asarray(rotor.C(0.0)), np.asarray(rotor.G())
    Cl, Gl = C_full[np.ix_(lat, lat)], G_full[np.ix_(lat, lat)]
    nk = Ak.shape[0]
    res = np.empty(len(frequency), dtype=complex)
    for i, w in enumerate(np.asarray(frequency, dtype=float)):
        D = Cl + w * Gl
        A, B = _second_order(M, D, K_t, B_f @ Ki)
        # u = Ck z + Dk y, z' = Ak z + Bk y, y = Sel q
        n = 2 * N
        Acl = np.zeros((n + nk, n + nk))
        Acl[:n, :n] = A + B @ Dk @ np.hstack([Sel, np.zeros_like(Sel)])
        Acl[:n, n:] = B @ Ck
        Acl[n:, :n] = Bk @ np.hstack([Sel, np.zeros_like(Sel)])
        Acl[n:, n:] = Ak
        Bd = np.concatenate([np.zeros(N), np.linalg.solve(M, fin), np.zeros(nk)])
        Cd = np.concatenate([out, np.zeros(N + nk)])
        res[i] = Cd @ np.linalg.solve(1j * w * np.eye(n + nk) - Acl, Bd)
    return res


def ross_synchronous_response(rotor, ambs: Sequence[Any], frequency, force_node: int, response_node: int, *,
                              tabulated: bool = False) -> np.ndarray:
    """ROSS's own synchronous response of the rotor with ``ambs`` (``x_out / f_x,in``, m/N).

    Parameters
    ----------
    rotor : ross.Rotor
        Free-free shaft and disks.
    ambs : sequence of ross.MagneticBearingElement
        From :func:`to_ross_bearing`; ``frequency`` must be among their table frequencies.
    frequency : array_like, shape (N,)
        rad/s.
    force_node, response_node : int
    tabulated : bool
        ``True``: ``Rotor.run_freq_response`` on the rotor with the AMB elements as they are,
        i.e. with ROSS's smoothing-spline reading of their tables (see :func:`to_ross_bearing`).
        ``False`` (default): at each frequency, ROSS's ``Rotor.transfer_matrix`` of the rotor
        with the AMB's *tabulated* coefficients at that frequency as constant bearing
        coefficients, which is ROSS's computation without its table interpolation.

    Returns
    -------
    ndarray, complex, shape (N,)

    Examples
    --------
    See ``tests/test_ross.py``.
    """
    rs = _ross()
    freq = np.asarray(frequency, dtype=float)
    if tabulated:
        full = rs.Rotor(rotor.shaft_elements, rotor.disk_elements, list(rotor.bearing_elements) + list(ambs))
        fr = full.run_freq_response(speed_range=freq)
        nd = int(full.number_dof)
        return np.asarray(fr.freq_resp)[nd * response_node, nd * force_node, :]
    out = np.empty(freq.size, dtype=complex)
    for i, w in enumerate(freq):
        elements = []
        for amb in ambs:
            table = np.asarray(amb.frequency, dtype=float)
            j = int(np.argmin(np.abs(table - w)))
            if not math.isclose(table[j], w, rel_tol=1e-12, abs_tol=0.0):
                raise ArgumentError(f"frequency {w:.6g} rad/s is not a table frequency of {amb.tag}")
            coef = {key: float(np.asarray(getattr(amb, key))[j])
                    for key in ("kxx", "kxy", "kyx", "kyy", "cxx", "cxy", "cyx", "cyy")}
            elements.append(rs.BearingElement(n=amb.n, tag=amb.tag, **coef))
        full = rs.Rotor(rotor.shaft_elements, rotor.disk_elements, list(rotor.bearing_elements) + elements)
        nd = int(full.number_dof)
        out[i] = np.asarray(full.transfer_matrix(speed=w))[nd * response_node, nd * force_node]
    return out


@dataclass(frozen=True)
class FlexibleDesign:
    """A decentralized filtered PD from the sensors, designed on a flexible rotor's modal plant.

    Attributes
    ----------
    theta : ndarray, shape (2 q,)
        ``(kp_i, kd_i)`` per channel (A/m, A s/m).
    names : tuple of str
    cost : float
        The continuous loop's LQ cost ``tr(P W)`` at the design.
    start_cost : float
    abscissa : float
        Closed-loop spectral abscissa on the truncated plant (1/s).
    full_order_abscissa : float
        The same controller on the untruncated plant (1/s): negative means no spillover
        instability from the dropped modes.
    converged : bool
    controller : mancal.loop.controller.Controller
    truncation : str
    """

    theta: np.ndarray
    names: tuple[str, ...]
    cost: float
    start_cost: float
    abscissa: float
    full_order_abscissa: float
    converged: bool
    controller: Any = field(repr=False)
    truncation: str


def _pd_start(aug, par, k_s: float, k_i: float, mass: float) -> tuple[np.ndarray, float]:
    """The most stable of a grid of physically scaled PD gains (stiffness and damping ratio)."""
    from mancal.loop.augment import closed_loop

    best, best_a = None, math.inf
    for s in (0.7, 1.0, 1.5, 2.0, 3.0):            # closed-loop stiffness in units of k_s
        for zeta in (0.1, 0.2, 0.3, 0.5, 1.0):
            kp = -(1.0 + s) * k_s / k_i
            kd = -2.0 * zeta * math.sqrt(s * k_s * mass) / k_i
            th = np.tile([kp, kd], par.size // 2)
            a = float(np.max(np.linalg.eigvals(closed_loop(aug, par.K(th))).real))
            if a < best_a:
                best, best_a = th, a
    return best, best_a


def design_filtered_pd(flex: FlexiblePlant, *, tau: float = 1e-4, spec=None, theta0=None, mass: float | None = None,
                       max_iter: int = 60) -> FlexibleDesign:
    """Decentralized filtered PD from the sensor readings for a flexible rotor (continuous design).

    Each input (a bearing axis) is paired with the reading of the same axis at the sensor of
    the same index; ``C_i(s) = kp_i + kd_i s / (tau s + 1)``. The loop is the realistic one
    (:func:`mancal.loop.plant.realistic_plant`: amplifier and sensor dynamics of ``spec``) on
    the truncated modal plant; the cost weights the sensor displacements and the coil
    currents, from initial states ``I/n`` in the modal coordinates. The start, unless given,
    is the most stable of a grid of PD gains scaled by the bearings' ``k_s``, ``k_i`` and the
    rotor mass; it must stabilize.

    Parameters
    ----------
    flex : FlexiblePlant
    tau : float
        Derivative filter (s), fixed.
    spec : mancal.loop.elements.LoopSpec, optional
    theta0 : array_like, shape (2 q,), optional
    mass : float, optional
        Mass per bearing for the start's scaling (kg); default from the modal mass matrix.
    max_iter : int

    Returns
    -------
    FlexibleDesign

    Raises
    ------
    NumericalError
        No stabilizing start (naming the lowest abscissa found) or the descent failed.

    Examples
    --------
    See ``tests/test_ross.py`` (a design takes a few seconds).
    """
    from mancal.loop.augment import augment_plant, closed_loop, filtered_pd
    from mancal.loop.controller import controller_from_parametrization
    from mancal.loop.design import design_continuous
    from mancal.loop.elements import LoopSpec
    from mancal.loop.plant import realistic_plant

    spec = LoopSpec() if spec is None else spec
    rp = realistic_plant(flex.system, spec, positions=flex.positions)
    par = filtered_pd(rp.m, rp.q, tau)
    aug = augment_plant(rp, par.nk)
    mt = flex.matrices
    nb = mt["B_f"].shape[1] // 2
    # Bearing stiffness and current gain per axis, from the assembled matrices.
    K_t, K_free = mt["K_t"], mt.get("K_free")
    k_s = float(np.max(np.abs(np.diag(mt["B_f"].T @ (K_free - K_t) @ mt["B_f"])))) if K_free is not None else 1.0
    k_i = float(np.max(np.abs(np.diag(mt["K_i"]))))
    if mass is None:
        total = float(np.sum(mt["M"][0::4, 0::4]))   # x-translation block: the rotor mass
        mass = total / nb
    if theta0 is None:
        theta0, a0 = _pd_start(aug, par, k_s, k_i, mass)
        if a0 >= 0:
            raise NumericalError(f"no stabilizing decentralized PD found among the scaled starts (lowest spectral "
                                 f"abscissa {a0:.4g} 1/s); give theta0=")
    theta0 = np.asarray(theta0, dtype=float)
    T = rp.embedding()
    W = aug.initial_weight(T @ T.T / T.shape[1])
    res = design_continuous(aug, par, theta0, W, max_iter=max_iter)
    a = float(np.max(np.linalg.eigvals(closed_loop(aug, par.K(res.theta))).real))
    full, Cpos = flex.full_order()
    rpf = realistic_plant(full, spec, positions=Cpos)
    af = float(np.max(np.linalg.eigvals(closed_loop(augment_plant(rpf, par.nk), par.K(res.theta))).real))
    ctrl = controller_from_parametrization(par, res.theta, loop=spec, system="ross-modal")
    return FlexibleDesign(theta=res.theta, names=par.names, cost=float(res.J), start_cost=float(res.J0), abscissa=a,
                          full_order_abscissa=af, converged=bool(res.converged), controller=ctrl,
                          truncation=flex.truncation)


def _structural_minimal(siso):
    """Drop the states not reachable from the input or not reaching the output (sparsity graph).

    Exact for decentralized controllers, whose other channels' states are structurally
    disconnected from this channel (python-control's ``minreal`` needs slycot).
    """
    import control

    A, B, C, D = (np.asarray(siso.A), np.asarray(siso.B), np.asarray(siso.C), np.asarray(siso.D))
    n = A.shape[0]
    adj = A != 0
    reach = set(np.nonzero(B[:, 0] != 0)[0])
    frontier = list(reach)
    while frontier:
        j = frontier.pop()
        for i in np.nonzero(adj[:, j])[0]:
            if i not in reach:
                reach.add(int(i))
                frontier.append(int(i))
    observe = set(np.nonzero(C[0] != 0)[0])
    frontier = list(observe)
    while frontier:
        i = frontier.pop()
        for j in np.nonzero(adj[i])[0]:
            if j not in observe:
                observe.add(int(j))
                frontier.append(int(j))
    keep = sorted(reach & observe)
    if len(keep) == n:
        return siso
    if not keep:
        return control.ss([], [], [], D)
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D)


def channel_controller(controller, channel: int = 0, *, include_loop: bool = True):
    """One channel's SISO controller, a minimal state-space model, with the loop's analog elements.

    Parameters
    ----------
    controller : mancal.loop.controller.Controller
        A decentralized controller.
    channel : int
        Input and output index of the diagonal channel.
    include_loop : bool
        Put the amplifier and sensor of ``controller.loop`` in series (ROSS's element has only
        static amplifier and sensor gains).

    Returns
    -------
    control.StateSpace
        From the displacement (m) to the coil current (A). Kept in state space: the
        transfer-function form of the series connection has coefficients up to ``1e28`` and
        loses the resonances to cancellation; convert with ``control.ss2tf`` only for ROSS.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.interop.ross import channel_controller
    >>> par = filtered_pd(2, 2, tau=1e-4)
    >>> c = controller_from_parametrization(par, [-1e4, -20.0, -1e4, -20.0])
    >>> channel_controller(c, 0).nstates        # derivative filter, amplifier, sensor
    3
    """
    import control

    ss = controller.to_statespace()
    if not 0 <= channel < min(ss.ninputs, ss.noutputs):
        raise ArgumentError(f"channel must be in 0..{min(ss.ninputs, ss.noutputs) - 1}, got {channel}")
    siso = _structural_minimal(ss[channel, channel])
    if include_loop:
        amp, sen = controller.loop.amplifier, controller.loop.sensor
        wa, ws = -amp.pole, -sen.pole
        siso = control.series(control.ss([[-ws]], [[ws]], [[sen.gain]], [[0.0]]), siso,
                              control.ss([[-wa]], [[wa]], [[amp.gain]], [[0.0]]))
    return siso


def comparison_figure(frequency, mancal_response, ross_response, *, title: str = ""):
    """Bode magnitude and phase of mancal's and ROSS's responses, one figure.

    Parameters
    ----------
    frequency : array_like, shape (N,)
        rad/s.
    mancal_response, ross_response : array_like, complex, shape (N,)
    title : str

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import comparison_figure
    >>> w = np.linspace(1, 100, 5)
    >>> fig = comparison_figure(w, 1 / (1j * w + 1), 1 / (1j * w + 1))
    >>> len(fig.axes)
    2
    """
    from matplotlib.figure import Figure

    f = np.asarray(frequency, dtype=float) / (2 * math.pi)
    Hm, Hr = np.asarray(mancal_response), np.asarray(ross_response)
    fig = Figure(figsize=(7.0, 5.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogy(f, np.abs(Hm), "-", label="mancal (state space)")
    ax1.semilogy(f, np.abs(Hr), "--", label="ROSS (Rotor.transfer_matrix, its AMB coefficients)")
    ax1.set_ylabel("|x / f| (m/N)")
    ax1.legend()
    ax2.plot(f, np.degrees(np.angle(Hm)), "-")
    ax2.plot(f, np.degrees(np.angle(Hr)), "--")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency = rotor speed (Hz)")
    rel = float(np.max(np.abs(Hm - Hr) / np.abs(Hr)))
    fig.suptitle((title + "\n" if title else "") + f"largest relative difference {rel:.2e}")
    return fig
