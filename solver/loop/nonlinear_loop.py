"""The sampled realistic loop on the nonlinear model, with exact parameter sensitivities.

On the nonlinear model the rotor obeys ``x' = f(x, i, t)`` (the bearings' network forces,
quadratic in the coil currents, with the ``2 w`` ripple); amplifier and sensors are linear as
in :mod:`mancal.loop.plant`. With the command held over each sample the loop is the
recursion ``xbar_{k+1} = S(xbar_k, theta, t_k)``: the discrete controller, hold and delay line
as in :mod:`mancal.loop.sampled`, the plant part advanced over the sample by ``substeps``
steps of Lawson's integrating-factor Runge-Kutta method of order four on
``xp' = L xp + B u + N(xp, t)`` -- ``L`` the LTI realistic plant (advanced exactly by its
matrix exponential, so the fast sensor and amplifier poles cost no accuracy) and
``N = [f(x, i, t) - (A x + B i); 0; 0]`` the part of the rotor's dynamics the averaged model
leaves out::

    k1 = N(y, t)                     k2 = N(E2 (y + h/2 k1), t + h/2)
    k3 = N(E2 y + h/2 k2, t + h/2)   k4 = N(E y + h E2 k3, t + h)
    y+ = E y + h/6 (E k1 + 2 E2 (k2 + k3) + k4)     (E = e^{L h}, E2 = e^{L h/2})

The step ``S`` is a CasADi SX function of the model's generated ``rhs``; the response and its
exact first and second derivatives in ``theta`` (of the recursion as discretized) follow by
forward sensitivities::

    dX_{k+1}      = S_X dX_k + S_theta
    d2X_{k+1,ij}  = S_X d2X_{k,ij} + d/dz (S_X D_i + S_theta_i) . [dX_{k,j}; e_j]

(``z = [X; theta]``, ``D_i = dX_{k,i}`` held fixed in the derivative), each term one call of a
mapped CasADi function over all samples. The integrator's error against ``solve_ivp``
(``DOP853``, ``rtol = 1e-9``) is about ``1e-5`` relative at two substeps (the tests).

What it proves: the sampled response of this discretized nonlinear loop over the horizon,
from the given initial states. There is no invariance argument on the nonlinear model
(SPEC 9.3): simulate.

Examples
--------
>>> import mancal, numpy as np
>>> from mancal.loop.spec import load_spec, _Setup
>>> from mancal.loop.nonlinear_loop import NonlinearSampledLoop
>>> st = _Setup(load_spec("proto-pd"), mancal.load_system("prototype"), True)
>>> nl = NonlinearSampledLoop(st.system, st.plant, st.loop, st.par, st.spec.loop.digital, steps=5)
>>> r = nl.response(st.par, st.theta0, st.x0)
>>> r.X.shape, r.dX.shape, r.d2X.shape
((6, 24), (6, 4, 24), (6, 4, 4, 24))
"""
from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from mancal.errors import ArgumentError
from mancal.loop.augment import ControllerParametrization
from mancal.loop.elements import DigitalSpec
from mancal.loop.periodic import PeriodicResponse

__all__ = ["NonlinearSampledLoop", "casadi_rhs"]


def casadi_rhs(system: Any) -> tuple[Any, Any]:
    """The CasADi ``rhs(x, u, t, p)`` of a system's nonlinear model and its parameter vector.

    Raises
    ------
    ArgumentError
        The system has no nonlinear model.

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.nonlinear_loop import casadi_rhs
    >>> f, p = casadi_rhs(mancal.load_system("prototype"))
    >>> f.n_in(), p.shape
    (4, (22, 1))
    """
    import casadi as ca

    plant = getattr(system, "plant", None)
    if not system.is_physical:
        raise ArgumentError(f"system {getattr(system, 'name', '?')!r} has no nonlinear model")
    package = getattr(plant, "package", None)
    if package is not None:                     # a generated model package
        module = package.casadi_model
    else:                                       # the shipped generated model
        from mancal.generated import casadi_model

        module = casadi_model
    return module.function("rhs"), ca.DM(np.asarray(plant.p, dtype=float))


