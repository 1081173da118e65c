"""The worst-case criterion ``lambda_max(P)`` (SPEC section 5.3) and its derivatives.

``max_{|x0| = 1} x0' P x0 = lambda_max(P)`` is a nonsmooth function of the gain: it is
differentiable exactly where the largest eigenvalue of ``P`` is simple. There, with the unit
eigenvector ``v`` and the other eigenpairs ``(lambda_j, v_j)`` of ``Pd = D P D``,

    d lambda / d theta_k   = v' D dP_k D v            = <dP_k, w w'>,  w = D v,
    d2 lambda / dth_k dth_l = v' D d2P_kl D v + 2 sum_j (v_j' D dP_k D v)(v_j' D dP_l D v) / (lambda - lambda_j),

so the first term is the Hessian of the trace criterion with ``W = w w'`` (the second-order
adjoint of :mod:`mancal.nlp.lqcost`) and the second needs the ``k`` sensitivities ``dP_k``.
``D`` is the diagonal map from the problem's (scaled) coordinates to the physical ones: the
criterion is the eigenvalue of the *physical* ``P``.

:class:`LambdaMaxCost` is a cost model for :func:`mancal.nlp.reduced_space.newton`; where the top
eigenvalue is (numerically) multiple the design falls back to the epigraph NLP of
:mod:`mancal.nlp.full_space`, which is smooth there.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from mancal.nlp.lqcost import Evaluation, LQProblem, cost_sensitivities, derivatives, evaluate

__all__ = ["LambdaMaxCost", "top_eigen"]


def top_eigen(P: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors of ``D P D``.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        A Lyapunov solution, symmetric up to rounding.
    D : ndarray, shape (n,)
        Diagonal of the map to physical coordinates.

    Returns
    -------
    eigenvalues : ndarray, shape (n,)
        Ascending.
    eigenvectors : ndarray, shape (n, n)
        Orthonormal, column ``i`` for eigenvalue ``i``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.nlp.lambda_max import top_eigen
    >>> lam, V = top_eigen(np.diag([1.0, 2.0]), np.array([3.0, 1.0]))
    >>> lam.tolist()  # D P D = diag(9, 2)
    [2.0, 9.0]
    """
    Pd = D[:, None] * P * D[None, :]
    return np.linalg.eigh(0.5 * (Pd + Pd.T))


CLUSTER_RTOL = 1e-9


def _cluster(lam: np.ndarray) -> int:
    """Number of eigenvalues within ``CLUSTER_RTOL`` (relative) of the largest."""
    top = lam[-1]
    return int(np.sum(top - lam <= CLUSTER_RTOL * abs(top)))


