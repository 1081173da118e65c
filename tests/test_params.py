"""Parameter files: validation errors name the key; soft inconsistencies warn."""
import copy
import math
import tomllib
import warnings

import numpy as np
import pytest

from mancal.model.params import (MatrixSystemParameters, MotorBearingParameters, ParameterError,
                           ParameterWarning, load_parameters, parse_parameters, shipped_path)


@pytest.fixture()
def doc():
    return tomllib.loads(shipped_path("prototype").read_text())


def parse(d):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return parse_parameters(d, "test.toml")


def test_shipped_prototype_values(prototype_params):
    p = prototype_params
    assert isinstance(p, MotorBearingParameters)
    assert p.n_eq == pytest.approx(99.0)
    assert p.w == pytest.approx(240 * math.pi)
    assert p.w_r == pytest.approx(0.95 * 240 * math.pi / 2)
    assert p.tau_r == 2.45e-3 and p.tau_mag == 2.508e-2  # printed values are used
    np.testing.assert_array_equal(p.Q, np.diag([1.0] * 4 + [0.0] * 4))
    np.testing.assert_array_equal(p.R, np.eye(4))


def test_shipped_prototype_loads_silently_with_its_acknowledged_izz():
    # The printed I_zz is the documented oddity: the shipped file acknowledges it, so no warning.
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        p = load_parameters("prototype")
    assert [str(w.message) for w in rec if issubclass(w.category, ParameterWarning)] == []
    assert dict(p.acknowledged) == {"rotor.I_zz": 2.26e-6}


def test_user_copy_of_prototype_warns_on_izz_only(doc):
    d = copy.deepcopy(doc)
    del d["acknowledged"]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        parse_parameters(d, "user.toml")
    msgs = [str(w.message) for w in rec if issubclass(w.category, ParameterWarning)]
    assert len(msgs) == 1 and "rotor.I_zz" in msgs[0] and "0.96 mm" in msgs[0] and "user.toml" in msgs[0]


def test_acknowledgement_names_its_value(doc):
    # A changed (still implausible) I_zz is not covered by the acknowledgement of the printed one.
    d = copy.deepcopy(doc)
    d["rotor"]["I_zz"] = 3e-6
    with pytest.warns(ParameterWarning, match="rotor.I_zz is implausible"):
        parse_parameters(d, "user.toml")


def test_loader_uses_the_shared_spin_inertia_criterion(doc):
    from mancal.model.plausibility import check_spin_inertia, spin_inertia_lower_bound

    low = spin_inertia_lower_bound(4.91, 5.03e-2)
    # an independent evaluation of the closed form 3 m^(5/2) / (10 sqrt(5) pi rho sqrt(I))
    assert low == pytest.approx(3 * 4.91 ** 2.5 / (10 * math.sqrt(5) * math.pi * 22590 * math.sqrt(5.03e-2)))
    d = copy.deepcopy(doc)
    del d["acknowledged"]
    for izz, warns in ((0.99 * low, True), (1.01 * low, False), (0.1, False), (0.11, True)):
        d["rotor"]["I_zz"] = izz
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            parse_parameters(d, "user.toml")
        got = any("rotor.I_zz" in str(w.message) for w in rec)
        assert got is warns, izz
        assert check_spin_inertia(4.91, 5.03e-2, izz, 358.0).plausible is (not warns)


