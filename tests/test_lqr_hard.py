"""A hard LQR (n = 12, m = 1, six unstable modes): the stabilizing solution exists, is well
conditioned against the data in exact arithmetic, and is not resolved in double precision.

``tests/data/lqr_hard_n12m1.npz`` holds ``A`` and ``B`` (``Q = I``, ``R = I``). The facts are
checked against a 60-digit mpmath solve (the stable invariant subspace of the Hamiltonian):
the refusal of :func:`mancal.lqr_gain` is the right answer for a double-precision solver,
and its message says why.
"""
from __future__ import annotations

from pathlib import Path

import mpmath
import numpy as np
import pytest

from mancal.errors import NumericalError
from mancal.laws.lqr import lqr_gain
from mancal.linalg.stability import is_hurwitz

EPS = np.finfo(float).eps
N = 12


@pytest.fixture(scope="module")
def case():
    data = np.load(Path(__file__).parent / "data" / "lqr_hard_n12m1.npz")
    return data["A"], data["B"]


def _mp_stabilizing(A, B, dps=60):
    """P from the Hamiltonian's stable eigenvectors, in mpmath (Q = I, R = I)."""
    with mpmath.workdps(dps):
        Am, Bm = mpmath.matrix(A.tolist()), mpmath.matrix(B.tolist())
        G = Bm * Bm.T
        H = mpmath.matrix(2 * N, 2 * N)
        for i in range(N):
            for j in range(N):
                H[i, j], H[i, N + j] = Am[i, j], -G[i, j]
                H[N + i, j], H[N + i, N + j] = -(1 if i == j else 0), -Am[j, i]
        E, V = mpmath.eig(H)
        stable = [k for k in range(2 * N) if mpmath.re(E[k]) < 0]
        U = mpmath.matrix(2 * N, N)
        for c, k in enumerate(stable):
            for r in range(2 * N):
                U[r, c] = V[r, k]
        P = U[N:, :] * mpmath.inverse(U[:N, :])
        P = mpmath.matrix([[mpmath.re(P[i, j] + P[j, i]) / 2 for j in range(N)] for i in range(N)])
        res = Am.T * P + P * Am - P * G * P + mpmath.eye(N)
        return P, G, len(stable), float(mpmath.mnorm(res, "f") / mpmath.mnorm(P * G * P, "f"))


def test_refused_naming_why(case):
    A, B = case
    with pytest.raises(NumericalError) as info:
        lqr_gain(A, B, np.eye(N), np.eye(1))
    text = str(info.value)
    assert "stabilizing solution exists" in text and "not resolved in double precision" in text
    # The distance of the Hamiltonian from the imaginary axis, as stated (49.7, see below).
    assert "at least 49.7 from the imaginary axis" in text


@pytest.mark.slow
def test_exact_solution_exists_and_is_not_resolved_in_double(case):
    A, B = case
    with mpmath.workdps(60):
        P, G, n_stable, rel_res = _mp_stabilizing(A, B)
        assert n_stable == N and rel_res < 1e-40  # a solution to 60 digits
        ev = mpmath.eigsy(P, eigvals_only=True)
        lo, hi = float(min(ev)), float(max(ev))
        Acl = mpmath.matrix(A.tolist()) - G * P
        cl = mpmath.eig(Acl, left=False, right=False)
        abscissa = max(float(mpmath.re(e)) for e in cl)
        Bm = mpmath.matrix(B.tolist())
        F = -(Bm.T * P)
        F_rounded = np.array([[float(F[0, j]) for j in range(N)]])
        cl_rounded = mpmath.eig(mpmath.matrix(A.tolist()) + Bm * mpmath.matrix(F_rounded.tolist()),
                                left=False, right=False)
        abscissa_rounded = max(float(mpmath.re(e)) for e in cl_rounded)
    # The stabilizing solution: positive definite, its closed loop Hurwitz with the margin
    # of the Hamiltonian (eigenvalues at least 49.7 from the axis; the double-precision
    # eigenvalues of the Hamiltonian agree with that to 1e-3).
    assert lo > 0 and abscissa < -49.6
    H = np.block([[A, -B @ B.T], [-np.eye(N), -A.T]])
    assert np.min(np.abs(np.linalg.eigvals(H).real)) == pytest.approx(-abscissa, abs=1e-3)
    # The correctly rounded optimal gain stabilizes in exact arithmetic ...
    assert abscissa_rounded < -49.6
    # ... but its closed-loop matrix, formed in double precision, is not Hurwitz by the
    # package's one definition: P's condition number is far beyond 1/eps, so no double
    # matrix represents it (rounded, it is indefinite), and neither does A + B F.
    assert hi / lo > 1e4 / EPS
    P_rounded = np.array(P.tolist(), dtype=float)
    assert np.min(np.linalg.eigvalsh(P_rounded)) < 0
    assert not is_hurwitz(A + B @ F_rounded)
    # Yet the problem is well posed: data perturbed by eps relative move P by ~1e-13 relative.
    rng = np.random.default_rng(1)
    Ap = A * (1 + EPS * rng.standard_normal(A.shape))
    Bp = B * (1 + EPS * rng.standard_normal(B.shape))
    with mpmath.workdps(60):
        Pp = _mp_stabilizing(Ap, Bp)[0]
        change = float(mpmath.mnorm(Pp - P, "f") / mpmath.mnorm(P, "f"))
    assert change < 1e-10