class LambdaMaxCost:
    """``J(theta) = lambda_max(D P(theta) D)`` as a cost model.

    Eigenvalues within ``CLUSTER_RTOL`` of the largest form a cluster, and the model is the
    cluster *mean* (with its exact gradient and Hessian): where the multiplicity is
    structural -- the prototype's identical x and y planes make every eigenvalue of ``P``
    double up to the tiny gyroscopic coupling -- the mean *is* ``lambda_max`` and is smooth,
    while the single-eigenvalue formula would divide by a gap of rounding size. Where the
    cluster is an accidental crossing the mean is still a certificate: the mean ``f_r`` of
    the ``r`` largest eigenvalues satisfies ``f_r <= lambda_max`` everywhere, with equality
    where they coincide, so a point where they coincide and ``f_r`` has zero gradient and a
    positive definite Hessian is a strict local minimum of ``f_r`` and hence a local minimum
    of ``lambda_max`` (``lambda_max(theta) >= f_r(theta) >= f_r(theta*) = lambda_max(theta*)``).
    If the Newton iteration on this model does not converge (the optimum is a crossing where
    the mean is not stationary), the design solves the epigraph NLP instead.

    Parameters
    ----------
    problem : LQProblem
    D : ndarray, shape (n,)
        Diagonal of the map to physical coordinates (``P_phys`` is proportional to ``D P D``).
    """

    def __init__(self, problem: LQProblem, D: np.ndarray):
        self.problem = problem
        self.D = np.asarray(D, dtype=float)

    @property
    def k(self) -> int:
        return self.problem.k

    def evaluate(self, theta: np.ndarray, order: int = 0) -> Evaluation:
        e = evaluate(self.problem, theta, 0)
        if not e.stable:
            return e
        lam, _ = top_eigen(e.P(), self.D)
        r = _cluster(lam)
        e = replace(e, J=float(np.mean(lam[-r:])))
        return self.derivatives(e, order) if order > 0 else e

    def multiplicity(self, e: Evaluation) -> int:
        """Size of the top cluster at an evaluation."""
        lam, _ = top_eigen(e.P(), self.D)
        return _cluster(lam)

    def gap(self, e: Evaluation) -> float:
        """Relative gap between the top cluster and the next eigenvalue."""
        lam, _ = top_eigen(e.P(), self.D)
        r = _cluster(lam)
        return float((lam[-1] - lam[-r - 1]) / lam[-1]) if lam.size > r else 1.0

    def structural_multiplicity(self, theta: np.ndarray, rel_step: float = 1e-4, seed: int = 0) -> bool:
        """True when a multiple top eigenvalue stays multiple under random perturbations of ``theta``."""
        rng = np.random.default_rng(seed)
        e = self.evaluate(theta, 0)
        r = self.multiplicity(e)
        if r == 1:
            return False
        step = rel_step * max(1.0, float(np.linalg.norm(theta)))
        for _ in range(3):
            u = rng.standard_normal(self.k)
            ep = self.evaluate(theta + step * u / np.linalg.norm(u), 0)
            if not ep.stable or self.multiplicity(ep) < r:
                return False
        return True

    def derivatives(self, e: Evaluation, order: int = 2) -> Evaluation:
        if order <= 0 or (order == 1 and e.gradient is not None) or (order == 2 and e.hessian is not None):
            return e
        lam, V = top_eigen(e.P(), self.D)
        r = _cluster(lam)
        Wc = self.D[:, None] * V[:, -r:]
        pw = replace(self.problem, W=(Wc @ Wc.T) / r)
        J = e.J
        e = derivatives(pw, replace(e, Lh=None, gradient=None, hessian=None), order)
        if order >= 2 and lam.size > r:
            dP = cost_sensitivities(pw, e)
            dPd = self.D[None, :, None] * dP * self.D[None, None, :]
            Vin, Vout = V[:, -r:], V[:, :-r]
            a = np.einsum("jn,knm,mi->kji", Vout.T, dPd, Vin)  # (k, outside, inside)
            gaps = lam[-r:][None, :] - lam[:-r][:, None]  # (outside, inside), > 0
            corr = (2.0 / r) * np.einsum("kji,lji->kl", a / gaps[None], a)
            e = replace(e, hessian=e.hessian + 0.5 * (corr + corr.T))
        return replace(e, J=J)

    def hessian_vector(self, e: Evaluation, v: np.ndarray) -> np.ndarray:
        e = self.derivatives(e, 2)
        return e.hessian @ np.asarray(v, dtype=float)

    def min_norm_subgradient(self, theta: np.ndarray, iterations: int = 2000) -> tuple[np.ndarray, np.ndarray]:
        """Smallest gradient ``d/dtheta tr(P D Z D)`` over ``Z = V S V'``, ``S >= 0``, ``tr S = 1``.

        ``V`` spans the top cluster. Zero means ``0`` is in the (Clarke) subdifferential of
        ``lambda_max`` -- first-order optimality at a nonsmooth point. Projected gradient on the
        spectraplex (eigenvalues projected onto the simplex).

        Returns
        -------
        g : ndarray, shape (k,)
            The minimal-norm subgradient (scaled problem units).
        S : ndarray, shape (r, r)
        """
        e = evaluate(self.problem, theta, 0)
        lam, V = top_eigen(e.P(), self.D)
        r = _cluster(lam)
        Wc = self.D[:, None] * V[:, -r:]
        dP = cost_sensitivities(self.problem, e)
        Mk = np.einsum("na,knm,mb->kab", Wc, dP, Wc)  # (k, r, r)
        Mk = 0.5 * (Mk + np.swapaxes(Mk, 1, 2))
        S = np.eye(r) / r
        Lip = 2.0 * float(np.sum(Mk**2)) + 1e-300
        for _ in range(iterations):
            g = np.einsum("kab,ab->k", Mk, S)
            grad = 2.0 * np.einsum("k,kab->ab", g, Mk)
            w, U = np.linalg.eigh(S - grad / Lip)
            S = (U * _simplex(w)) @ U.T
        return np.einsum("kab,ab->k", Mk, S), S


def _simplex(w: np.ndarray) -> np.ndarray:
    """Euclidean projection of ``w`` onto the probability simplex."""
    u = np.sort(w)[::-1]
    css = np.cumsum(u)
    rho = np.nonzero(u * np.arange(1, w.size + 1) > (css - 1))[0][-1]
    return np.maximum(w - (css[rho] - 1) / (rho + 1.0), 0.0)
