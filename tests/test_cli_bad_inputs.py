"""Bad command-line input: every call ends in one clean line on stderr, before the work is done.

Each case is ``(argv, status, pattern)``: the exit status documented in :mod:`mancal.cli.main`
(2 bad input, 3 numerical failure, 4 output location, 1 a failed result), and a regular
expression the one error line must match (it names the flag, file or key at fault). Every
call must also: print no traceback, put nothing but warnings besides that one line on
stderr, write nothing on stdout (except ``design --json``, which prints the failed result),
and return quickly (the budgets refuse before allocating). ``{d}`` in an argument is the
folder of prepared bad files (see :func:`files`), ``{gain}`` a prototype LQR gain file.
"""
from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from mancal.cli.main import main
from mancal.errors import ParameterWarning

PROTO_TOML = None  # filled by the fixture


@pytest.fixture(scope="module")
def files(tmp_path_factory, prototype, proto_lqr):
    """A folder of bad (and a few good) input files, made once."""
    from mancal.model.params import shipped_path

    d = tmp_path_factory.mktemp("bad")
    proto = shipped_path("prototype").read_text()
    user = proto[: proto.index("[acknowledged]")]  # the prototype as a user's file

    def toml(name, text):
        (d / name).write_text(text)

    def swap(text, old, new):
        assert old in text, old
        return text.replace(old, new, 1)

    toml("proto.toml", user)
    toml("mass_huge.toml", swap(user, "m = 4.9100 ", "m = 1e300 "))
    toml("mass_big.toml", swap(user, "m = 4.9100 ", "m = 4.91e6 "))
    toml("gap_tiny.toml", swap(user, "h = 4.0000e-4", "h = 1e-12"))
    toml("kh_huge.toml", swap(user, "K_h = 1.3680e3", "K_h = 1e300"))
    toml("w_huge.toml", swap(user, "w = 753.9822368615503", "w = 1e300"))
    toml("current_huge.toml", swap(user, "I_0 = 1.1700", "I_0 = 1e300"))
    toml("mass_string.toml", swap(user, "m = 4.9100 ", 'm = "4.91 kg" '))
    toml("mass_bool.toml", swap(user, "m = 4.9100 ", "m = true "))
    toml("mass_nan.toml", swap(user, "m = 4.9100 ", "m = nan "))
    toml("mass_inf.toml", swap(user, "m = 4.9100 ", "m = inf "))
    toml("mass_negative.toml", swap(user, "m = 4.9100 ", "m = -4.91 "))
    toml("mass_missing.toml", swap(user, "m = 4.9100 ", "mass = 4.91 "))
    toml("unknown_key.toml", swap(user, "[rotor]\n", "[rotor]\ncolour = 1\n"))
    toml("sigma_one.toml", swap(user, "sigma = 0.05", "sigma = 1.0"))
    toml("poles_frac.toml", swap(user, "pole_pairs = 2", "pole_pairs = 1.5"))
    toml("ack_unknown.toml", user + '\n[acknowledged]\n"rotor.mass" = 1.0\n')
    toml("q_string.toml", swap(user, "Q_diag = [1, 1, 1, 1, 0, 0, 0, 0]", 'Q_diag = [1, "one", 1, 1, 0, 0, 0, 0]'))
    toml("q_negative.toml", swap(user, "Q_diag = [1, 1, 1, 1, 0, 0, 0, 0]", "Q_diag = [1, 1, 1, -1, 0, 0, 0, 0]"))
    toml("r_zero.toml", swap(user, "R_diag = [1, 1, 1, 1]", "R_diag = [1, 1, 1, 0]"))
    toml("r_short.toml", swap(user, "R_diag = [1, 1, 1, 1]", "R_diag = [1, 1, 1]"))
    toml("bad.toml", "kind = \n")
    toml("nokind.toml", 'name = "x"\n')
    toml("magic.toml", 'kind = "magic"\n')
    toml("empty.toml", "")
    toml("whitespace.toml", "  \n\n")
    ss = 'kind = "state-space"\n[state_space]\nA = {A}\nB = {B}\n[weights]\nQ_diag = {Q}\nR_diag = [1]\n'
    toml("ss_ragged.toml", ss.format(A="[[0, 1], [2]]", B="[[0], [1]]", Q="[1, 0]"))
    toml("ss_notsquare.toml", ss.format(A="[[0, 1, 2], [2, 3, 4]]", B="[[0], [1]]", Q="[1, 0]"))
    toml("ss_brows.toml", ss.format(A="[[0, 1], [2, 3]]", B="[[0], [1], [2]]", Q="[1, 0]"))
    toml("ss_huge.toml", ss.format(A="[[0, 1], [1e300, 3]]", B="[[0], [1]]", Q="[1, 0]"))
    toml("ss_string.toml", ss.format(A='[[0, 1], ["x", 3]]', B="[[0], [1]]", Q="[1, 0]"))
    toml("ss_qsize.toml", ss.format(A="[[0, 1], [2, 3]]", B="[[0], [1]]", Q="[1, 0, 0]"))
    toml("ss_flat.toml", ss.format(A="[0, 1, 2, 3]", B="[[0], [1]]", Q="[1, 0]"))
    toml("ss_signals.toml", ss.format(A="[[0, 1], [2, 3]]", B="[[0], [1]]", Q="[1, 0]")
         + '[signals]\nstates = ["a"]\n')
    toml("unstab.toml", ss.format(A="[[1.0, 0.0], [0.0, -1.0]]", B="[[0.0], [1.0]]", Q="[1, 1]"))
    toml("so_missing.toml", 'kind = "second-order"\n[second_order]\nA21 = [[1]]\nA22 = [[1]]\n'
         '[weights]\nQ_diag = [1, 0]\nR_diag = [1]\n')
    toml("zone_mimo_bad.toml", 'system = "prototype"\n[controller]\nform = "filtered-pd"\ntau = 1e-4\n'
         'initial = [-11155.7, -21.733]\n[design]\ncriterion = "trace"\n'
         '[constraints.zone]\npeak = 2.0\nmimo = 0.5\n')
    (d / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (d / "latin1.toml").write_bytes("name = \"caf\xe9\"\n".encode("latin-1"))
    (d / "huge.toml").write_bytes(b"# " + b"x" * (2 << 20) + b"\n")
    (d / "folder.toml").mkdir()
    (d / "fig.svg").mkdir()
    (d / "regular").write_text("not a folder\n")

    # gains (prototype: 4 x 8; academic: 2 x 4)
    np.save(d / "gain.npy", proto_lqr)
    np.save(d / "gain_shape.npy", np.zeros((4, 7)))
    np.save(d / "gain_nan.npy", np.full((4, 8), np.nan))
    np.save(d / "zero_acad.npy", np.zeros((2, 4)))
    np.save(d / "unstable_proto.npy", np.zeros((4, 8)))
    (d / "gain_garbage.npy").write_bytes(b"\x93NUMPY garbage")
    (d / "gain.txt").write_text("1 2 3\n")
    (d / "gain_bad.json").write_text("{not json")
    (d / "gain_noF.json").write_text(json.dumps({"G": [[1]]}))
    (d / "gain_strings.json").write_text(json.dumps([["a", "b", "c", "d"], ["e", "f", "g", "h"]]))
    (d / "gain_ragged.json").write_text(json.dumps([[1, 2, 3, 4], [1, 2]]))
    (d / "gain_empty.csv").write_text("")
    (d / "gain_text.csv").write_text("a,b,c,d\ne,f,g,h\n")
    (d / "gain_folder.json").mkdir()
    # structures (academic: 2 x 4)
    (d / "mask_strings.json").write_text(json.dumps([["x", "0", "x", "0"], ["0", "x", "0", "x"]]))
    (d / "mask_shape.json").write_text(json.dumps([[1, 0], [0, 1]]))
    (d / "mask_bad.json").write_text("[[1, 0,")
    (d / "mask_twokinds.json").write_text(json.dumps({"mask": [[1, 0, 1, 0]], "labels": [[1, 0, 1, 0]]}))
    (d / "mask_text.csv").write_text("x,y,z,w\n")
    (d / "mask.yaml").write_text("- [1, 0]\n")
    return d


#: (argv, exit status, pattern of the error line). Grouped by class of bad input.
CASES = {
    # --- usage: argparse (2) -------------------------------------------------------------
    "usage/no command": ([], 2, r"required: COMMAND"),
    "usage/unknown command": (["frobnicate"], 2, r"invalid choice: 'frobnicate'"),
    "usage/unknown flag": (["model", "--sytem", "academic"], 2, r"unrecognized arguments: --sytem"),
    "usage/design no law": (["design"], 2, r"required: law"),
    "usage/design bad law": (["design", "h-infinity"], 2, r"invalid choice: 'h-infinity'"),
    "usage/simulate no gain": (["simulate"], 2, r"one of the arguments --law --gain is required"),
    "usage/simulate law and gain": (["simulate", "--law", "lqr", "--gain", "x.npy"], 2, r"not allowed with"),
    "usage/simulate bad model": (["simulate", "--law", "lqr", "--model", "quantum"], 2, r"--model: invalid choice"),
    "usage/t-end text": (["simulate", "--law", "lqr", "--t-end", "soon"], 2, r"--t-end: must be a positive number"),
    "usage/t-end nan": (["simulate", "--law", "lqr", "--t-end", "nan"], 2, r"--t-end: must be a positive number"),
    "usage/t-end inf": (["simulate", "--law", "lqr", "--t-end", "inf"], 2, r"--t-end: must be a positive number"),
    "usage/t-end zero": (["simulate", "--law", "lqr", "--t-end", "0"], 2, r"--t-end: must be a positive number"),
    "usage/t-end negative": (["simulate", "--law", "lqr", "--t-end=-1"], 2, r"--t-end: must be a positive"),
    "usage/stop bad": (["simulate", "--law", "lqr", "--stop", "never"], 2, r"--stop: invalid choice"),
    "usage/step-deg zero": (["region", "--step-deg", "0"], 2, r"--step-deg: must be a positive number"),
    "usage/step-deg text": (["region", "--step-deg", "fine"], 2, r"--step-deg: must be a positive number"),
    "usage/region tol negative": (["region", "--tol=-1e-6"], 2, r"--tol: must be a positive number"),
    "usage/region method": (["region", "--method", "newton"], 2, r"--method: invalid choice"),
    "usage/design tol zero": (["design", "pd2p", "--system", "academic", "--tol", "0"], 2, r"--tol: must be"),
    "usage/design max-iter zero": (["design", "pd2p", "--system", "academic", "--max-iter", "0"], 2,
                                   r"--max-iter: must be a positive integer"),
    "usage/design max-iter frac": (["design", "pd2p", "--system", "academic", "--max-iter", "2.5"], 2,
                                   r"--max-iter: must be a positive integer"),
    "usage/design criterion": (["design", "pd2p", "--criterion", "cheapest"], 2, r"--criterion: invalid choice"),
    "usage/analyze kind": (["analyze", "bode", "--law", "lqr"], 2, r"invalid choice: 'bode'"),
    "usage/count zero": (["analyze", "floquet", "--law", "lqr", "--count", "0"], 2, r"--count: must be a positive"),
    "usage/count text": (["analyze", "floquet", "--law", "lqr", "--count", "many"], 2, r"--count: must be"),
    "usage/omega negative": (["analyze", "floquet", "--law", "lqr", "--omega=-5"], 2, r"--omega: must be a positive"),
    "usage/w-min nan": (["analyze", "floquet", "--law", "lqr", "--w-min", "nan"], 2, r"--w-min: must be a positive"),
    "usage/iterations zero": (["analyze", "attraction", "--law", "lqr", "--iterations", "0"], 2,
                              r"--iterations: must be a positive integer"),
    "usage/audit status": (["audit", "--status", "dubious"], 2, r"--status: invalid choice"),
    # --- the parameter file given as --system (2) ----------------------------------------
    "system/unknown name": (["model", "--system", "protoype"], 2, r"unknown system 'protoype'.*shipped systems"),
    "system/missing toml": (["model", "--system", "{d}/nothing.toml"], 2, r"nothing.toml' does not exist"),
    "system/missing path": (["model", "--system", "{d}/nothing"], 2, r"nothing' does not exist"),
    "system/directory": (["model", "--system", "{d}"], 2, r"is a directory, not a TOML file"),
    "system/directory.toml": (["model", "--system", "{d}/folder.toml"], 2, r"folder.toml' is a directory"),
    "system/dev null": (["model", "--system", "/dev/null"], 2, r"'/dev/null' is not a regular file"),
    "system/binary": (["model", "--system", "{d}/binary.toml"], 2, r"binary.toml' is binary"),
    "system/latin1": (["model", "--system", "{d}/latin1.toml"], 2, r"latin1.toml' is not UTF-8 text"),
    "system/oversized": (["model", "--system", "{d}/huge.toml"], 2, r"huge.toml' has \d+ bytes"),
    "system/empty": (["model", "--system", "{d}/empty.toml"], 2, r"empty.toml' is empty"),
    "system/whitespace": (["model", "--system", "{d}/whitespace.toml"], 2, r"whitespace.toml' is empty"),
    "system/bad toml": (["model", "--system", "{d}/bad.toml"], 2, r"bad.toml: not valid TOML"),
    "system/no kind": (["model", "--system", "{d}/nokind.toml"], 2, r"nokind.toml: missing key 'kind'"),
    "system/unknown kind": (["model", "--system", "{d}/magic.toml"], 2, r"magic.toml: key 'kind' is 'magic'"),
    "system/regular file as folder": (["model", "--system", "{d}/regular/x.toml"], 2, r"does not exist"),
    # --- parameter values: the key is named (2) -------------------------------------------
    "param/mass 1e300": (["model", "--system", "{d}/mass_huge.toml"], 2,
                         r"mass_huge.toml: rotor.m = 1e\+300 kg is outside"),
    "param/gap 1e-12": (["model", "--system", "{d}/gap_tiny.toml"], 2, r"magnetic.h = 1e-12 m is outside.*atomic"),
    "param/K_h 1e300": (["model", "--system", "{d}/kh_huge.toml"], 2, r"axial_bearing.K_h = 1e\+300"),
    "param/w 1e300": (["model", "--system", "{d}/w_huge.toml"], 2, r"motor.w = 1e\+300"),
    "param/I_0 1e300": (["design", "lqr", "--system", "{d}/current_huge.toml"], 2, r"magnetic.I_0 = 1e\+300"),
    "param/mass string": (["model", "--system", "{d}/mass_string.toml"], 2, r"rotor.m must be a number, got '4.91 kg'"),
    "param/mass bool": (["model", "--system", "{d}/mass_bool.toml"], 2, r"rotor.m must be a number, got True"),
    "param/mass nan": (["model", "--system", "{d}/mass_nan.toml"], 2, r"rotor.m must be finite"),
    "param/mass inf": (["model", "--system", "{d}/mass_inf.toml"], 2, r"rotor.m must be finite"),
    "param/mass negative": (["model", "--system", "{d}/mass_negative.toml"], 2, r"rotor.m must be positive"),
    "param/mass missing": (["model", "--system", "{d}/mass_missing.toml"], 2, r"unknown key\(s\) rotor.mass"),
    "param/unknown key": (["model", "--system", "{d}/unknown_key.toml"], 2, r"unknown key\(s\) rotor.colour"),
    "param/sigma 1": (["model", "--system", "{d}/sigma_one.toml"], 2, r"motor.sigma must be in the open interval"),
    "param/pole pairs": (["model", "--system", "{d}/poles_frac.toml"], 2, r"motor.pole_pairs must be a positive int"),
    "param/ack unknown": (["model", "--system", "{d}/ack_unknown.toml"], 2, r"acknowledged.rotor.mass is not a param"),
    "param/Q string": (["model", "--system", "{d}/q_string.toml"], 2, r"weights.Q_diag\[1\] must be a number"),
    "param/Q negative": (["model", "--system", "{d}/q_negative.toml"], 2, r"weights.Q must be positive semidefinite"),
    "param/R singular": (["model", "--system", "{d}/r_zero.toml"], 2, r"weights.R must be positive definite"),
    "param/R size": (["model", "--system", "{d}/r_short.toml"], 2, r"weights.R must be 4x4, got 3x3"),
    "param/ss ragged": (["model", "--system", "{d}/ss_ragged.toml"], 2, r"state_space.A has rows of different"),
    "param/ss not square": (["model", "--system", "{d}/ss_notsquare.toml"], 2, r"state_space.A must be square"),
    "param/ss B rows": (["model", "--system", "{d}/ss_brows.toml"], 2, r"state_space.B must have 2 rows"),
    "param/ss 1e300": (["design", "lqr", "--system", "{d}/ss_huge.toml"], 2,
                       r"state_space.A\[1\]\[0\] = 1e\+300 exceeds"),
    "param/ss string": (["model", "--system", "{d}/ss_string.toml"], 2, r"state_space.A\[1\]\[0\] must be a number"),
    "param/ss Q size": (["model", "--system", "{d}/ss_qsize.toml"], 2, r"weights.Q must be 2x2, got 3x3"),
    "param/ss flat": (["model", "--system", "{d}/ss_flat.toml"], 2, r"state_space.A must be a list of rows"),
    "param/ss signals": (["model", "--system", "{d}/ss_signals.toml"], 2, r"signals.states must have 2 entries"),
    "param/so missing": (["model", "--system", "{d}/so_missing.toml"], 2, r"missing key second_order.B2"),
    # --- gain files: --gain, --init (2) ---------------------------------------------------
    "gain/missing": (["simulate", "--gain", "{d}/nothing.npy"], 2, r"--gain: no such file"),
    "gain/directory": (["simulate", "--gain", "{d}/gain_folder.json"], 2, r"--gain: no such file"),
    "gain/dev null": (["simulate", "--gain", "/dev/null"], 2, r"--gain: no such file '/dev/null'"),
    "gain/shape": (["simulate", "--gain", "{d}/gain_shape.npy"], 2, r"--gain must have shape 4x8"),
    "gain/nan": (["simulate", "--gain", "{d}/gain_nan.npy"], 2, r"--gain.*non-finite"),
    "gain/garbage npy": (["simulate", "--gain", "{d}/gain_garbage.npy"], 2, r"--gain: cannot read .*gain_garbage.npy"),
    "gain/suffix": (["simulate", "--gain", "{d}/gain.txt"], 2, r"--gain: .*must be .npy, .csv or .json"),
    "gain/bad json": (["simulate", "--gain", "{d}/gain_bad.json"], 2, r"--gain: cannot read .*gain_bad.json"),
    "gain/json no F": (["simulate", "--gain", "{d}/gain_noF.json"], 2, r"--gain: .*no key 'F'"),
    "gain/json strings": (["simulate", "--gain", "{d}/gain_strings.json"], 2, r"--gain: cannot read .*gain_strings"),
    "gain/json ragged": (["simulate", "--gain", "{d}/gain_ragged.json"], 2, r"--gain: cannot read .*gain_ragged"),
    "gain/empty csv": (["simulate", "--gain", "{d}/gain_empty.csv"], 2, r"--gain"),
    "gain/text csv": (["simulate", "--gain", "{d}/gain_text.csv"], 2, r"--gain: cannot read .*gain_text.csv"),
    "gain/analyze missing": (["analyze", "margins", "--gain", "{d}/nothing.json"], 2, r"--gain: no such file"),
    "init/missing": (["design", "pd2p", "--system", "academic", "--init", "{d}/nothing.npy"], 2, r"no such file"),
    "init/shape": (["design", "pd2p", "--system", "academic", "--init", "{d}/gain_shape.npy"], 2,
                   r"must have shape 2x4"),
    "init/strings": (["design", "pd2p", "--system", "academic", "--init", "{d}/gain_strings.json"], 2,
                     r"init gain in gain_strings.json: cannot read"),
    # --- structures: --structure (2) ------------------------------------------------------
    "structure/none": (["design", "structured", "--system", "academic"], 2, r"needs a structure"),
    "structure/preset": (["design", "structured", "--system", "academic", "--structure", "sparse"], 2,
                         r"sparse"),
    "structure/missing": (["design", "structured", "--system", "academic", "--structure", "{d}/none.json"], 2,
                          r"none.json"),
    "structure/string mask": (["design", "structured", "--system", "academic", "--structure",
                               "{d}/mask_strings.json"], 2, r"mask_strings.json"),
    "structure/shape": (["design", "structured", "--system", "academic", "--structure", "{d}/mask_shape.json"], 2,
                        r"mask_shape.json|2x4|shape"),
    "structure/bad json": (["design", "structured", "--system", "academic", "--structure", "{d}/mask_bad.json"],
                           2, r"mask_bad.json' cannot be read"),
    "structure/two kinds": (["design", "structured", "--system", "academic", "--structure",
                             "{d}/mask_twokinds.json"], 2, r"give exactly one of 'mask', 'labels', 'basis'"),
    "structure/text csv": (["design", "structured", "--system", "academic", "--structure", "{d}/mask_text.csv"],
                           2, r"mask_text.csv"),
    "structure/yaml": (["design", "structured", "--system", "academic", "--structure", "{d}/mask.yaml"], 2,
                       r"unknown structure '.*mask.yaml'.*or a .json/.npy/.csv file"),
    # --- vectors: --x0, --design-x0, --center, --angles (2) --------------------------------
    "vector/x0 count": (["simulate", "--gain", "{gain}", "--x0", "1,2"], 2, r"--x0 must have 8 entries"),
    "vector/x0 text": (["simulate", "--gain", "{gain}", "--x0", "1e-4,a,0,0,0,0,0,0"], 2,
                       r"--x0 must be comma-separated numbers"),
    "vector/x0 inf": (["simulate", "--gain", "{gain}", "--x0", "inf,0,0,0,0,0,0,0"], 2, r"--x0 must be finite"),
    "vector/x0 empty": (["simulate", "--gain", "{gain}", "--x0", ","], 2, r"--x0 is empty"),
    "vector/design x0 count": (["simulate", "--law", "lqrd", "--system", "academic", "--design-x0", "1"], 2,
                               r"--design-x0 must have 4 entries"),
    "vector/design x0 gain": (["simulate", "--gain", "{gain}", "--design-x0", "1,0,0,0,0,0,0,0"], 2,
                              r"--design-x0 applies to --law"),
    "vector/design x0": (["design", "lqrd", "--system", "academic", "--x0", "1,2"], 2, r"--x0 must have 4 entries"),
    "vector/center count": (["region", "--system", "academic", "--json", "--center=1,2,3"], 2,
                            r"--center must have 2 entries \(p and d\)"),
    "vector/center text": (["region", "--system", "academic", "--json", "--center", "p,d"], 2,
                           r"--center must be comma-separated"),
    "vector/angles reversed": (["region", "--system", "academic", "--json", "--angles", "90,0"], 2,
                               r"--angles must be FROM,TO with FROM < TO"),
    "vector/angles one": (["region", "--system", "academic", "--json", "--angles", "90"], 2,
                          r"--angles must have 2 entries"),
    # --- flags that cannot be honoured: refused, not ignored (2) ----------------------------
    "flags/samples without json": (["simulate", "--gain", "{gain}", "--samples"], 2, r"--samples applies with --json"),
    "flags/curves without json": (["analyze", "floquet", "--gain", "{gain}", "--curves"], 2,
                                  r"--curves applies with --json"),
    "flags/count with margins": (["analyze", "margins", "--gain", "{gain}", "--count", "5"], 2,
                                 r"--count applies to analyze floquet only"),
    "flags/iterations with floquet": (["analyze", "floquet", "--gain", "{gain}", "--iterations", "3"], 2,
                                      r"--iterations applies to analyze attraction only"),
    "flags/model with margins": (["analyze", "margins", "--gain", "{gain}", "--model", "lti"], 2,
                                 r"--model applies to analyze attraction only"),
    "flags/count with no-sweep": (["analyze", "floquet", "--gain", "{gain}", "--no-sweep", "--count", "5"], 2,
                                  r"--count configure the frequency sweep, which --no-sweep skips"),
    "flags/out with no-sweep": (["analyze", "floquet", "--gain", "{gain}", "--no-sweep", "--out", "{d}/f.png"], 2,
                                r"--out plots the frequency sweep"),
    "flags/w range": (["analyze", "floquet", "--gain", "{gain}", "--w-min", "500", "--w-max", "100"], 2,
                      r"--w-min/--w-max must satisfy"),
    "flags/omega on prototype": (["analyze", "floquet", "--gain", "{gain}", "--omega", "100"], 2,
                                 r"--omega applies to matrix systems"),
    "flags/floquet no omega": (["analyze", "floquet", "--law", "lqr", "--system", "academic"], 2, r"give omega"),
    "flags/attraction matrix": (["analyze", "attraction", "--law", "lqr", "--system", "academic"], 2,
                                r"needs a motor-bearing system"),
    "flags/contact matrix": (["simulate", "--law", "lqr", "--system", "academic", "--contact", "axis"], 2,
                             r"--contact applies to motor-bearing"),
    "flags/ltp matrix": (["simulate", "--law", "lqr", "--system", "academic", "--model", "ltp"], 2,
                         r"--model ltp needs a motor-bearing"),
    "flags/region n != 2m": (["region", "--system", "amb-axis", "--json"], 2, r"needs n = 2 m"),
    "flags/lqrd needs x0": (["design", "lqrd", "--system", "academic", "--method", "fixed-point"], 2,
                            r"lqrd needs an initial state x0"),
    "flags/unknown method": (["design", "pd2p", "--system", "academic", "--method", "magic"], 2,
                             r"unknown method 'magic'"),
    "flags/lqr init": (["design", "lqr", "--system", "academic", "--init", "lqr"], 2, r"lqr is solved in closed form"),
    # --- resource budgets (2): refused before allocating, the flag named -------------------
    "budget/simulate t-end prototype": (["simulate", "--gain", "{gain}", "--t-end", "1e9"], 2,
                                        r"--t-end 1e\+09 s would need .* output samples.*at most --t-end"),
    "budget/simulate t-end academic": (["simulate", "--law", "lqr", "--system", "academic", "--t-end", "1e9"], 2,
                                       r"--t-end 1e\+09 s would need at least .* integration steps"),
    "budget/simulate t-end 1e300": (["simulate", "--gain", "{gain}", "--t-end", "1e300"], 2, r"--t-end 1e\+300 s"),
    "budget/region step 1e-6": (["region", "--system", "academic", "--json", "--step-deg", "1e-6"], 2,
                                r"--step-deg 1e-06 over -45..180 deg would trace 225000001 rays"),
    "budget/region step 1e-3": (["region", "--system", "academic", "--json", "--step-deg", "1e-3"], 2,
                                r"would trace 225001 rays.*use --step-deg >="),
    "budget/region wide angles": (["region", "--system", "academic", "--json", "--angles=-1e9,1e9"], 2,
                                  r"--step-deg 0.125 over .* would trace"),
    "budget/attraction t-end": (["analyze", "attraction", "--gain", "{gain}", "--t-end", "100"], 2,
                                r"region of attraction would need .* trajectory steps.*lower --t-end or --iterations"),
    "budget/attraction iterations": (["analyze", "attraction", "--gain", "{gain}", "--iterations", "100000"], 2,
                                     r"--iterations 100000"),
    "budget/attraction t-end short": (["analyze", "attraction", "--gain", "{gain}", "--t-end", "1e-9"], 2,
                                      r"--t-end 1e-09 s is shorter than one RK4 step"),
    "budget/floquet count": (["analyze", "floquet", "--gain", "{gain}", "--count", "1000000"], 2,
                             r"--count 1000000 frequencies exceed the budget"),
    "budget/floquet omega": (["analyze", "floquet", "--law", "lqr", "--system", "academic", "--omega", "1e-9"], 2,
                             r"--omega 1e-09 rad/s: the ripple period pi/w = 3.14e\+09 s needs about"),
    "budget/floquet w-min": (["analyze", "floquet", "--gain", "{gain}", "--w-min", "1e-3"], 2,
                             r"--w-min 0.001 rad/s: the ripple period .*use --w-min >="),
    "budget/x0 1e300": (["simulate", "--law", "lqr", "--system", "academic", "--x0", "1e300,0,0,0"], 2,
                        r"--x0 entries must be at most 1e\+100 in magnitude"),
    "budget/design x0 1e300": (["design", "pd2p", "--system", "academic", "--x0", "1e300,0,0,0"], 2,
                               r"--x0 entries must be at most"),
    "budget/center 1e300": (["region", "--system", "academic", "--json", "--center=1e300,1e300"], 2,
                            r"--center entries must be at most"),
    "budget/region tol huge": (["region", "--system", "academic", "--json", "--tol", "1e300"], 2,
                               r"--tol must be in \[1e-10, 100\)"),
    "budget/region tol tiny": (["region", "--system", "academic", "--json", "--tol", "1e-300"], 2,
                               r"--tol must be in \[1e-10, 100\)"),
    "flags/design tol above 1": (["design", "pd2p", "--system", "academic", "--tol", "1e9"], 2,
                                 r"--tol must be below 1, got 1e\+09"),
    "flags/pd2p odd n": (["design", "pd2p", "--system", "amb-axis"], 2, r"needs an even number of states"),
    # --- output locations (4; a suffix that would be replaced: 2) ---------------------------
    "out/under regular file": (["region", "--system", "academic", "--out", "{d}/regular/fig.png"], 4,
                               r"--out .*regular/fig.png: cannot create folder .*regular is a file"),
    "out/deep under regular file": (["simulate", "--gain", "{gain}", "--out", "{d}/regular/a/b/fig.png"], 4,
                                    r"regular is a file, not a folder"),
    "out/directory": (["region", "--system", "academic", "--out", "{d}"], 4, r"--out .*: is a directory"),
    "out/directory analyze": (["analyze", "margins", "--gain", "{gain}", "--out", "{d}"], 4, r"is a directory"),
    "out/unknown suffix": (["region", "--system", "academic", "--out", "{d}/fig.xyz"], 2,
                           r"unknown suffix '.xyz'; accepted: .png, .svg, or none"),
    "out/pdf suffix": (["simulate", "--gain", "{gain}", "--out", "{d}/resp.pdf"], 2, r"unknown suffix '.pdf'"),
    "out/empty": (["simulate", "--gain", "{gain}", "--out", ""], 2, r"--out '': give a file name"),
    "out/dot": (["analyze", "margins", "--gain", "{gain}", "--out", "."], 2, r"give a file name|is a directory"),
    "out/svg is a folder": (["region", "--system", "academic", "--out", "{d}/fig.png"], 4,
                            r"would write .*fig.svg, which is a directory"),
    # --- numerical failure: well-formed input a computation finds unusable (3) --------------
    "numeric/center not stabilizing": (["region", "--system", "academic", "--json", "--center=0,0"], 3,
                                       r"center \(p, d\) = \(0, 0\) does not stabilize"),
    "numeric/init not stabilizing": (["design", "lqrd", "--system", "academic", "--x0", "1,1,0,0", "--init",
                                      "{d}/zero_acad.npy", "--method", "fixed-point"], 3, r"init does not stabilize"),
    "numeric/unstabilizable lqr": (["design", "lqr", "--system", "{d}/unstab.toml"], 3, r"not stabilizable"),
    "numeric/unstabilizable simulate": (["simulate", "--law", "lqr", "--system", "{d}/unstab.toml"], 3,
                                        r"not stabilizable"),
    "numeric/unstabilizable region": (["region", "--system", "{d}/unstab.toml", "--json"], 3,
                                      r"not stabilizable"),
    # --- the commands and flags of issues 9-11 (2) ----------------------------------------
    "beyond/derive topology no out": (["derive", "--topology", "eight_pole_rotor"], 2, r"--topology needs --out DIR"),
    "beyond/derive topology missing": (["derive", "--topology", "{d}/missing.toml", "--out", "{d}/pkg"], 2,
                                       r"machine file .*missing\.toml' does not exist"),
    "beyond/model not a package": (["model", "--system", "{d}/gain_folder.json"], 2, r"not a model package"),
    "beyond/claims missing": (["audit", "--claims", "{d}/missing.toml", "--system", "eight_pole"], 2,
                              r"claims file .*missing\.toml' does not exist"),
    "beyond/controller no spec": (["design", "controller"], 2, r"law controller needs --spec"),
    "beyond/controller unknown spec": (["design", "controller", "--spec", "nosuch"], 2,
                                       r"no shipped controller spec 'nosuch'"),
    "beyond/controller zone mimo below one": (["design", "controller", "--spec", "{d}/zone_mimo_bad.toml"], 2,
                                              r"zone_mimo_bad\.toml: constraints\.zone\.mimo must be true, false or "
                                              r"a bound > 1"),
    "beyond/scenarios with lqr": (["design", "lqr", "--scenarios", "prototype-envelope"], 2,
                                  r"--scenarios works with laws pd2p and structured"),
    "beyond/alpha without cvar": (["design", "pd2p", "--scenarios", "prototype-envelope", "--alpha", "0.5"], 2,
                                  r"--alpha applies only with --risk cvar"),
    "beyond/risk without scenarios": (["design", "pd2p", "--risk", "worst"], 2,
                                      r"--risk applies only with --scenarios"),
    "beyond/bound i-max negative": (["bound", "--i-max", "-1"], 2, r"--i-max: must be a positive number"),
    "beyond/bound bad model": (["bound", "--model", "quantum"], 2, r"--model: invalid choice"),
    "beyond/bound x0 length": (["bound", "--x0", "1,2"], 2, r"--x0 must have 8 entries"),
    "beyond/sweep unknown spec": (["sweep", "--spec", "nosuch"], 2, r"unknown sweep spec 'nosuch'"),
    "beyond/sweep count zero": (["sweep", "--spec", "prototype-envelope", "--count", "0"], 2,
                                r"--count: must be a positive integer"),
    # (a sweep's --out folder is made before the cluster starts and kept for a rerun: give one)
    "beyond/sweep bad scheduler": (["sweep", "--spec", "prototype-envelope", "--scheduler", "nonsense", "--out",
                                    "{d}/sweep-bad-scheduler"], 2, r"--scheduler nonsense: cannot connect"),
    "beyond/simulate controller missing": (["simulate", "--controller", "{d}/missing.json"], 2,
                                           r"controller file .*missing\.json: not found"),
    "beyond/analyze controller not json": (["analyze", "--controller", "{d}/gain_bad.json"], 2,
                                           r"controller file .*gain_bad\.json: not valid JSON"),
    # voltage-driven coils, unbalance in simulations, the notch
    "beyond/model v-bus negative": (["model", "--v-bus", "-5"], 2, r"argument --v-bus: must be a positive number"),
    "beyond/bound bus negative": (["bound", "--bus-voltage", "-1"], 2,
                                  r"argument --bus-voltage: must be a positive number"),
    "beyond/bound bus below bias drop": (["bound", "--bus-voltage", "50"], 2,
                                         r"--bus-voltage = 50 V leaves no headroom over the bias drop"),
    "beyond/bound bus with designs": (["bound", "--bus-voltage", "400", "--designs"], 2,
                                      r"--bus-voltage cannot be combined with --designs"),
    "beyond/simulate unbalance negative": (["simulate", "--law", "pd2p", "--unbalance-grade", "-1"], 2,
                                           r"argument --unbalance-grade: must be a positive number"),
    "beyond/simulate unbalance speed negative": (["simulate", "--law", "pd2p", "--unbalance-grade", "2.5",
                                                  "--speed", "-3"], 2, r"argument --speed: must be a positive"),
    "beyond/analyze notch on state feedback": (["analyze", "unbalance", "--law", "lqr", "--grade", "2.5", "--notch",
                                                "force"], 2, r"--notch is added to an output-feedback controller"),
    "beyond/analyze notch gain alone": (["analyze", "unbalance", "--law", "lqr", "--grade", "2.5", "--notch-gain",
                                         "5"], 2, r"--notch-gain applies with --notch"),
}


def _expand(argv, files):
    gain = str(files / "gain.npy")
    return [a.replace("{d}", str(files)).replace("{gain}", gain) for a in argv]


def _check_clean(err: str, pattern: str) -> str:
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("warning:")]
    assert len(lines) == 1, err
    assert re.match(r"mancal( \w+)?: error: ", lines[0]), lines[0]
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


