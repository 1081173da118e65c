"""One CLI vocabulary: negative vector values, flag aliases, the help texts, what a command imports."""
import json
import subprocess
import sys

import numpy as np
import pytest

import mancal
from mancal.cli.main import VOCABULARY, build_parser, join_negative_values, main
from mancal.loop.spec import shipped_specs

ACAD_X0 = "-1e-4,-1e-4,0,0"


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from mancal.cli.main import main; sys.exit(main())", *args]


# ----------------------------------------------------------------------------- negative values

def test_negative_x0_after_a_space_is_the_same_as_with_equals(capsys):
    rc1, out1, err1 = run(capsys, "design", "lqrd", "--system", "academic", "--x0", ACAD_X0, "--json")
    rc2, out2, _ = run(capsys, "design", "lqrd", "--system", "academic", f"--x0={ACAD_X0}", "--json")
    assert rc1 == rc2 == 0, err1
    d1, d2 = json.loads(out1), json.loads(out2)
    assert d1["x0"] == [-1e-4, -1e-4, 0.0, 0.0] and d1["F"] == d2["F"]


@pytest.mark.parametrize("argv", [
    ["region", "--system", "academic", "--json", "--angles", "-45,180", "--step-deg", "15"],
    ["region", "--system", "academic", "--json", "--center", "-4,-4.5", "--step-deg", "15"],
    ["simulate", "--system", "academic", "--law", "lqr", "--model", "lti", "--x0", "-1e-4,0,0,0",
     "--t-end", "0.5", "--json"],
    ["bound", "--system", "academic", "--x0", "-1,0,0,0", "--json"],
])
def test_every_vector_flag_takes_a_leading_minus(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert "expected one argument" not in err
    assert rc == 0, err
    json.loads(out)


def test_the_pre_pass_joins_only_value_flags_with_number_lists():
    parser = build_parser("design")
    assert join_negative_values(parser, ["design", "lqr", "--json", "--x0", "-1,2"]) == \
        ["design", "lqr", "--json", "--x0=-1,2"]
    # A flag without a value, a non-numeric token, an option after a value flag: left alone.
    assert join_negative_values(parser, ["design", "lqr", "--json", "-1"]) == ["design", "lqr", "--json", "-1"]
    assert join_negative_values(parser, ["design", "lqr", "--x0", "--json"]) == ["design", "lqr", "--x0", "--json"]
    assert join_negative_values(parser, ["design", "lqr", "--x0", "-x"]) == ["design", "lqr", "--x0", "-x"]


def test_a_bad_negative_value_is_still_a_one_line_error(capsys):
    rc, _, err = run(capsys, "design", "lqrd", "--system", "academic", "--x0", "-1e-4,-1e-4")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--x0" in err and "4 entries" in err


# ----------------------------------------------------------------------------- help texts

def test_top_level_help_lists_130_and_the_vocabulary(capsys):
    rc, out, _ = run(capsys, "--help")
    assert rc == 0
    assert "130  interrupted" in out
    for flag in ("--system", "--x0", "--design-x0", "--t-end", "--figure", "--out", "--count", "--points", "--json"):
        assert f"  {flag} " in out


@pytest.mark.parametrize("command", ["model", "design", "analyze", "region", "simulate", "bound", "sweep",
                                     "reproduce", "audit", "derive"])
def test_every_command_help_has_the_vocabulary(capsys, command):
    rc, out, _ = run(capsys, command, "--help")
    assert rc == 0 and VOCABULARY.strip().splitlines()[0] in out


def test_design_help_lists_every_shipped_spec(capsys):
    rc, out, _ = run(capsys, "design", "--help")
    text = " ".join(out.split())
    assert rc == 0
    for name in shipped_specs():
        assert name in text.replace("- ", "-"), name  # argparse may break a name at its hyphen


# ----------------------------------------------------------------------------- aliases

def test_region_figure_and_out_are_one_flag(capsys, tmp_path):
    for flag in ("--figure", "--out"):
        rc, out, err = run(capsys, "region", "--system", "academic", "--step-deg", "15", flag, str(tmp_path / flag[2:]))
        assert rc == 0, err
        assert (tmp_path / f"{flag[2:]}.png").is_file() and (tmp_path / f"{flag[2:]}.svg").is_file()


def test_analyze_points_and_its_alias_count(capsys):
    for flag in ("--points", "--count"):
        rc, out, err = run(capsys, "analyze", "floquet", "--law", "pd2p", "--system", "prototype", flag, "3",
                           "--json")
        assert rc == 0, err
        assert json.loads(out)["sweep"]["points"] == 3
    rc, _, err = run(capsys, "analyze", "margins", "--law", "lqr", "--points", "3")
    assert rc == 2 and "--points" in err and len(err.strip().splitlines()) == 1


def test_design_out_writes_a_gain_file_that_analyze_reads(capsys, tmp_path):
    path = tmp_path / "lqr.json"
    rc, out, err = run(capsys, "design", "lqr", "--system", "academic", "--out", str(path))
    assert rc == 0, err
    d = json.loads(path.read_text())
    F = mancal.design(mancal.load_system("academic"), "lqr").F
    np.testing.assert_allclose(d["F"], F, rtol=1e-12)  # JSON prints 17 digits: round trip exact
    rc, out, err = run(capsys, "analyze", "margins", "--system", "academic", "--gain", str(path), "--json")
    assert rc == 0, err
    assert "does not stabilize" not in err
    rc, _, err = run(capsys, "design", "lqr", "--system", "academic", "--out", str(tmp_path / "x.txt"))
    assert rc == 2 and ".json" in err


# ----------------------------------------------------------------------------- start-up

_PROBE = ("import sys, runpy; sys.argv = ['mancal', *sys.argv[1:]]\n"
          "from mancal.cli.main import main\n"
          "rc = main(sys.argv[1:])\n"
          "heavy = ('matplotlib', 'pandas', 'scipy.optimize', 'dask', 'sympy')\n"
          "print('IMPORTED', ','.join(m for m in heavy if m in sys.modules))\n")


@pytest.mark.parametrize("argv, allowed", [
    (["model", "--system", "prototype"], set()),
    (["design", "lqr", "--system", "academic"], set()),
    (["--help"], set()),
    (["region", "--system", "academic", "--json", "--step-deg", "15"], set()),
    (["analyze", "margins", "--law", "lqr", "--system", "academic"], {"scipy.optimize"}),
])
def test_a_command_imports_only_what_it_uses(argv, allowed):
    proc = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, timeout=120)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("IMPORTED")][-1]
    imported = set(filter(None, line.split(" ", 1)[1].split(",")))
    assert imported <= allowed, (argv, imported)


