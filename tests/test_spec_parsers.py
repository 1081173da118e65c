"""The spec parsers on the shared validators: typed fields read back against the files, errors
that name the file and the key, and the sweep spec's gain as a dataclass with its file form."""
from __future__ import annotations

import dataclasses
import tomllib

import pytest

import mancal
from mancal.errors import ParameterError
from mancal.iso import ZONES
from mancal.loop.constraint_specs import CurrentLimitSpec, GapLimitSpec, OutputLimitSpec, parse_constraints
from mancal.loop.spec import DATA_DIR, load_spec, shipped_specs, spec_from_dict
from mancal.model.machine import parse_machine
from mancal.model.params import shipped_path
from mancal.model.tomlfile import array, boolean, choice, nonnegative, numbers, required, table, whole
from mancal.sweep.spec import GainSpec, load_spec as load_sweep_spec, parse_spec

SRC = "f.toml"
X0 = [1e-4, 0, 0, 0, 0, 0, 0, 0]


# ----------------------------------------------------------------------------- shared validators

@pytest.mark.parametrize("call, text", [
    (lambda: whole(True, "a.n", SRC), "a.n must be a whole number >= 0, got True"),
    (lambda: whole(2.5, "a.n", SRC, 1, 9), "a.n must be a whole number in 1..9, got 2.5"),
    (lambda: whole(0, "a.n", SRC, 1), "a.n must be a whole number >= 1, got 0"),
    (lambda: whole(10, "a.n", SRC, 1, 9), "a.n must be a whole number in 1..9, got 10"),
    (lambda: whole(float("inf"), "a.n", SRC), "a.n must be a whole number"),
    (lambda: numbers("1, 2", "a.v", SRC), "a.v must be a list of numbers, got '1, 2'"),
    (lambda: numbers([], "a.v", SRC), "a.v is empty"),
    (lambda: numbers([1, "x"], "a.v", SRC), "a.v[1] must be a number, got 'x'"),
    (lambda: numbers([1, 2, 3], "a.v", SRC, 2), "a.v must have 2 entries, got 3"),
    (lambda: boolean(1, "a.b", SRC), "a.b must be true or false, got 1"),
    (lambda: choice(3, "a.c", SRC, ("x", "y")), "a.c must be one of x, y, got 3"),
    (lambda: table({"t": 1}, "t", SRC, where="a."), "a.t must be a table"),
    (lambda: table({}, "t", SRC), r"missing table [t]"),
    (lambda: required({}, "k", "a.", SRC), "missing key a.k"),
    (lambda: array({"s": {}}, "s", SRC), "s must be an array of tables ([[s]])"),
    (lambda: nonnegative(-1, "a.d", SRC), "a.d must not be negative, got -1.0"),
])
def test_validator_names_the_file_and_the_key(call, text):
    with pytest.raises(ParameterError) as err:
        call()
    assert str(err.value).startswith(f"{SRC}: ") and text in str(err.value)


def test_validators_accept_what_they_promise():
    assert whole(1e5, "n", SRC, 1) == 100000 and isinstance(whole(3.0, "n", SRC), int)
    assert numbers((1, 2.5), "v", SRC, 2) == (1.0, 2.5)
    assert table({}, "t", SRC, required=False) == {} and array({}, "s", SRC) == []


# ----------------------------------------------------------------------------- controller specs

def _fields(t: OutputLimitSpec) -> dict:
    return {f.name: getattr(t, f.name) for f in dataclasses.fields(t)}


@pytest.mark.parametrize("name", shipped_specs())
def test_shipped_constraint_fields_are_the_files_values(name):
    """Every key a shipped spec writes in [constraints.*] is its field's value (read here with tomllib)."""
    raw = tomllib.loads((DATA_DIR / f"{name}.toml").read_text()).get("constraints", {})
    spec = load_spec(name)
    for kind in ("current", "gap", "zone"):
        t = getattr(spec, kind)
        assert (t is None) == (kind not in raw)
        for key, value in raw.get(kind, {}).items():
            if key == "model":
                names = value if isinstance(value, list) else [value]
                want = tuple(dict.fromkeys(m for v in names for m in (("lti", "ltp") if v == "both" else (v,))))
                assert t.models == want and t.model == "+".join(want)
            elif key == "zone":
                assert t.peak == ZONES[value]
            elif key in ("box", "ellipsoid"):
                assert t.set == key and t.widths == tuple(value)
            else:
                assert getattr(t, key) == value, (name, kind, key)
    assert dict(spec.bounds) == {k: tuple(v) for k, v in raw.get("bounds", {}).items()}


