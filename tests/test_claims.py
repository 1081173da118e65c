"""Claims files and ``mancal audit --claims`` (issue 9, item 5).

The statuses are checked against what is known independently of derive.claims: the 8-pole
network's linearisation evaluated numerically (``TopologyModel.evaluate``, itself tested
against a NumPy nodal solve in test_topology.py) and hand-evaluated printed formulas.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("sympy")

from mancal.cli.main import main  # noqa: E402
from mancal.derive.claims import (STATUSES, check_claims, load_claims,  # noqa: E402
                                  parse_claims)
from mancal.errors import ParameterError  # noqa: E402
from mancal.model.topology import load_topology  # noqa: E402

MU0 = 4e-7 * math.pi
ALPHA = math.pi / 8


@pytest.fixture(scope="module")
def eight():
    return load_topology("eight_pole")


def _claims(*claims, define=None, assume=None, source="mine.toml", **extra):
    doc = {"kind": "claims", "claims": list(claims), **extra}
    if define:
        doc["define"] = define
    if assume:
        doc["assume"] = assume
    return parse_claims(doc, source)


K_I = {"name": "k_i", "quantity": "current_gain[x, u_x]",
       "formula": "4*mu0*turns_per_pole^2*pole_area*bias_current*cos(pi/8)/gap^2"}
K_S_ROSS = {"name": "k_s ROSS", "quantity": "stiffness[x, x]",
            "formula": "mu0*(2*turns_per_pole)**2*pole_area*bias_current**2*cos(pi/8)/gap**3"}


def _point_values(point):
    """A result's exact point as floats by name (the results name points as the formulas do)."""
    return {k: float(eval(v, {"sqrt": math.sqrt})) for k, v in point.items()}  # noqa: S307


def test_a_true_claim_holds_exactly(eight):
    (r,) = check_claims(_claims(K_I, assume={"fringing_factor": 1}), eight)
    assert r.status == "holds" and r.as_claimed
    assert "identically zero" in r.evidence and "fringing_factor = 1" in r.evidence
    assert r.residuals == (0.0, 0.0)


def test_the_same_claim_without_the_assumed_limit_differs(eight):
    # Without fringing_factor = 1 the derived gain keeps k_fringe: the claim is then not exact.
    (r,) = check_claims(_claims(K_I), eight)
    assert r.status == "differs" and not r.as_claimed
    assert "fringing_factor" in r.derived and "k_fringe" not in r.derived


def test_a_false_claim_differs_with_its_residuals(eight):
    """ROSS's k_s (with nw = 2 N): residuals equal the numeric network minus the formula."""
    from mancal.derive.topology import derive_topology

    (r,) = check_claims(_claims(K_S_ROSS, assume={"fringing_factor": 1}, seed=3), eight)
    assert r.status == "differs" and not r.as_claimed
    assert "printed / derived = " in r.evidence and f"{math.cos(ALPHA):.6g}" in r.evidence
    model = derive_topology(eight, uniform=True)
    assert len(r.points) == len(r.residuals) == 2
    for pt, res in zip(r.points, r.residuals):
        v = _point_values(pt)
        raw = {"h": v["gap"], "A": v["pole_area"], "N": v["turns_per_pole"], "I_bias": v["bias_current"],
               "mu0": v["mu0"], "k_fringe": 1.0}
        derived = model.evaluate(raw).stiffness[0, 0]
        printed = v["mu0"] * (2 * v["turns_per_pole"]) ** 2 * v["pole_area"] * v["bias_current"] ** 2 \
            * math.cos(ALPHA) / v["gap"] ** 3
        assert res == pytest.approx(derived - printed, rel=1e-9)
        assert res / derived == pytest.approx(1 - math.cos(ALPHA), rel=1e-9)   # 7.6 %


def test_stated_points_are_used_and_reported(eight):
    claim = {**K_S_ROSS, "points": [{"gap": 4e-4, "bias_current": 1.5}]}
    (r,) = check_claims(_claims(claim, assume={"fringing_factor": 1}), eight)
    assert r.points[0]["gap"] == "1/2500" and r.points[0]["bias_current"] == "3/2"
    assert r.points[0]["turns_per_pole"] == "120"       # not stated: the topology's value
    derived = 4 * MU0 * 120**2 * 8e-4 * 1.5**2 / 4e-4**3
    printed = MU0 * 240**2 * 8e-4 * 1.5**2 * math.cos(ALPHA) / 4e-4**3
    assert r.residuals[0] == pytest.approx(derived - printed, rel=1e-9)