def test_academic_is_second_order():
    p = load_parameters("academic")
    assert isinstance(p, MatrixSystemParameters)
    np.testing.assert_array_equal(p.A[2:, :2], [[1, 1], [1, 1]])
    np.testing.assert_array_equal(p.A[:2, 2:], np.eye(2))


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d["rotor"].pop("m"), "rotor.m"),
        (lambda d: d["rotor"].update(mass=1.0), "rotor.mass"),
        (lambda d: d.update(extra=1), "extra"),
        (lambda d: d["magnetic"].update(h="0.4 mm"), "magnetic.h"),
        (lambda d: d["magnetic"].update(h=float("nan")), "magnetic.h"),
        (lambda d: d["magnetic"].update(h=-4e-4), "magnetic.h"),
        (lambda d: d["magnetic"].update(S_a=0.0), "magnetic.S_a"),
        (lambda d: d["magnetic"].update(I_0=0), "magnetic.I_0"),
        (lambda d: d["winding"].update(n=-1), "winding.n"),
        (lambda d: d["rotor"].update(I_xx=0), "rotor.I_xx"),
        (lambda d: d["motor"].update(R_r=0), "motor.R_r"),
        (lambda d: d["motor"].update(L_mag=-1), "motor.L_mag"),
        (lambda d: d["motor"].update(sigma=1.0), "motor.sigma"),
        (lambda d: d["motor"].update(sigma=0.0), "motor.sigma"),
        (lambda d: d["motor"].update(pole_pairs=1.5), "motor.pole_pairs"),
        (lambda d: d["motor"].update(w=float("inf")), "motor.w"),
        (lambda d: d["geometry"].update(b=d["geometry"]["a"]), "geometry.a and geometry.b"),
        (lambda d: d["geometry"].update(d=d["geometry"]["c"]), "geometry.c and geometry.d"),
        (lambda d: d["weights"].update(Q_diag=[1, 1, 1, -1, 0, 0, 0, 0]), "weights.Q"),
        (lambda d: d["weights"].update(R_diag=[1, 1, 1, 0]), "weights.R"),
        (lambda d: d["weights"].update(R_diag=[1, 1, 1]), "weights.R"),
        (lambda d: (d["weights"].pop("Q_diag"), d["weights"].update(Q=(np.eye(8) + np.eye(8, k=1)).tolist())),
         "weights.Q must be symmetric"),
        (lambda d: d["weights"].update(Q=np.eye(8).tolist()), "weights.Q and weights.Q_diag"),
        (lambda d: d.pop("axial_bearing"), "[axial_bearing]"),
        (lambda d: d.update(kind="magic"), "kind"),
    ],
)
def test_errors_name_the_key(doc, mutate, key):
    d = copy.deepcopy(doc)
    mutate(d)
    with pytest.raises(ParameterError, match=key.replace("[", r"\[").replace("]", r"\]")):
        parse(d)


def test_tau_mismatch_warns(doc):
    d = copy.deepcopy(doc)
    d["motor"]["tau_r"] = 2.6e-3  # 6 % off L_r/R_r
    with pytest.warns(ParameterWarning, match=r"motor.tau_r .* differs"):
        p = parse_parameters(d, "t.toml")
    assert p.tau_r == 2.6e-3


def test_tau_derived_when_absent(doc):
    d = copy.deepcopy(doc)
    del d["motor"]["tau_r"], d["motor"]["tau_mag"]
    p = parse(d)
    assert p.tau_r == pytest.approx(3.424e-2 / 13.97)
    assert p.tau_mag == pytest.approx(3.5043e-1 / 13.97)


def test_replace_revalidates(prototype_params):
    p2 = prototype_params.replace(w=2 * math.pi * 60)
    assert p2.w == pytest.approx(2 * math.pi * 60) and p2.h == prototype_params.h
    with pytest.raises(ParameterError, match="motor.sigma"):
        prototype_params.replace(sigma=2.0)
    with pytest.raises(ParameterError, match="unknown parameter 'hh'"):
        prototype_params.replace(hh=1.0)


def test_unknown_system_name():
    with pytest.raises(ParameterError, match="unknown system 'nope'.*academic.*prototype"):
        load_parameters("nope")


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        load_parameters(tmp_path / "x.toml")


def test_state_space_file(tmp_path):
    f = tmp_path / "ss.toml"
    f.write_text('kind = "state-space"\n[state_space]\nA = [[0, 1], [2, 3]]\nB = [[0], [1]]\n'
                 "[weights]\nQ_diag = [1, 0]\nR = [[2]]\n")
    p = load_parameters(f)
    assert p.A.shape == (2, 2) and p.B.shape == (2, 1) and p.R[0, 0] == 2
    f.write_text('kind = "state-space"\n[state_space]\nA = [[0, 1], [2, 3]]\nB = [[0], [1], [2]]\n'
                 "[weights]\nQ_diag = [1, 0]\nR = [[2]]\n")
    with pytest.raises(ParameterError, match="state_space.B must have 2 rows"):
        load_parameters(f)