class NonlinearSampledLoop:
    """The nonlinear sampled loop ``xbar_{k+1} = S(xbar_k, theta, t_k)`` over ``steps`` samples.

    Parameters
    ----------
    system : mancal.System
        With a nonlinear model (``system.plant``).
    plant : RealisticPlant
    loop : DiscreteAugmented
        The LTI sampled loop of the same plant (its controller, hold and delay rows are used).
    par : ControllerParametrization
        The discrete structure ``K(theta)``.
    digital : DigitalSpec
    steps : int
    substeps : int
        Lawson RK4 steps per sample.
    t0 : float
        Time of the first sample (s).

    Attributes
    ----------
    steps, nbar, nk : int
    Ts, t0 : float

    Examples
    --------
    See the module docstring.
    """

    def __init__(self, system: Any, plant: Any, loop: Any, par: ControllerParametrization, digital: DigitalSpec, *,
                 steps: int, substeps: int = 2, t0: float = 0.0):
        import casadi as ca

        if isinstance(steps, bool) or int(steps) != steps or steps < 1:
            raise ArgumentError(f"steps must be a whole number >= 1, got {steps!r}")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ArgumentError(f"substeps must be a whole number >= 1, got {substeps!r}")
        rhs, pv = casadi_rhs(system)
        self.steps, self.Ts, self.t0 = int(steps), float(digital.Ts), float(t0)
        self.nk, self.m, self.q = loop.nk, loop.m, loop.q
        self.nbar = loop.Abar.shape[0]
        N, m = plant.B.shape
        n = plant.n
        d = digital.delay_samples
        h = self.Ts / int(substeps)
        La = np.zeros((N + m, N + m))
        La[:N, :N] = plant.A
        La[:N, N:] = plant.B
        E, E2 = ca.DM(scipy.linalg.expm(La * h)), ca.DM(scipy.linalg.expm(La * (h / 2)))
        A, B = ca.DM(np.asarray(system.A, dtype=float)), ca.DM(np.asarray(system.B, dtype=float))
        ya, tt = ca.SX.sym("y", N + m), ca.SX.sym("t")
        x, i = ya[:n], ya[n:n + m]
        Nl = ca.vertcat(rhs(x, i, tt, pv) - (ca.mtimes(A, x) + ca.mtimes(B, i)), ca.SX.zeros(N + m - n))
        Nf = ca.Function("mancal_nl_part", [ya, tt], [Nl])

        def lawson(y: Any, t: Any) -> Any:
            k1 = Nf(y, t)
            k2 = Nf(ca.mtimes(E2, y + (h / 2) * k1), t + h / 2)
            k3 = Nf(ca.mtimes(E2, y) + (h / 2) * k2, t + h / 2)
            k4 = Nf(ca.mtimes(E, y) + h * ca.mtimes(E2, k3), t + h)
            return ca.mtimes(E, y) + (h / 6) * (ca.mtimes(E, k1) + 2 * ca.mtimes(E2, k2 + k3) + k4)

        p = par.size
        X, th, tk = ca.SX.sym("X", self.nbar), ca.SX.sym("th", p), ca.SX.sym("tk")
        K: Any = ca.DM(par.K0)
        for j in range(p):
            K = K + th[j] * ca.DM(par.E[j])
        ub = ca.mtimes(K, ca.mtimes(ca.DM(loop.Cbar), X))
        lin = ca.mtimes(ca.DM(loop.Abar), X) + ca.mtimes(ca.DM(loop.Bbar), ub)   # controller, delay line
        u = X[N + (d - 1) * m:N + d * m] if d else ub[:m]                         # the held command
        y = ca.vertcat(X[:N], u)
        for s in range(int(substeps)):
            y = lawson(y, tk + s * h)
        Xn = ca.vertcat(y[:N], lin[N:])
        # forward sensitivities carried through the step: the state is [X, dX (nb x p),
        # d2X (nb x p(p+1)/2, pairs a <= b)]; dX+ = S_z [dX; I], d2X+ = S_X d2X + S_zz[Dz_a, Dz_b]
        z = ca.vertcat(X, th)
        D = ca.SX.sym("D", self.nbar, p)
        Dz = ca.vertcat(D, ca.SX.eye(p))
        G = ca.jtimes(Xn, z, Dz)                                            # (nb, p): S_z Dz
        pairs = [(a, b) for a in range(p) for b in range(a, p)]
        D2 = ca.SX.sym("D2", self.nbar, len(pairs))
        T = ca.horzcat(*[ca.jtimes(G[:, a], z, Dz[:, b]) for a, b in pairs])  # S_zz[Dz_a, Dz_b]
        H2 = ca.jtimes(Xn, X, D2) + T                                       # S_X d2X + ...
        S = ca.Function("mancal_nl_step", [X, th, tk], [Xn])
        S1 = ca.Function("mancal_nl_step1", [ca.horzcat(X, D), th, tk], [ca.horzcat(Xn, G)])
        S2 = ca.Function("mancal_nl_step2", [ca.horzcat(X, D, D2), th, tk], [ca.horzcat(Xn, G, H2)])
        self._maps = {0: S.mapaccum("mancal_nl_traj", self.steps), 1: S1.mapaccum("mancal_nl_traj1", self.steps),
                      2: S2.mapaccum("mancal_nl_traj2", self.steps)}
        self._pairs = pairs
        self._tk = self.t0 + self.Ts * np.arange(self.steps)
        self._p = p

    def response(self, par: ControllerParametrization, theta: Any, x0: Any, second: bool = True) -> PeriodicResponse:
        """The response ``x_k`` (``k = 0..steps``) from ``x0`` with its exact derivatives.

        Returns
        -------
        PeriodicResponse
            ``X`` (steps + 1, nbar), ``dX`` (steps + 1, p, nbar), ``d2X`` (steps + 1, p, p, nbar).

        Examples
        --------
        See the module docstring.
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        p, K, nb = self._p, self.steps, self.nbar
        if theta.size != p or par.size != p:
            raise ArgumentError(f"theta must have {p} entries, got {theta.size}")
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.size != nb:
            raise ArgumentError(f"x0 must have {nb} entries (loop states), got {x0.size}")
        TH = np.repeat(theta[:, None], K, axis=1)
        tk = self._tk[None, :]
        order = 2 if second else 1
        w = 1 + p + (len(self._pairs) if second else 0)                # columns per step
        Z0 = np.zeros((nb, w))
        Z0[:, 0] = x0
        Z = np.asarray(self._maps[order](Z0, TH, tk)).reshape(nb, K, w).transpose(1, 0, 2)   # (K, nb, w)
        Z = np.concatenate([Z0[None], Z])                               # (K + 1, nb, w)
        X = Z[:, :, 0].copy()
        dX = Z[:, :, 1:1 + p].transpose(0, 2, 1).copy()                 # (K + 1, p, nb)
        d2X = None
        if second:
            d2X = np.empty((K + 1, p, p, nb))
            for c, (a, b) in enumerate(self._pairs):
                d2X[:, a, b] = Z[:, :, 1 + p + c]
                d2X[:, b, a] = Z[:, :, 1 + p + c]
        return PeriodicResponse(X=X, dX=dX, d2X=d2X)

    @property
    def samples(self) -> int:
        """Constraint rows per initial point: the samples ``k = 0..steps``."""
        return self.steps + 1

    method = "nonlinear-trajectory"

    @property
    def horizon_s(self) -> float:
        """``steps Ts`` (s)."""
        return self.steps * self.Ts