def test_constraint_defaults_chain_and_fields_are_frozen():
    c = parse_constraints({"current": {"horizon_s": 0.01, "model": ["ltp", "both", "nonlinear"]},
                           "gap": {"box": [1e-5, 1e-5, 1e-5, 1e-5]}}, SRC, x0_given=True, sampled=True)
    cur, gap = c.current, c.gap
    assert isinstance(cur, CurrentLimitSpec) and isinstance(gap, GapLimitSpec)
    # the LTP horizon defaults to the LTI one, the nonlinear one to the LTP one
    assert cur.ltp_horizon_s == cur.nonlinear_horizon_s == 0.01 and cur.models == ("ltp", "lti", "nonlinear")
    assert cur.limit is None and cur.set == "x0" and cur.widths is None
    assert gap.set == "box" and gap.widths == (1e-5,) * 4 and gap.fraction == 0.5 and gap.method == "trajectory"
    assert not gap.time_varying and cur.time_varying
    with pytest.raises(dataclasses.FrozenInstanceError):
        cur.phases = 3
    assert dataclasses.replace(cur, phases=3).phases == 3 and cur.phases == 16


@pytest.mark.parametrize("cons, text", [
    ({"current": {"horizon_s": -1.0}}, "constraints.current.horizon_s must be positive, got -1.0"),
    ({"current": {"limit": 0}}, "constraints.current.limit must be positive, got 0.0"),
    ({"gap": {"fraction": "half"}}, "constraints.gap.fraction must be a number, got 'half'"),
    ({"current": {"verify_rounds": 1.5, "model": "ltp"}},
     "constraints.current.verify_rounds must be a whole number"),
    ({"current": {"box": [1e-5], "ellipsoid": [1e-5]}}, "constraints.current.set: give one initial set"),
    ({"current": {"ellipsoid": [1e-5] * 4}, "gap": {"model": []}}, "constraints.gap.model must name at least one"),
    ({"zone": {"zone": "D"}}, "constraints.zone.zone must be one of A, B, C, got 'D'"),
    ({"zone": {"points": 5}}, "constraints.zone.points must be a whole number >= 10, got 5"),
    ({"zone": 3.0}, "constraints.zone must be a table"),
    ({"bounds": {"kd": [0.0, -1.0]}}, "constraints.bounds.kd is empty: [0, -1]"),
    ({"bounds": {"kd": [0.0]}}, "constraints.bounds.kd must have 2 entries, got 1"),
    ({"current": {"spread": 1}}, "unknown key(s) constraints.current.spread"),
])
def test_bad_constraint_names_the_file_and_the_key(cons, text):
    with pytest.raises(ParameterError) as err:
        spec_from_dict({"controller": {"form": "filtered-pd"}, "design": {"x0": X0}, "constraints": cons}, SRC)
    assert str(err.value).startswith(f"{SRC}: ") and text in str(err.value)


def test_current_limit_defaults_to_the_bias_current():
    i0 = tomllib.loads(shipped_path("prototype").read_text())["magnetic"]["I_0"]
    assert CurrentLimitSpec().amperes(mancal.load_system("prototype"), SRC) == i0
    assert CurrentLimitSpec(limit=0.5).amperes(mancal.load_system("academic"), SRC) == 0.5
    with pytest.raises(ParameterError, match=r"f.toml: constraints.current.limit is needed"):
        CurrentLimitSpec().amperes(mancal.load_system("academic"), SRC)


# ----------------------------------------------------------------------------- sweep specs

SWEEP = {"kind": "sweep", "system": "prototype", "gain": {"design": "pd2p"},
         "parameters": {"w": {"relative": 0.1}}, "scenarios": {"count": 10, "seed": 1}}


def test_sweep_gain_is_a_dataclass_with_its_table_form():
    spec = parse_spec(SWEEP, source=SRC)
    assert spec.gain == GainSpec(design="pd2p") and spec.gain.kind == "design" and spec.gain.path is None
    lqr = spec.with_options(gain={"design": "lqr", "method": "care"})
    assert lqr.gain.method == "care" and lqr.to_dict()["gain"] == {"design": "lqr", "method": "care"}
    # the file form parses back to the same spec (and the same hash)
    again = parse_spec(lqr.to_dict(), source=SRC)
    assert again.gain == lqr.gain and again.spec_hash() == lqr.spec_hash()
    env = load_sweep_spec("prototype-envelope")
    assert parse_spec(env.to_dict(), source="again").spec_hash() == env.spec_hash()