def test_first_order_claim(eight):
    lin = ("4*mu0*turns_per_pole^2*pole_area*bias_current^2*x/gap^3"
           " + 4*mu0*turns_per_pole^2*pole_area*bias_current*cos(pi/8)*u_x/gap^2")
    claim = {"name": "linear f_x", "quantity": "force[x]", "formula": lin, "order": 1}
    exact_claim = {**claim, "name": "linear f_x, as exact"}
    del exact_claim["order"]
    r1, r2 = check_claims(_claims(claim, exact_claim, assume={"fringing_factor": 1}), eight)
    assert r1.status == r2.status == "holds to first order"
    assert r1.as_claimed and not r2.as_claimed
    assert "d/dx 0" in r1.evidence and "d/du_x 0" in r1.evidence
    assert all(res != 0 for res in r1.residuals)   # away from the centre the force is nonlinear
    # The residual is the nonlinear force minus the linear one, from the numeric model.
    from mancal.derive.topology import derive_topology

    model = derive_topology(eight, uniform=True)
    v = _point_values(r1.points[0])
    raw = {"h": v["gap"], "A": v["pole_area"], "N": v["turns_per_pole"], "I_bias": v["bias_current"],
           "mu0": v["mu0"], "k_fringe": 1.0}
    f = model.force_at(v["x"], v["y"], np.array([v["u_x"], v["u_y"]]), raw)[0]
    k_s = 4 * v["mu0"] * v["turns_per_pole"] ** 2 * v["pole_area"] * v["bias_current"] ** 2 / v["gap"] ** 3
    k_i = k_s * v["gap"] * math.cos(ALPHA) / v["bias_current"]
    assert r1.residuals[0] == pytest.approx(f - k_s * v["x"] - k_i * v["u_x"], rel=1e-8)


def test_a_wrong_first_order_claim_differs_and_names_the_gradient(eight):
    claim = {"name": "f_x cos^2", "quantity": "force[x]", "order": 1,
             "formula": "4*mu0*turns_per_pole^2*pole_area*bias_current^2*cos(pi/8)^2*x/gap^3"
                        " + 4*mu0*turns_per_pole^2*pole_area*bias_current*cos(pi/8)*u_x/gap^2"}
    (r,) = check_claims(_claims(claim, assume={"fringing_factor": 1}), eight)
    assert r.status == "differs" and not r.as_claimed
    assert "d/du_x 0" in r.evidence and "d/dx 0," not in r.evidence


def test_shipped_eight_pole_claims(eight):
    c = load_claims("eight_pole")
    assert c.system == "eight_pole"
    fast = [cl for cl in c.claims if not cl.quantity.startswith("force")]
    from mancal.derive.claims import Claims

    res = {r.name: r for r in check_claims(Claims(c.source, tuple(fast), c.system, "", c.define, c.assume), eight)}
    assert res["k_i ROSS, nw = horseshoe coil turns"].status == "holds"
    assert res["k_i ROSS, nw = turns per pole"].status == "differs"
    assert "printed / derived = 1/4" in res["k_i ROSS, nw = turns per pole"].evidence
    ross_ks = res["k_s ROSS, nw = horseshoe coil turns (-ks)"]
    assert ross_ks.status == "differs" and "= 0.92388" in ross_ks.evidence
    assert "= 0.853553" in res["k_s textbook, isolated horseshoes"].evidence      # cos^2(22.5 deg)
    for name in ("k_i textbook, N per pole", "k_s without pole-angle factor", "coil inductance",
                 "bias flux density", "no cross gain", "no mutual inductance of neighbouring coils"):
        assert res[name].status == "holds", name
    assert {r.status for r in res.values()} <= set(STATUSES)