def test_dir_of_the_package_is_its_api():
    names = dir(mancal)
    assert "load_system" in names and "design" in names and "__version__" in names
    assert not [n for n in names if n.startswith("_") and n != "__version__"]
    assert "importlib" not in names and "Any" not in names


def test_keyboard_interrupt_is_status_130(monkeypatch, capsys):
    from mancal.cli.commands import model

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(model, "run", interrupted)
    rc, _, err = run(capsys, "model")
    assert rc == 130 and err.strip() == "mancal model: interrupted"


def test_region_figure_samples_the_full_circle_by_default(capsys, tmp_path):
    rc, out, err = run(capsys, "region", "--system", "academic", "--json", "--step-deg", "15",
                       "--figure", str(tmp_path / "r"))
    assert rc == 0, err
    angles = json.loads(out)["angles_deg"]
    assert angles[0] == -180 and angles[-1] == 180  # the lower-left quadrant is traced
    rc, out, _ = run(capsys, "region", "--system", "academic", "--json", "--step-deg", "15")
    angles = json.loads(out)["angles_deg"]
    assert rc == 0 and angles[0] == -45 and angles[-1] == 180  # boundary data: the thesis's rays


def test_t_end_and_figure_mean_the_same_in_bound_and_simulate(capsys, tmp_path):
    outs = []
    for flag in ("--t-end", "--horizon"):
        rc, out, err = run(capsys, "bound", "--system", "academic", "--x0", "1,0,0,0", flag, "5", "--json")
        assert rc == 0, err
        outs.append(json.loads(out))
    assert outs[0]["horizon_s"] == outs[1]["horizon_s"] == 5.0 and outs[0]["cost"] == outs[1]["cost"]
    for flag in ("--figure", "--out"):
        rc, _, err = run(capsys, "simulate", "--system", "academic", "--law", "lqr", "--model", "lti",
                         "--t-end", "0.5", flag, str(tmp_path / flag[2:]))
        assert rc == 0, err
        assert (tmp_path / f"{flag[2:]}.png").is_file()
