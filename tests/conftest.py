import warnings

import numpy as np
import pytest

from mancal.model.params import ParameterWarning


@pytest.fixture(scope="session")
def prototype_params():
    from mancal.model.params import load_parameters

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return load_parameters("prototype")


@pytest.fixture(scope="session")
def prototype(prototype_params):
    from mancal.model.systems import load_system

    return load_system(prototype_params)


@pytest.fixture(scope="session")
def proto_lqr(prototype):
    """The prototype's LQR gain (u = F x)."""
    from mancal.laws.lqr import lqr_gain

    F, _ = lqr_gain(prototype.A, prototype.B, prototype.Q, prototype.R)
    return F


@pytest.fixture(scope="session")
def academic():
    from mancal.model.systems import load_system

    return load_system("academic")


@pytest.fixture(scope="session")
def ss_response():
    """``C (s I - A)^-1 B + D`` of a python-control state-space system at the complex point
    ``s``, by a dense LU solve.

    The tests check mancal's loops against python-control's *interconnections* (feedback,
    series, c2d); evaluating them is left to this solve because python-control evaluates
    through slycot's TB05AD when slycot is installed, and on the realistic loop (``cond(A)``
    near 1e11, states from metres to amperes) that loses about 1e-6 relative: measured against
    a 40-digit mpmath evaluation, this solve and mancal agree with it to 3e-14, TB05AD to 1e-6.
    """

    def response(sys, s):
        A, B, C, D = (np.asarray(M, dtype=complex) for M in (sys.A, sys.B, sys.C, sys.D))
        if A.size == 0:
            return D
        return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D

    return response


# CI runs the property tests on a fixed set of examples (a red CI must mean a regression, not
# a new random draw); locally they keep exploring.
import os  # noqa: E402

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