def test_machine_entries_of_B(tmp_path):
    from mancal.model.machine import load_machine

    gain = "4*a_mu0*a_turns_per_pole^2*a_pole_area*a_bias_current*cos(pi/8)/a_gap^2"
    c = _claims({"name": "B40", "quantity": "B[4, 0]",
                 "formula": f"{gain}*(1/rotor_mass + a_position*c_position/rotor_I_yy)"},
                {"name": "B40 point mass", "quantity": "B[4, 0]", "formula": f"{gain}/rotor_mass"},
                assume={"a_fringing_factor": 1})
    r1, r2 = check_claims(c, load_machine("eight_pole_rotor"))
    assert (r1.status, r2.status) == ("holds", "differs")
    with pytest.raises(ParameterError, match=r"claims\[0\]\.quantity: stiffness\[\.\.\.\] is a bearing quantity"):
        check_claims(_claims({"name": "k", "quantity": "stiffness[0, 0]", "formula": "1"}),
                     load_machine("eight_pole_rotor"))


# --- bad claims files: ParameterError naming the file and the key ---

@pytest.mark.parametrize("claim, match", [
    ({"name": "a", "quantity": "stiffness[x, x]", "formula": "mu0*turns^2"},
     r"mine\.toml: claims\[0\]\.formula: unknown name\(s\) turns in"),
    ({"name": "a", "quantity": "stiffness[x, x]", "formula": "__import__('os').system('true')"},
     r"mine\.toml: claims\[0\]\.formula: unknown name\(s\) __import__"),
    ({"name": "a", "quantity": "stiffness[x, x]", "formula": "gap.__class__"},
     r"claims\[0\]\.formula: unknown name\(s\) __class__"),
    ({"name": "a", "quantity": "stiffness[x, x]", "formula": "gap; gap"},
     r"claims\[0\]\.formula: 'gap; gap' uses ';'"),
    ({"name": "a", "quantity": "stiffness[x, z]", "formula": "1"},
     r"claims\[0\]\.quantity: index 'z' is not one of x, y"),
    ({"name": "a", "quantity": "flux_density[8]", "formula": "1"},
     r"claims\[0\]\.quantity: index '8' is not one of  or 0\.\.7"),
    ({"name": "a", "quantity": "stiffness[x, x]", "formula": "1", "order": 1},
     r"claims\[0\]\.order: stiffness\[x, x\] does not depend on x, y or the inputs"),
    ({"name": "a", "quantity": "A[0, 0]", "formula": "1"},
     r"claims\[0\]\.quantity: A\[\.\.\.\] is an entry of a machine's state-space model"),
    ({"name": "a", "quantity": "force[x]", "formula": "x", "points": [{"speed": 1.0}]},
     r"claims\[0\]\.points\[0\]\.speed: 'speed' is not a parameter or variable"),
])
def test_bad_claims_are_refused_by_check_claims(eight, claim, match):
    with pytest.raises(ParameterError, match=match):
        check_claims(_claims(claim), eight)


@pytest.mark.parametrize("doc, match", [
    ({"kind": "topology", "claims": [K_I]}, r"f\.toml: kind must be \"claims\""),
    ({"kind": "claims"}, r"f\.toml: claims must be a non-empty array"),
    ({"kind": "claims", "claims": [K_I], "extra": 1}, r"f\.toml: unknown key\(s\) extra"),
    ({"kind": "claims", "claims": [{**K_I, "formla": "1"}]}, r"f\.toml: unknown key\(s\) claims\[0\]\.formla"),
    ({"kind": "claims", "claims": [{"name": "a", "quantity": "stiffness[x, x]"}]},
     r"f\.toml: claims\[0\]: missing key claims\[0\]\.formula"),
    ({"kind": "claims", "claims": [{**K_I, "quantity": "stiffness"}]},
     r"claims\[0\]\.quantity: 'stiffness' is not of the form name\[index, \.\.\.\]"),
    ({"kind": "claims", "claims": [{**K_I, "quantity": "stiffness[x]"}]},
     r"claims\[0\]\.quantity: stiffness takes 2 indexes"),
    ({"kind": "claims", "claims": [{**K_I, "order": 2}]}, r"claims\[0\]\.order must be 1"),
    ({"kind": "claims", "claims": [K_I, K_I]}, r"claims\[1\]\.name: 'k_i' is used by an earlier claim"),
    ({"kind": "claims", "claims": [{**K_I, "formula": 3}]}, r"claims\[0\]\.formula must be a non-empty string"),
    ({"kind": "claims", "claims": [K_I], "define": {"a b": "1"}}, r"define\.a b: not a valid name"),
    ({"kind": "claims", "claims": [K_I], "seed": -1}, r"seed must be a non-negative integer"),
])
def test_bad_claims_documents(doc, match):
    with pytest.raises(ParameterError, match=match):
        parse_claims(doc, "f.toml")


