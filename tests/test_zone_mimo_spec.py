"""``[constraints.zone] mimo``: the MIMO sensitivity rows in a spec design, checked on a dense
grid of the sensitivity built from the open loop, and the key's bad values."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mancal.cli.main import main
from mancal.errors import ParameterError
from mancal.loop.elements import LoopSpec
from mancal.loop.plant import realistic_plant
from mancal.loop.sampled import sampled_plant
from mancal.loop.spec import load_spec, spec_from_dict
from mancal.model.systems import load_system
from mancal.synthesis.spec_design import design_from_spec

SPEC = """system = "prototype"
[controller]
form = "filtered-pd"
tied = "axes"
tau = 1e-4
initial = [-11155.7, -21.733]
[design]
criterion = "trace"
[constraints.zone]
peak = 2.0
points = 150
"""


def _spec(extra: str = "") -> dict:
    import tomllib

    return tomllib.loads(SPEC + extra)


def _sigma_max_dense(controller, loop: LoopSpec) -> tuple[float, float]:
    """``max_w sigma_max((I - G K)^-1)`` on 20000 log-spaced frequencies from 1 Hz to Nyquist, from
    the sampled plant's ``G(z) = C (zI - A)^-1 B`` (with its delay line) and the controller's own
    discrete realization ``K(z)`` (mancal's ``u = K y``): the open loop, not the closed-loop
    realization the design's rows use. Also the channels' largest ``|S_ii|``."""
    sp = sampled_plant(realistic_plant(load_system("prototype"), loop), loop.digital)
    ss = controller.to_statespace(discrete=True)
    Ak, Bk, Ck, Dk = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
    Ts = loop.digital.Ts
    w = np.logspace(np.log10(2 * np.pi), np.log10(np.pi / Ts * (1 - 1e-9)), 20_000)
    top, diag = 0.0, 0.0
    In, Ik = np.eye(sp.A.shape[0]), np.eye(Ak.shape[0])
    for z in np.exp(1j * w * Ts):
        G = sp.C @ np.linalg.solve(z * In - sp.A, sp.B)
        K = Dk + Ck @ np.linalg.solve(z * Ik - Ak, Bk)
        S = np.linalg.inv(np.eye(G.shape[0]) - G @ K)
        top = max(top, float(np.linalg.svd(S, compute_uv=False)[0]))
        diag = max(diag, float(np.max(np.abs(np.diag(S)))))
    return top, diag


def test_a_spec_with_mimo_designs_and_meets_sigma_max_on_a_dense_grid():
    """The per-channel bound 2 is inactive for the prototype's filtered PD, whose MIMO peak is
    1.80; ``mimo = 1.78`` moves the design until the MIMO row is active. The dense grid (a lower
    bound of the peak, 20000 points against the design's 150 and its certified re-check) agrees
    with the bound to IPOPT's tolerance (1e-6 relative), and attains it to the grid's resolution."""
    bound = 1.78
    channels = design_from_spec(spec_from_dict(_spec(), "zone.toml"), penalties=False)
    with_mimo = design_from_spec(spec_from_dict(_spec("mimo = 1.78\n"), "zone.toml"), penalties=False)
    loop = load_spec("proto-pd").loop
    top0, _ = _sigma_max_dense(channels.controller, loop)
    top, diag = _sigma_max_dense(with_mimo.controller, loop)
    assert top0 > bound * 1.005                    # the channel rows alone leave it above
    assert with_mimo.ok and bound * (1 - 1e-3) < top <= bound * (1 + 1e-6) and diag < top
    rows = {c["name"]: c for c in with_mimo.to_dict()["constraints"]}
    mimo = rows["sensitivity peak, MIMO"]
    assert mimo["active"] and mimo["limit"] == bound and abs(mimo["verified"] - top) < 1e-3 * bound
    assert "sensitivity peak, MIMO" not in {c["name"] for c in channels.to_dict()["constraints"]}
    assert with_mimo.to_dict()["cost"] > channels.to_dict()["cost"]


def test_mimo_true_takes_the_channels_peak_and_false_adds_nothing():
    assert spec_from_dict(_spec("mimo = true\n"), "z.toml").zone.mimo == 2.0
    assert spec_from_dict(_spec("mimo = false\n"), "z.toml").zone.mimo is None
    assert spec_from_dict(_spec(), "z.toml").zone.mimo is None
    assert spec_from_dict(_spec("mimo = 3\n"), "z.toml").zone.mimo == 3.0


@pytest.mark.parametrize("value", ['"yes"', "1.0", "0.5", "-2", "inf", "nan", "[2.0]"])
def test_a_bad_mimo_value_names_the_key_and_the_file(value, tmp_path, capsys):
    path = tmp_path / "zone-bad.toml"
    path.write_text(SPEC + f"mimo = {value}\n", encoding="utf-8")
    with pytest.raises(ParameterError, match=r"zone-bad\.toml: constraints\.zone\.mimo must be true, false or a "
                                             r"bound > 1, got "):
        load_spec(path)
    rc = main(["design", "controller", "--spec", str(path)])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 2 and len(err) == 1 and "Traceback" not in err[0]
    assert re.search(r"error: .*zone-bad\.toml: constraints\.zone\.mimo must be", err[0]) and Path(path).is_file()
