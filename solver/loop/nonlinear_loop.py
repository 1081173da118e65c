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

The step ``S`` is a CasADi SX expression of the plant's ``rhs`` (``system.plant.casadi("rhs")``,
the plant protocol of :mod:`mancal.model.plant`; :func:`lawson_rk4` is the step above); the
response and its exact first and second derivatives in ``theta`` (of the recursion as
discretized) follow by forward sensitivities (:class:`mancal.loop.response.CasadiStepResponse`)::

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
>>> from mancal.loop.spec import load_spec
>>> from mancal.loop.nonlinear_loop import NonlinearSampledLoop
>>> from mancal.synthesis.spec_design import DesignSetup   # a spec's loop, parametrization and start
>>> st = DesignSetup(load_spec("proto-pd"), mancal.load_system("prototype"), True)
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
from mancal.loop.response import CasadiStepResponse

__all__ = ["NonlinearSampledLoop", "lawson_rk4"]


def lawson_rk4(N: Any, E: Any, E2: Any, h: float, y: Any, t: Any) -> Any:
    """One step of Lawson's integrating-factor RK4 (module docstring) of ``y' = L y + N(y, t)``.

    Parameters
    ----------
    N : callable
        ``(y, t) -> N(y, t)`` (CasADi or NumPy column vectors).
    E, E2 : casadi.DM or ndarray, shape (r, r)
        ``e^{L h}`` and ``e^{L h / 2}``.
    h : float
        Step (s).
    y, t
        State (r,) and time at the step's start.

    Returns
    -------
    The state at ``t + h`` (same kind as ``y``).

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.nonlinear_loop import lawson_rk4
    >>> E, E2 = np.array([[np.exp(-0.1)]]), np.array([[np.exp(-0.05)]])
    >>> y = lawson_rk4(lambda y, t: 0.0 * y + 1.0, E, E2, 0.1, np.zeros(1), 0.0)    # y' = -y + 1
    >>> bool(abs(float(y[0]) - (1.0 - np.exp(-0.1))) < 1e-8)           # fourth order: error ~h^5 / 2880
    True
    """
    k1 = N(y, t)
    k2 = N(E2 @ (y + (h / 2) * k1), t + h / 2)
    k3 = N(E2 @ y + (h / 2) * k2, t + h / 2)
    k4 = N(E @ y + h * (E2 @ k3), t + h)
    return E @ y + (h / 6) * (E @ k1 + 2 * (E2 @ (k2 + k3)) + k4)


class NonlinearSampledLoop:
    """The nonlinear sampled loop ``xbar_{k+1} = S(xbar_k, theta, t_k)`` over ``steps`` samples.

    Parameters
    ----------
    system : mancal.System
        With a nonlinear model (``system.plant``).
    plant : RealisticPlant
    loop : DiscreteAugmented
        The LTI sampled loop of the same plant (its controller, hold and delay rows are used).
    par : ControllerParametrization or mancal.loop.blocks.BlockStructure
        The discrete structure ``K(theta)`` (a nonaffine one enters the step as its CasADi
        expression, so the derivatives stay exact).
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
        if not getattr(system, "is_physical", False):
            raise ArgumentError(f"system {getattr(system, 'name', '?')!r} has no nonlinear model")
        rhs = system.plant.casadi("rhs")                                # (x, u, t) -> dx, parameters bound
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
        A, B = ca.DM(np.asarray(system.plant.A, dtype=float)), ca.DM(np.asarray(system.plant.B, dtype=float))
        ya, tt = ca.SX.sym("y", N + m), ca.SX.sym("t")
        x, i = ya[:n], ya[n:n + m]
        Nl = ca.vertcat(rhs(x, i, tt) - (ca.mtimes(A, x) + ca.mtimes(B, i)), ca.SX.zeros(N + m - n))
        Nf = ca.Function("mancal_nl_part", [ya, tt], [Nl])
        p = par.size
        X, th, tk = ca.SX.sym("X", self.nbar), ca.SX.sym("th", p), ca.SX.sym("tk")
        K = par.casadi_gain(th)              # affine, or a block structure's nonaffine map (exact AD)
        ub = ca.mtimes(K, ca.mtimes(ca.DM(loop.Cbar), X))
        lin = ca.mtimes(ca.DM(loop.Abar), X) + ca.mtimes(ca.DM(loop.Bbar), ub)   # controller, delay line
        u = X[N + (d - 1) * m:N + d * m] if d else ub[:m]                         # the held command
        y = ca.vertcat(X[:N], u)
        for s in range(int(substeps)):
            y = lawson_rk4(Nf, E, E2, h, y, tk + s * h)
        Xn = ca.vertcat(y[:N], lin[N:])
        self._engine = CasadiStepResponse(X, th, tk, Xn, self.t0 + self.Ts * np.arange(self.steps))
        self._p = p

    def response(self, par: ControllerParametrization, theta: Any, x0: Any, second: bool = True) -> PeriodicResponse:
        """The response ``x_k`` (``k = 0..steps``) from ``x0`` (nbar,) or a batch (b, nbar) with
        its exact derivatives (:class:`mancal.loop.response.CasadiStepResponse`).

        Returns
        -------
        PeriodicResponse
            ``X`` (..., steps + 1, nbar), ``dX`` (..., steps + 1, p, nbar), ``d2X``
            (..., steps + 1, p, p, nbar), ``...`` the batch of ``x0``.

        Examples
        --------
        See the module docstring.
        """
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self._p or par.size != self._p:
            raise ArgumentError(f"theta must have {self._p} entries, got {theta.size}")
        x0 = np.asarray(x0, dtype=float)
        if x0.ndim not in (1, 2) or x0.shape[-1] != self.nbar:
            raise ArgumentError(f"x0 must have {self.nbar} entries (loop states), got shape {x0.shape}")
        r = self._engine.response(theta, x0.reshape(-1, self.nbar), second)
        if x0.ndim == 2:
            return r
        return PeriodicResponse(X=r.X[0], dX=r.dX[0], d2X=None if r.d2X is None else r.d2X[0])

    @property
    def samples(self) -> int:
        """Constraint rows per initial point: the samples ``k = 0..steps``."""
        return self.steps + 1

    method = "nonlinear-trajectory"

    @property
    def horizon_s(self) -> float:
        """``steps Ts`` (s)."""
        return self.steps * self.Ts
