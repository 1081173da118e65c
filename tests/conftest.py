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
def academic():
    from solver.systems import load_system

    return load_system("academic")
