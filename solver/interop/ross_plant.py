"""Flexible rotors from ROSS: the modal plant of a ROSS rotor with mancal's bearings.

See :mod:`mancal.interop.ross` for the model and its conventions.
"""
from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla

from mancal.errors import ArgumentError, NumericalError, ParameterError
from mancal.model.package import bearing_figures
from mancal.model.params import MatrixSystemParameters
from mancal.model.systems import load_system

__all__ = ["MU0_ROSS", "STRUCTURAL_DAMPING", "BearingCoefficients", "bearing_coefficients", "FlexiblePlant",
           "ExampleRotor", "example_rotor", "lateral_dofs", "rotor_plant", "import_ross", "second_order_system"]

#: ROSS's vacuum permeability (hard-coded in its MagneticBearingElement).
MU0_ROSS = 4.0 * math.pi * 1e-7
_LATERAL = (0, 1, 3, 4)
#: Stiffness-proportional damping of the example rotor's shaft (s).
STRUCTURAL_DAMPING = 1e-5   # x, y, alpha, beta among ROSS's six node DOFs


@contextlib.contextmanager
def _native_stdout_silenced():
    """Send what C code prints to standard output while the block runs to the null device.

    ROSS's thermodynamics dependency (CoolProp) prints a dozen lines about the REFPROP library
    from C on its first import; they would land in a command's output. The C library's buffer
    is flushed before the descriptor is restored, so nothing printed inside leaks out later.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):  # pragma: no cover - no C library to flush
            pass
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def import_ross():
    """The ``ross`` module, or an error saying how to install it (an optional extra).

    Its first import is made quiet: the banner and warnings its dependencies print about an
    optional fluid-property library that mancal does not use stay out of the output.

    Returns
    -------
    module
        ``ross``.

    Examples
    --------
    >>> import_ross().__name__  # doctest: +SKIP
    'ross'
    """
    if "ross" in sys.modules:
        return sys.modules["ross"]
    try:
        with _native_stdout_silenced(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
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
        A, B = second_order_system(mt["M"], mt["D"], mt["K_t"], mt["B_f"] @ mt["K_i"])
        Cs = mt["C_s"]
        N = mt["M"].shape[0]
        Cpos = np.hstack([Cs, np.zeros_like(Cs)])
        Q = np.zeros((2 * N, 2 * N))
        Q[:N, :N] = Cs.T @ Cs
        return _matrix_system("ross-full-order", A, B, Q, np.eye(B.shape[1])), Cpos


def second_order_system(M: np.ndarray, D: np.ndarray, K: np.ndarray, Bq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``M q'' + D q' + K q = Bq u`` with the state ``[q; q']``.

    Parameters
    ----------
    M, D, K : ndarray, shape (N, N)
        Mass, damping (with gyroscopics) and stiffness matrices.
    Bq : ndarray, shape (N, m)
        Input matrix of the generalized forces.

    Returns
    -------
    A : ndarray, shape (2N, 2N)
    B : ndarray, shape (2N, m)

    Examples
    --------
    >>> import numpy as np
    >>> A, B = second_order_system(np.eye(1), np.zeros((1, 1)), np.eye(1), np.ones((1, 1)))
    >>> A.tolist(), B.tolist()
    ([[0.0, 1.0], [-1.0, -0.0]], [[0.0], [1.0]])
    """
    N = M.shape[0]
    Mi_K = np.linalg.solve(M, K)
    Mi_D = np.linalg.solve(M, D)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi_K, -Mi_D]])
    B = np.vstack([np.zeros_like(Bq), np.linalg.solve(M, Bq)])
    return A, B


def _matrix_system(name: str, A, B, Q, R):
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


def _lateral_matrices(rotor, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M``, ``K`` and ``D = C + speed G`` of the lateral DOFs (N, N); refuses a coupled rotor."""
    lat = lateral_dofs(rotor)
    M_full, K_full, C_full, G_full = (np.asarray(rotor.M(speed)), np.asarray(rotor.K(speed)),
                                      np.asarray(rotor.C(speed)), np.asarray(rotor.G()))
    other = np.setdiff1d(np.arange(M_full.shape[0]), lat)
    coupling = max(float(np.abs(X[np.ix_(lat, other)]).max(initial=0.0)) for X in (M_full, K_full, C_full, G_full))
    if coupling > 0.0:
        raise NumericalError(f"this rotor couples its lateral DOFs to the axial/torsional ones (largest entry "
                             f"{coupling:.3g}); the lateral plant would not be exact")
    sel = np.ix_(lat, lat)
    return M_full[sel], K_full[sel], C_full[sel] + speed * G_full[sel]


def _bearing_matrices(bearings: Sequence[BearingCoefficients]) -> tuple[np.ndarray, np.ndarray]:
    """The bearings' negative stiffness ``Ks`` (2 nb, 2 nb) and current gain ``Ki`` (2 nb, inputs)."""
    nb = len(bearings)
    Ks = np.zeros((2 * nb, 2 * nb))
    for j, b in enumerate(bearings):
        idx = [j, nb + j]
        Ks[np.ix_(idx, idx)] = b.stiffness
    diagonal = all(b.current_gain.shape == (2, 2) and b.current_gain[0, 1] == 0 and b.current_gain[1, 0] == 0
                   for b in bearings)
    if diagonal:
        Ki = np.zeros((2 * nb, 2 * nb))
        for j, b in enumerate(bearings):
            Ki[j, j] = b.current_gain[0, 0]
            Ki[nb + j, nb + j] = b.current_gain[1, 1]
        return Ks, Ki
    mcount = sum(b.current_gain.shape[1] for b in bearings)
    Ki = np.zeros((2 * nb, mcount))
    col = 0
    for j, b in enumerate(bearings):
        mb = b.current_gain.shape[1]
        Ki[j, col:col + mb] = b.current_gain[0]
        Ki[nb + j, col:col + mb] = b.current_gain[1]
        col += mb
    return Ks, Ki


def _kept_modes(K_t: np.ndarray, M: np.ndarray, max_frequency: float | None,
                modes: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Eigenvalues, mode shapes and frequencies (Hz), unstable first then by frequency, and how many are kept."""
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
    if keep == 0:
        raise ArgumentError(f"no mode below max_frequency = {max_frequency} Hz")
    return lam, Phi, freq, keep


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
    M, K, D = _lateral_matrices(rotor, speed)
    n_nodes = len(rotor.nodes)
    nodes = [b.node for b in bearings]
    if len(set(nodes)) != len(nodes):
        raise ParameterError("two bearings at the same node")
    B_f = _node_rows(nodes, n_nodes, "bearing").T             # forces at the bearing nodes; rows [x_b...; y_b...]
    Ks, Ki = _bearing_matrices(bearings)
    K_t = K - B_f @ Ks @ B_f.T
    C_s = _node_rows(list(sensor_nodes), n_nodes, "sensor")
    if C_s.shape[0] == 0:
        raise ArgumentError("sensor_nodes: at least one sensor node is needed")
    lam, Phi, freq, keep = _kept_modes(K_t, M, max_frequency, modes)
    unstable = int(np.sum(lam[:keep] < 0))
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
    rs = import_ross()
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


