import warnings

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


# CI runs the property tests on a fixed set of examples (a red CI must mean a regression, not
# a new random draw); locally they keep exploring.
import os  # noqa: E402

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