@pytest.mark.parametrize("case", sorted(CASES), ids=sorted(CASES))
def test_bad_call(case, files, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written into the working directory
    argv, status, pattern = CASES[case]
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        rc = main(_expand(argv, files))
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert rc == status, (rc, err)
    _check_clean(err, pattern)
    assert out == "", out
    assert list(tmp_path.iterdir()) == []
    assert elapsed < 20, f"{case} took {elapsed:.1f} s"


def test_at_least_100_cases():
    assert len(CASES) >= 100
    classes = {k.split("/")[0] for k in CASES}
    assert classes >= {"usage", "system", "param", "gain", "init", "structure", "vector", "flags", "budget", "out",
                       "numeric"}


# ----------------------------------------------------------------------------- beyond one line


def test_out_checked_before_the_work(files, capsys, monkeypatch):
    # A refused --out must not cost the computation: the design must never be reached.
    import mancal.laws.dispatch as dispatch

    def boom(*a, **k):
        raise AssertionError("the design ran before the output path was checked")

    monkeypatch.setattr(dispatch, "design", boom)
    assert main(["simulate", "--law", "pd2p", "--out", str(files / "regular" / "r.png")]) == 4
    assert main(["analyze", "margins", "--law", "pd2p", "--out", str(files / "x.xyz")]) == 2
    assert main(["simulate", "--law", "pd2p", "--t-end", "1e9"]) == 2
    capsys.readouterr()


def test_region_json_without_out_writes_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["region", "--system", "academic", "--json", "--step-deg", "15", "--center=-4,-4.5"]) == 0
    assert json.loads(capsys.readouterr().out)["files"] == []
    assert list(tmp_path.iterdir()) == []
    # without --json the drawing command writes its figure, as documented
    assert main(["region", "--system", "academic", "--step-deg", "15", "--center=-4,-4.5"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["region.png", "region.svg"]


def test_design_failure_text_formats_no_none(files, capsys):
    # A non-stabilizing fixed point has no finite cost: the text says so instead of failing on None.
    F1 = files / "F1.json"
    F1.write_text(json.dumps([[0.9501, 0.6068, 0.8913, 0.4565], [0.2311, 0.4860, 0.7621, 0.0185]]))
    rc = main(["design", "pd2p", "--system", "academic", "--method", "fixed-point", "--init", str(F1),
               "--tol", "1e-11"])
    out, err = capsys.readouterr()
    assert rc == 1 and "Traceback" not in err
    assert "p = -3.877" in out and "tr(P)/n = inf (the gain does not stabilize)" in out and "None" not in out
    err_lines = [line for line in err.splitlines() if line.strip()]
    assert len(err_lines) == 1 and "NON-stabilizing" in err_lines[0]
    # from a non-stabilizing init the fixed point loses stability at once: costs are inf, not None
    rc = main(["design", "lqrd", "--system", "academic", "--x0", "1e-4,0,0,0", "--method", "fixed-point"])
    out, err = capsys.readouterr()
    assert rc == 1 and "Traceback" not in err and "None" not in out and "inf" in out


def test_simulate_non_stabilizing_gain_warns(files, capsys):
    rc = main(["simulate", "--gain", str(files / "unstable_proto.npy"), "--model", "lti", "--t-end", "0.002"])
    out, err = capsys.readouterr()
    assert rc == 0 and "Traceback" not in err
    assert re.search(r"^warning: the gain read from .* does not stabilize the averaged model: spectral abscissa "
                     r"of A \+ B F is \+", err, re.M), err
    assert "UNSTABLE" in out
    rc = main(["simulate", "--gain", str(files / "unstable_proto.npy"), "--model", "lti", "--t-end", "0.002",
               "--json"])
    out, err = capsys.readouterr()
    assert rc == 0 and json.loads(out)["stabilizing"] is False and "does not stabilize" in err


def test_implausible_value_warns_and_names_the_key(files, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("default", ParameterWarning)
        rc = main(["model", "--system", str(files / "mass_big.toml"), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0 and json.loads(out)["A"]
    lines = err.strip().splitlines()
    assert any(re.search(r"^warning: .*mass_big.toml: rotor.m = 4.91e\+06 kg is outside the plausible range", x)
               for x in lines), err


def test_library_entries_refuse_oversized_work(prototype, proto_lqr, academic):
    import mancal

    with pytest.raises(mancal.ResourceError, match="t_end 1e\\+09 s would need"):
        mancal.simulate(prototype, proto_lqr, np.eye(8)[0] * 1e-4, 1e9)
    with pytest.raises(mancal.ResourceError, match="step_deg 1e-06"):
        mancal.stabilizing_region(academic, (-4.0, -4.5), step_deg=1e-6)
    with pytest.raises(mancal.ResourceError, match="trajectory steps"):
        mancal.region_of_attraction(prototype, proto_lqr, t_end=100.0)
    with pytest.raises(mancal.ResourceError, match="count 10000000"):
        mancal.floquet_sweep(prototype, proto_lqr, count=10_000_000)


def test_lqrd_same_gain_in_design_and_simulate(capsys):
    # `simulate --law lqrd` designs exactly what `design lqrd` designs, with and without an x0.
    for extra_design, extra_sim in (([], []), (["--x0", "1e-4,1e-4,0,0"], ["--design-x0", "1e-4,1e-4,0,0"])):
        assert main(["design", "lqrd", "--system", "academic", "--json", *extra_design]) == 0
        F_design = np.array(json.loads(capsys.readouterr().out)["F"])
        assert main(["simulate", "--law", "lqrd", "--system", "academic", "--json", "--t-end", "1",
                     *extra_sim]) == 0
        F_sim = np.array(json.loads(capsys.readouterr().out)["F"])
        np.testing.assert_array_equal(F_sim, F_design)
    # and the x0 design is the thesis's F_D (SPEC 7.2), not the trace design
    np.testing.assert_allclose(F_sim, [[-3.2271, 0, -4.4479, 0], [0, -4.7713, 0, -4.2231]], atol=5e-4)


# ----------------------------------------------------------------------------- subprocesses


def _mancal(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from mancal.cli.main import main; sys.exit(main())", *args]


@pytest.mark.parametrize("argv", [
    # ~0.5 MB, far above a pipe's buffer: the write really meets a closed pipe
    ["simulate", "--law", "lqr", "--system", "academic", "--json", "--samples"],
    ["audit", "--json"], ["audit"]])
def test_pipe_into_head(argv):
    # `mancal ... | head -c 20`: the reader goes away; the command ends quietly with status 0.
    cmd = " ".join(_mancal(*argv)).replace("import sys; from mancal.cli.main import main; sys.exit(main())",
                                           "'import sys; from mancal.cli.main import main; sys.exit(main())'")
    res = subprocess.run(f"{cmd} | head -c 20", shell=True, capture_output=True, text=True, timeout=60,
                         executable="/bin/bash", env={**os.environ, "PYTHONUNBUFFERED": "0"})
    assert len(res.stdout) == 20
    assert "Traceback" not in res.stderr and "BrokenPipe" not in res.stderr, res.stderr
    # the exit status of the command itself (not of head)
    res = subprocess.run(f"set -o pipefail; {cmd} | head -c 1 >/dev/null", shell=True, capture_output=True,
                         text=True, timeout=60, executable="/bin/bash")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr


def test_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        probe = ro / "probe"
        try:
            probe.write_text("x")
            probe.unlink()
            pytest.skip("running as a user who may write into read-only folders (root): the permission "
                        "check cannot fail here (a folder under a regular file is tested above instead)")
        except PermissionError:
            pass
        res = subprocess.run(_mancal("region", "--system", "academic", "--out", str(ro / "fig.png")),
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 4
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "cannot write in folder" in lines[0] and "Traceback" not in res.stderr
    finally:
        ro.chmod(stat.S_IRWXU)


def test_usage_error_in_a_subprocess_is_one_line():
    res = subprocess.run(_mancal("simulate", "--law", "lqr", "--t-end", "soon"), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.strip().splitlines() == [
        "mancal simulate: error: argument --t-end: must be a positive number, got 'soon' "
        "(see mancal simulate --help)"]


def test_derive_out_naming_a_file_is_refused_before_deriving(files, capsys):
    pytest.importorskip("sympy")
    t0 = time.perf_counter()
    assert main(["derive", "--out", str(files / "regular")]) == 4
    assert time.perf_counter() - t0 < 5  # refused before the ~20 s derivation
    _check_clean(capsys.readouterr().err, r"--out .*regular: is a file, not a folder")


def test_guards_prepare_output(tmp_path):
    import mancal
    from mancal.guards import prepare_output_dir, prepare_output_file

    # created before the work, and nothing else written there
    p = prepare_output_file(tmp_path / "a" / "b" / "fig.svg", (".png", ".svg"), flag="--out",
                            writes=(".png", ".svg"))
    assert p.parent.is_dir() and list(p.parent.iterdir()) == []
    assert prepare_output_dir(tmp_path / "report" / "sub", flag="--out").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(mancal.OutputPathError, match="--out .*file: is a file, not a folder"):
        prepare_output_dir(tmp_path / "file", flag="--out")
    with pytest.raises(mancal.OutputPathError, match="is a file, not a folder"):
        prepare_output_dir(tmp_path / "file" / "sub", flag="--out")
    with pytest.raises(mancal.ArgumentError, match=r"unknown suffix '.md'; accepted: .json$"):
        prepare_output_file(tmp_path / "x.md", (".json",), bare=False)
    with pytest.raises(mancal.OutputPathError, match="is a directory"):
        prepare_output_file(tmp_path / "report", (".md",), flag="--out")
    # an OutputPathError is an OSError and maps to exit status 4
    from mancal.errors import exit_status

    try:
        prepare_output_dir(tmp_path / "file")
    except mancal.OutputPathError as exc:
        assert isinstance(exc, OSError) and exit_status(exc) == 4


def test_one_json_converter():
    import math

    from mancal.cli.commands import _common
    from mancal.jsonable import to_jsonable

    assert _common.to_jsonable is to_jsonable
    doc = to_jsonable({"gm": math.inf, "pm": np.float32(45.0), "ev": np.array([1 - 1j]), "nan": np.nan},
                      infinity="string")
    assert doc == {"gm": "inf", "pm": 45.0, "ev": [[1.0, -1.0]], "nan": None}
    assert json.loads(json.dumps(to_jsonable({"x": -np.inf}), allow_nan=False)) == {"x": None}
    with pytest.raises(TypeError, match="cannot convert object"):
        to_jsonable(object())