@pytest.mark.parametrize("change, text", [
    ({"gain": {"design": "pd2p", "method": 3}}, "gain.method must be a string, got 3"),
    ({"gain": {"design": 3}}, "gain.design must be one of"),
    ({"scenarios": {"count": 1.5, "seed": 1}}, "scenarios.count must be a whole number in 1..100000000, got 1.5"),
    ({"scenarios": {"count": 10, "seed": -1}}, "scenarios.seed must be a whole number in 0.."),
    ({"figures": {"cost": "h2"}}, "figures.cost must be one of x0, trace, got 'h2'"),
    ({"figures": {"x0": []}}, "figures.x0 is empty"),
    ({"plots": {"bins": 1}}, "plots.bins must be a whole number in 2..1000, got 1"),
    ({"parameters": {"w": {"values": []}}, "scenarios": {}}, "parameters.w.values is empty"),
    ({"parameters": {"w": {"relative": 0.1, "scale": "log"}}},
     "parameters.w.scale must be one of absolute, nominal"),
    ({"name": 3}, "name must be a string, got 3"),
])
def test_bad_sweep_spec_names_the_file_and_the_key(change, text):
    with pytest.raises(ParameterError) as err:
        parse_spec({**SWEEP, **change}, source=SRC)
    assert str(err.value).startswith(f"{SRC}: ") and text in str(err.value)


# ----------------------------------------------------------------------------- machine files

MACHINE = {"kind": "machine", "rotor": {"mass": 2.0},
           "bearings": [{"name": "b", "phases": [{"topology": "three_pole"}, {"topology": "three_pole",
                                                                              "waveform": "tan"}]}]}


@pytest.mark.parametrize("doc, text", [
    (MACHINE, "bearings[0].phases[1].waveform must be one of sin, cos, got 'tan'"),
    ({**MACHINE, "bearings": [{"name": "b", "phases": [{"name": "A"}]}]},
     "missing key bearings[0].phases[0].topology"),
    ({**MACHINE, "bearings": [{"name": "b", "topology": "three_pole"}], "sensors": {"name": "s"}},
     "sensors must be an array of tables ([[sensors]])"),
    ({**MACHINE, "rotor": {"mass": 2.0, "I_xx": 1e-3, "I_yy": 1e-3, "I_zz": -1.0}},
     "rotor.I_zz must not be negative"),
])
def test_machine_errors_name_the_key(doc, text):
    with pytest.raises(ParameterError) as err:
        parse_machine(doc, source=SRC)
    assert str(err.value).startswith(f"{SRC}: ") and text in str(err.value)


def test_machine_phases_read_back():
    doc = {**MACHINE, "excitation": {"kind": "magnetizing", "w": 754.0, "slip": 0.05, "tau_r": 0.1,
                                     "tau_mag": 0.1, "pole_pairs": 1}}
    doc["bearings"] = [{"name": "b", "phases": [{"topology": "three_pole"}, {"topology": "three_pole",
                                                                             "waveform": "cos"}]}]
    m = parse_machine(doc, source=SRC)
    assert [(p.name, p.waveform) for p in m.bearings[0].phases] == [("A", "sin"), ("B", "cos")]
    assert m.bearings[0].phases[0].topology is m.bearings[0].phases[1].topology     # parsed once


def test_a_sample_time_too_long_for_the_plant_is_a_clear_error_not_numpy_overflow(tmp_path):
    """Ts = 0.1 s on the prototype (open-loop growth exp(63) per sample) used to print NumPy's
    overflow warnings and then fail on the spectral radius; it is refused naming Ts."""
    import warnings

    from mancal.errors import ArgumentError
    from mancal.synthesis.spec_design import design_from_spec

    spec = tmp_path / "slow.toml"
    spec.write_text('system = "prototype"\n[controller]\nform = "filtered-pd"\ntied = "axes"\ntau = 1e-4\n'
                    'initial = [-11155.7, -21.733]\n[loop.digital]\nTs = 0.1\ndelay_samples = 1\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ArgumentError, match=r"Ts = 0.1 s is too long for this plant"):
            design_from_spec(str(spec))