def test_define_and_assume_errors(eight):
    with pytest.raises(ParameterError, match=r"mine\.toml: define\.gap: 'gap' is already a name"):
        check_claims(_claims(K_I, define={"gap": "1"}), eight)
    with pytest.raises(ParameterError, match=r"mine\.toml: assume\.x: 'x' is not a parameter of"):
        check_claims(_claims(K_I, assume={"x": 0}), eight)
    with pytest.raises(ParameterError, match=r"define\.alpha: unknown name\(s\) beta"):
        check_claims(_claims(K_I, define={"alpha": "beta/2"}), eight)


def test_files_on_disk(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("kind = 'claims'\nclaims = [[")
    with pytest.raises(ParameterError, match="bad.toml: not valid TOML"):
        load_claims(bad)
    with pytest.raises(ParameterError, match="no shipped claims file 'nope'"):
        load_claims("nope")
    with pytest.raises(ParameterError, match=r"claims file .*missing\.toml' does not exist"):
        load_claims(tmp_path / "missing.toml")


# --- the command line ---

def _write(tmp_path, claims, system=None):
    lines = ['kind = "claims"'] + ([f'system = "{system}"'] if system else [])
    lines += ["[assume]", "fringing_factor = 1"]
    for c in claims:
        lines += ["[[claims]]"] + [f"{k} = {json.dumps(v)}" for k, v in c.items()]
    path = tmp_path / "mine.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_all_hold_exits_0(tmp_path, capsys):
    path = _write(tmp_path, [K_I], system="eight_pole")
    assert main(["audit", "--claims", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["all_as_claimed"] is True and out["results"][0]["status"] == "holds"
    assert out["system"] == "eight_pole"


def test_cli_a_differing_claim_exits_1(tmp_path, capsys):
    path = _write(tmp_path, [K_I, K_S_ROSS])
    assert main(["audit", "--claims", str(path), "--system", "eight_pole"]) == 1
    out = capsys.readouterr().out
    assert "k_s ROSS" in out and "[not as claimed]" in out and "1 of 2 not as claimed" in out


def test_cli_bad_inputs_exit_2(tmp_path, capsys):
    path = _write(tmp_path, [K_I])
    assert main(["audit", "--claims", str(path)]) == 2            # no system anywhere
    assert "--system" in capsys.readouterr().err
    assert main(["audit", "--claims", str(path), "--system", "nope"]) == 2
    assert "no shipped topology or machine" in capsys.readouterr().err
    assert main(["audit", "--system", "eight_pole"]) == 2         # --system without --claims
    bad = _write(tmp_path, [{**K_I, "formula": "gapp"}])
    assert main(["audit", "--claims", str(bad), "--system", "eight_pole"]) == 2
    assert "unknown name(s) gapp" in capsys.readouterr().err


def test_cli_system_file_relative_to_claims_file(tmp_path, capsys):
    from mancal.model.topology import topology_path

    (tmp_path / "top.toml").write_text(topology_path("eight_pole").read_text())
    path = _write(tmp_path, [K_I], system="top.toml")
    assert main(["audit", "--claims", str(path), "--brief"]) == 0
    assert "1 holds" in capsys.readouterr().out


def test_other_topologies_and_a_nonlinear_force_claim():
    """The 3-pole and the thesis's phase A: a wrong linear claim of the coupled nonlinear force
    is refused at first order, quickly (no factoring of the network's force)."""
    claim = {"name": "f_y linear", "quantity": "force[y]", "formula": "0", "order": 1}
    for top in ("three_pole", "thesis_phase_a"):
        (r,) = check_claims(_claims(claim), load_topology(top))
        assert r.status == "differs" and "d/dy" in r.evidence and "operations" in r.derived
        assert all(res != 0 for res in r.residuals)
