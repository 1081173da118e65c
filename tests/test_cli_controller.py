"""``mancal design controller --spec FILE``: the controller JSON of CONTROLLER.md and exit statuses."""
from __future__ import annotations

import json

import pytest

from mancal.cli.main import main


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_controller_json_keys_and_file(tmp_path, capsys):
    from mancal.loop.controller import load_controller

    path = tmp_path / "c.json"
    rc, out, err = _run(["design", "controller", "--spec", "proto-pd2p", "--json", "--out", str(path)], capsys)
    assert rc == 0, err
    d = json.loads(out)
    for k in ("kind", "format", "system", "inputs", "outputs", "controller", "discrete", "loop", "parameters", "cost",
              "stabilizing", "criterion", "constraints", "sensitivity", "closed_loop_eigenvalues", "certificate"):
        assert k in d
    assert set(d["controller"]) == {"A", "B", "C", "D"}
    assert {"Ts", "A", "B", "C", "D", "delay_samples"} <= set(d["discrete"])
    assert d["stabilizing"] is True and d["certificate"]["second_order"] is True
    assert len(d["sensitivity"]["channels"]) == 4 and d["sensitivity"]["mimo_peak"] >= 1.0
    assert all({"peak", "zone"} <= set(c) for c in d["sensitivity"]["channels"])
    assert d["sampling"]["ratio"] > 1.0                 # sampling and delay cost something
    assert all(re < 0 for re, _ in d["closed_loop_eigenvalues"])
    ctl = load_controller(path)
    assert ctl.parameters == pytest.approx(d["parameters"])


def test_controller_text_summary(capsys):
    rc, out, err = _run(["design", "controller", "--spec", "proto-pd2p"], capsys)
    assert rc == 0 and "stabilizing" in out and "sensitivity at the sensor point" in out


def test_bad_spec_key_is_named(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nform = "filtered-pd"\ntaux = 1e-4\n')
    rc, out, err = _run(["design", "controller", "--spec", str(bad)], capsys)
    assert rc == 2 and "controller.taux" in err


def test_controller_needs_spec_and_refuses_other_flags(capsys):
    rc, _, err = _run(["design", "controller"], capsys)
    assert rc == 2 and "--spec" in err
    rc, _, err = _run(["design", "controller", "--spec", "proto-pd2p", "--x0", "1,0,0,0,0,0,0,0"], capsys)
    assert rc == 2 and "--x0" in err
    rc, _, err = _run(["design", "lqr", "--spec", "proto-pd2p"], capsys)
    assert rc == 2


def test_infeasible_current_limit_exits_3_naming_it(tmp_path, capsys):
    spec = tmp_path / "tight.toml"
    spec.write_text('[controller]\nform = "pd2p"\ntau = 1e-4\n[loop]\ndigital = false\n'
                    '[design]\ncriterion = "trace"\nx0 = [1e-4, 0, 0, 0, 0, 0, 0, 0]\n'
                    '[constraints.current]\nlimit = 0.05\nhorizon_s = 0.004\nstep_s = 1e-4\n')
    rc, out, err = _run(["design", "controller", "--spec", str(spec)], capsys)
    assert rc == 3 and "current i(a.u_x)" in err
