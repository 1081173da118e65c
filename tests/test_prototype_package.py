"""The prototype's runtime model: the shipped package of ``thesis.toml`` through the map of names.

``mancal.generated.prototype`` is the general pipeline's package of the shipped machine file;
:mod:`mancal.model.prototype_map` maps the thesis-packed parameters onto it. The map is checked
against the package's own defaults (written from ``thesis.toml``, not from the map) and by
perturbation (each thesis parameter moves exactly the package entries the map names).
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from mancal.errors import ArgumentError
from mancal.model.evaluate import pack
from mancal.model.params import load_parameters
from mancal.model.prototype_map import (PACKAGE_PARAMETERS, PACKAGE_SOURCES, THESIS_PARAMETERS, package_source,
                                        package_vector)
from mancal.model.shipped import PROTOTYPE_PACKAGE, prototype_numpy_model as pkg


@pytest.fixture(scope="module")
def p0() -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        return pack(load_parameters("prototype"))


# ------------------------------------------------------------------------------------ the map


def test_every_package_parameter_is_mapped_and_every_thesis_parameter_used():
    manifest = json.loads((PROTOTYPE_PACKAGE / "manifest.json").read_text())
    assert tuple(q["name"] for q in manifest["parameters"]) == PACKAGE_PARAMETERS == tuple(PACKAGE_SOURCES)
    used = {name for src in PACKAGE_SOURCES.values() if not isinstance(src, float) for name in src}
    assert used == set(THESIS_PARAMETERS)
    assert manifest["source"]["file"] == "thesis.toml"


def test_map_gives_the_machine_files_values_exactly(p0):
    """thesis.toml's values (the package's DEFAULTS) are the prototype's, bit for bit: the map is
    a gather and one product gamma n = 0.6 * 165, which rounds to 99 exactly."""
    np.testing.assert_array_equal(package_vector(p0), np.array(pkg.DEFAULTS))
    assert package_vector(p0).shape == (len(PACKAGE_PARAMETERS),)


def test_each_thesis_parameter_moves_the_entries_the_map_names(p0):
    """Perturbation: scaling one thesis value by 1.5 changes exactly the package entries whose
    source names it, each by that factor (products of two names: one of them)."""
    q0 = package_vector(p0)
    for i, name in enumerate(THESIS_PARAMETERS):
        p = p0.copy()
        p[i] *= 1.5
        q = package_vector(p)
        expect = [k for k, src in enumerate(PACKAGE_SOURCES.values()) if not isinstance(src, float) and name in src]
        changed = np.flatnonzero(q != q0)
        assert list(changed) == expect, name
        np.testing.assert_allclose(q[changed], 1.5 * q0[changed], rtol=1e-15)
    consts = [k for k, src in enumerate(PACKAGE_SOURCES.values()) if isinstance(src, float)]
    assert {PACKAGE_PARAMETERS[k].rsplit(".", 1)[1] for k in consts} == {"fringing_factor", "leakage_factor"}
    assert all(q0[k] == 1.0 for k in consts)


def test_map_broadcasts_and_refuses_a_wrong_length(p0):
    P = np.stack([p0, 2 * p0, 3 * p0]).reshape(3, 1, -1)
    Q = package_vector(P)
    assert Q.shape == (3, 1, len(PACKAGE_PARAMETERS))
    np.testing.assert_array_equal(Q[1, 0], package_vector(2 * p0))
    with pytest.raises(ArgumentError, match="last axis of 22"):
        package_vector(np.zeros(21))
    with pytest.raises(ArgumentError, match="'a.C.gap'"):
        package_source("a.C.gap")
