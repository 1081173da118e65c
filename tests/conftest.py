import warnings

import pytest

from solver.params import ParameterWarning


@pytest.fixture(scope="session")
def prototype_params():
    from solver.params import load_parameters

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return load_parameters("prototype")


@pytest.fixture(scope="session")
def prototype(prototype_params):
    from solver.systems import load_system

    return load_system(prototype_params)


@pytest.fixture(scope="session")
def proto_lqr(prototype):
    """The prototype's LQR gain (u = F x)."""
    from solver.lqr import lqr_gain

    F, _ = lqr_gain(prototype.A, prototype.B, prototype.Q, prototype.R)
    return F


@pytest.fixture(scope="session")
def academic():
    from solver.systems import load_system

    return load_system("academic")


# CI runs the property tests on a fixed set of examples (a red CI must mean a regression, not
# a new random draw); locally they keep exploring.
import os  # noqa: E402

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
