"""Modal requirements named in a controller spec (``[constraints.damping]``,
``[constraints.decay]``) reach the design: the designed loop meets them, the binding one is
reported active, and the price is a cost at least the unconstrained one's."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

import mancal
from mancal.loop.spec import DATA_DIR, spec_from_dict


def _modes(design) -> np.ndarray:
    """The closed loop's eigenvalues the design reports (equivalent continuous ones)."""
    return np.array([complex(a, b) for a, b in design.to_dict()["closed_loop_eigenvalues"]])


@pytest.fixture(scope="module")
def free():
    return mancal.design_from_spec("proto-pd")


@pytest.mark.parametrize("kind", ["damping", "decay"])
def test_spec_requirement_is_met_and_active(free, kind):
    lam = _modes(free)
    zeta = float(np.min(-lam.real / np.abs(lam)))
    sigma = float(np.min(-lam.real))
    base = tomllib.loads((DATA_DIR / "proto-pd.toml").read_text())
    # a little beyond what the unconstrained design has: the row must bind
    limit = round(zeta + 0.05, 3) if kind == "damping" else round(sigma * 1.05, 1)
    base["constraints"] = {kind: {"zeta" if kind == "damping" else "sigma": limit}}
    spec = spec_from_dict(base, f"{kind}.toml")
    assert spec.constrained and spec.requirements[0].kind == kind
    d = mancal.design_from_spec(spec)
    assert d.ok
    lam = _modes(d)
    got = float(np.min(-lam.real / np.abs(lam))) if kind == "damping" else float(np.min(-lam.real))
    # IPOPT's constraint tolerance on the scaled row (value / limit) is 1e-8
    assert got >= limit * (1 - 1e-8)
    row = next(c for c in d.to_dict()["constraints"] if c["kind"] == kind)
    assert row["active"] and row["satisfied"] and row["multiplier"] > 0
    assert d.to_dict()["cost"] >= free.to_dict()["cost"] * (1 - 1e-12)
