"""A model package's bearings at the centre and bias: their figures and load capacity; and at
the loaded operating point (:mod:`mancal.model.operating_point`): currents, flux densities,
remaining capacity, stiffness and current gain beside the centre's (:func:`loaded_figures`).

See :mod:`mancal.model.package` for the package contract (``bearings[*].functions``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mancal.errors import ArgumentError, ParameterError
from mancal.model.operating_point import LOAD_DIRECTIONS, bearing_states, remaining_capacity
from mancal.model.package_plant import PackagePlant

__all__ = ["BearingReport", "LoadedBearingReport", "bearing_figures", "loaded_figures", "load_capacity"]


@dataclass(frozen=True, eq=False)
class BearingReport:
    """A package bearing's figures at the centre and bias, SI units.

    Attributes
    ----------
    name : str
    stiffness : ndarray, shape (2, 2)
        ``df/dq`` (N/m; positive diagonal: the magnets pull the rotor off centre).
    current_gain : ndarray, shape (2, m_b)
        ``df/du`` (N/A).
    inductance : ndarray, shape (n_coils, n_coils)
        Coil inductance matrix (H).
    flux_density : ndarray, shape (n_poles,)
        Signed pole flux density at bias (T).
    bias_force : ndarray, shape (2,)
        Force at the centre with the bias currents (N).
    load_capacity : float
        Largest force (N) the centred bearing can produce in its weakest direction with every
        pole at ``|B_k| <= B_sat`` (see :func:`load_capacity`); ``nan`` without the bearing's
        ``force``/``pole_flux_density`` functions.
    load_capacity_over : str
        ``"inputs"`` (coil currents by the bearing's current law) or ``"coil currents"``
        (free coil currents: no current law in the manifest, or a time-periodic package, whose
        ``force_<b>`` takes the instantaneous magnetizing currents).
    B_sat : float
        Saturation flux density (T).
    """

    name: str
    stiffness: np.ndarray
    current_gain: np.ndarray
    inductance: np.ndarray
    flux_density: np.ndarray
    bias_force: np.ndarray
    load_capacity: float
    load_capacity_over: str
    B_sat: float

    def to_dict(self) -> dict:
        return {"name": self.name, "stiffness": self.stiffness, "current_gain": self.current_gain,
                "inductance": self.inductance, "flux_density": self.flux_density, "bias_force": self.bias_force,
                "load_capacity": self.load_capacity, "load_capacity_over": self.load_capacity_over,
                "B_sat": self.B_sat}


def _quadratic_structure(force, flux, n_coils: int, scale: float, src: str):
    """``f_r(i) = 1/2 i' H_r i`` and ``B(i) = D i`` at the centre, read off the package's functions.

    At the centre the network is linear in the MMFs, so the pole flux densities are linear and
    the forces quadratic in the coil currents: ``H_r[a, b] = f_r(e_a + e_b) - f_r(e_a) - f_r(e_b)``
    and ``H_r[a, a] = 2 f_r(e_a)`` (unit currents ``scale`` A, then rescaled). The structure is
    checked at random currents (1e-8 relative); ``None`` when it does not hold.
    """
    E = np.eye(n_coils) * scale
    f1 = np.array([force(E[a]) for a in range(n_coils)])                    # (c, 2)
    H = np.zeros((2, n_coils, n_coils))
    for a in range(n_coils):
        H[:, a, a] = 2 * f1[a]
        for c in range(a + 1, n_coils):
            H[:, a, c] = H[:, c, a] = force(E[a] + E[c]) - f1[a] - f1[c]
    H /= scale ** 2
    D = np.array([flux(E[a]) for a in range(n_coils)]).T / scale                # (poles, c)
    rng = np.random.default_rng(1)
    for _ in range(3):
        i = rng.normal(0, scale, n_coils)
        f_true, b_true = force(i), flux(i)
        f_fit = 0.5 * np.einsum("a,rab,b->r", i, H, i)
        if (np.max(np.abs(f_fit - f_true)) > 1e-8 * (np.max(np.abs(f_true)) + 1e-300)
                or np.max(np.abs(D @ i - b_true)) > 1e-8 * (np.max(np.abs(b_true)) + 1e-300)):
            return None
    return H, D


def load_capacity(force, flux, bias: np.ndarray, control: np.ndarray, B_sat: float, directions: int = 72,
                  starts: int = 4, seed: int = 0) -> tuple[float, np.ndarray]:
    """Largest centred-rotor force in each direction with every pole at ``|B_k| <= B_sat`` (N).

    For each direction ``d`` maximizes ``d . f(bias + C u)`` over ``u`` subject to
    ``|B_k(bias + C u)| <= B_sat``, by SLSQP from ``u = 0`` and ``starts`` random points (as
    :meth:`mancal.derive.topology.TopologyModel.load_capacity`, on the package's NumPy functions,
    no SymPy). When the force is quadratic and the flux densities linear in the currents (a
    linear network at the centre, checked), the objective and constraints use that structure
    with exact gradients; otherwise the functions directly, with finite-difference gradients.
    The problem is not convex in general: the figures are the best found, a lower bound.

    Parameters
    ----------
    force : callable ``i -> (2,)``
        Force (N) at the centre for coil currents ``i`` (A).
    flux : callable ``i -> (n_poles,)``
        Pole flux densities (T) at the centre.
    bias : ndarray, shape (n_coils,)
        Bias currents (A).
    control : ndarray, shape (n_coils, k)
        ``i = bias + control @ u``; the identity with zero bias optimizes the coil currents freely.
    B_sat : float
        Saturation flux density (T).
    directions, starts, seed : int
        Evenly spaced directions; random starts per direction and their seed.

    Returns
    -------
    capacity : float
        The minimum over the directions (N).
    per_direction : ndarray, shape (directions,)
        The capacity found along each direction (N), counterclockwise from ``+x``.

    Examples
    --------
    One pole pair on the x axis (unit areas and gaps, no y force): the force is
    ``(i_1^2 - i_2^2) / 2`` and ``B_k = i_k``, so with ``B_sat = 1`` it reaches ``1/2`` N along
    ``+x`` and ``-x`` and nothing along ``y``:

    >>> force = lambda i: np.array([0.5 * (i[0] ** 2 - i[1] ** 2), 0.0])
    >>> cap, per = load_capacity(force, lambda i: np.asarray(i, float), np.zeros(2), np.eye(2), 1.0, directions=4)
    >>> [round(float(v), 6) + 0.0 for v in per]
    [0.5, 0.0, 0.5, 0.0]
    """
    from scipy.optimize import minimize

    bias = np.asarray(bias, dtype=float)
    C = np.asarray(control, dtype=float)
    scale = max(1.0, float(np.max(np.abs(bias))) if bias.size else 1.0)
    structure = _quadratic_structure(force, flux, bias.size, scale, "")
    free = not np.any(bias)
    if free:
        # No bias: u = 0 is a stationary point of the quadratic force (zero gradient), where
        # SLSQP stops at once. Start instead from random currents of the size that brings a
        # pole to about B_sat, and try more of them.
        D0 = structure[1] if structure is not None else np.array(
            [flux(scale * e) for e in np.eye(bias.size)]).T / scale
        gain = float(np.max(np.linalg.norm(D0 @ C, axis=1))) if D0.size else 0.0
        scale = B_sat / gain if gain > 0 else scale
        starts = max(starts, 8)
    rng = np.random.default_rng(seed)
    out = np.empty(directions)
    for j in range(directions):
        a = 2 * np.pi * j / directions
        dvec = np.array([np.cos(a), np.sin(a)])
        if structure is not None:
            H = np.tensordot(dvec, structure[0], axes=(0, 0))
            D = structure[1]
            obj = (lambda u, H=H: -0.5 * (bias + C @ u) @ H @ (bias + C @ u))
            jac = (lambda u, H=H: -(C.T @ H @ (bias + C @ u)))
            Bf = (lambda u: D @ (bias + C @ u))
            cons = [{"type": "ineq", "fun": lambda u: B_sat - Bf(u), "jac": lambda u: -D @ C},
                    {"type": "ineq", "fun": lambda u: B_sat + Bf(u), "jac": lambda u: D @ C}]
        else:
            obj = (lambda u, dvec=dvec: -float(dvec @ force(bias + C @ u)))
            jac = None
            Bf = (lambda u: np.asarray(flux(bias + C @ u), dtype=float))
            cons = [{"type": "ineq", "fun": lambda u: B_sat - Bf(u)},
                    {"type": "ineq", "fun": lambda u: B_sat + Bf(u)}]
        best = -np.inf
        for s in range(starts + 1):
            u0 = np.zeros(C.shape[1]) if s == 0 and not free else rng.normal(0, scale, C.shape[1])
            res = minimize(obj, u0, jac=jac, constraints=cons, method="SLSQP", options={"maxiter": 200})
            # SLSQP meets its constraints to about 1e-8 relative; 1e-6 accepts that.
            if np.all(np.abs(Bf(res.x)) <= B_sat * (1 + 1e-6)):
                best = max(best, -float(res.fun))
        out[j] = best
    return float(np.min(out)), out


def bearing_figures(system, directions: int = 72) -> list[BearingReport]:
    """Figures of every bearing of a model-package system at the centre and bias.

    Parameters
    ----------
    system : System
        A system of a model package (``mancal.load_system(DIR)``).
    directions : int
        Directions of the load-capacity search.

    Returns
    -------
    list of BearingReport
        One per bearing: stiffness (N/m), current gain (N/A), inductance (H), bias flux
        densities (T), bias force and load capacity (N).

    Raises
    ------
    ArgumentError
        ``system`` is not a model package.
    ParameterError
        A pole's flux density at bias exceeds the bearing's ``B_sat`` (the message names the
        bearing and the pole), or a figure is not finite.

    Examples
    --------
    The prototype assembled as a package has no per-bearing functions (a generated package has):

    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> bearing_figures(mancal.load_system(write_test_package(tempfile.mkdtemp())))
    []
    """
    params = getattr(system, "parameters", None)
    if not getattr(system, "is_package", False):
        raise ArgumentError(f"bearing figures need a model-package system, not {getattr(system, 'name', system)!r}")
    pkg, p = params.package, np.asarray(params.values, dtype=float)
    plant = PackagePlant(params)
    out = []
    for b in pkg.bearings:
        def fig(role: str, *args, b=b):
            fname = b.functions.get(role)
            if fname is None:
                raise ParameterError(f"model package {pkg.name!r}: bearing {b.name!r} lists no {role} function")
            return plant.call(fname, *args)

        Bk = fig("flux_density", p).reshape(-1)
        over = [f"poles[{k}] ({b.poles[k].get('angle', '?')} deg) has |B| = {abs(v):.3g} T at bias"
                for k, v in enumerate(Bk) if abs(v) > b.B_sat]
        if over:
            raise ParameterError(f"{params.name}: bearing {b.name!r}: {'; '.join(over)}, above B_sat = {b.B_sat:g} T")
        cap, over_what = math.nan, "inputs"
        if "force" in b.functions and "pole_flux_density" in b.functions:
            q0 = np.zeros(2)
            fforce = (lambda i, b=b: fig("force", q0, np.asarray(i, dtype=float), p).reshape(2))
            fflux = (lambda i, b=b: fig("pole_flux_density", q0, np.asarray(i, dtype=float), p).reshape(-1))
            # Through the magnetizing circuit the currents that enter force_<b> are the
            # instantaneous magnetizing currents, not bias + C u: search over them freely.
            if b.bias is not None and b.control is not None and not pkg.time_periodic:
                bias = np.array([params[name] for name in b.bias])
                control = b.control
            else:
                bias, control, over_what = np.zeros(len(b.coils)), np.eye(len(b.coils)), "coil currents"
            cap = load_capacity(fforce, fflux, bias, control, b.B_sat, directions=directions)[0]
        out.append(BearingReport(
            name=b.name, stiffness=fig("stiffness", p).reshape(2, 2),
            current_gain=fig("current_gain", p).reshape(2, -1), inductance=fig("inductance", p).reshape(
                len(b.coils), len(b.coils)), flux_density=Bk, bias_force=fig("bias_force", p).reshape(2),
            load_capacity=cap, load_capacity_over=over_what, B_sat=b.B_sat))
    return out


@dataclass(frozen=True, eq=False)
class LoadedBearingReport:
    """A package bearing at the loaded operating point, SI units.

    Attributes
    ----------
    name : str
    inputs : tuple of str
    u : ndarray
        The bearing's operating inputs (A).
    currents : ndarray
        Coil currents there (A).
    flux_density : ndarray
        Pole flux densities there (T).
    B_sat : float
    force : ndarray, shape (2,)
        The bearing's force on the rotor (N).
    capacity : dict
        Direction (``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``) -> the largest extra force (N) there.
    capacity_limit : dict
        Direction -> what limits it, in words.
    stiffness, stiffness_centre : ndarray, shape (2, 2)
        ``df/dq`` (N/m) at the operating point and at the centre with bias.
    current_gain, current_gain_centre : ndarray, shape (2, m_b)
        ``df/du`` (N/A) likewise.
    """

    name: str
    inputs: tuple[str, ...]
    u: np.ndarray
    currents: np.ndarray
    flux_density: np.ndarray
    B_sat: float
    force: np.ndarray
    capacity: dict
    capacity_limit: dict
    stiffness: np.ndarray
    stiffness_centre: np.ndarray
    current_gain: np.ndarray
    current_gain_centre: np.ndarray

    def to_dict(self) -> dict:
        return {"name": self.name, "inputs": list(self.inputs), "u": self.u, "currents": self.currents,
                "flux_density": self.flux_density, "B_sat": self.B_sat, "force": self.force,
                "capacity": dict(self.capacity), "capacity_limit": dict(self.capacity_limit),
                "stiffness": self.stiffness, "stiffness_centre": self.stiffness_centre,
                "current_gain": self.current_gain, "current_gain_centre": self.current_gain_centre}


def loaded_figures(system) -> list[LoadedBearingReport]:
    """Every bearing of a loaded package's system at its operating point.

    Parameters
    ----------
    system : System
        A system whose plant is a :class:`~mancal.model.loaded_plant.LoadedPlant` (a package
        whose machine states gravity or bearing loads).

    Returns
    -------
    list of LoadedBearingReport
        Empty where the plant is linearised at the centre (no loads) or time-periodic.

    Examples
    --------
    >>> import tempfile, mancal
    >>> from mancal.model.package import write_test_package
    >>> loaded_figures(mancal.load_system(write_test_package(tempfile.mkdtemp())))
    []
    """
    plant = getattr(system, "plant", None)
    base, point = getattr(plant, "base", None), getattr(plant, "point", None)
    if base is None or point is None or base.time_periodic:
        return []
    caps = {c.bearing: c for c in remaining_capacity(base, point)}
    out = []
    for st in bearing_states(base, point):
        cap = caps[st.name]
        out.append(LoadedBearingReport(
            name=st.name, inputs=st.inputs, u=st.u, currents=st.currents, flux_density=st.flux_density,
            B_sat=st.B_sat, force=st.force, capacity={d: cap.force[d] for d, _ in LOAD_DIRECTIONS},
            capacity_limit={d: cap.limits[d] for d, _ in LOAD_DIRECTIONS}, stiffness=st.stiffness,
            stiffness_centre=st.stiffness_centre, current_gain=st.gain, current_gain_centre=st.gain_centre))
    return out
