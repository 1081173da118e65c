"""The shipped machines as the user meets them: ``mancal derive --help`` names every one, and the
message of ``mancal.load_system`` on a topology's name points to the machines that carry it,
with a command that works as written (the package folder named like the machine)."""
from __future__ import annotations

import re
import warnings

import pytest

import mancal
from mancal.cli.main import main
from mancal.errors import ParameterError, ParameterWarning
from mancal.model.machine import MACHINE_DIR, load_machine, shipped_machines


def test_derive_help_lists_every_shipped_machine(capsys):
    try:
        code = main(["derive", "--help"])
    except SystemExit as exc:          # argparse's own exit, where main lets it through
        code = exc.code
    assert int(code or 0) == 0
    text = " ".join(capsys.readouterr().out.split())      # argparse wraps the help text
    listed = re.search(r"shipped machine's name \(([^)]*)\)", text).group(1)
    assert listed.split(", ") == shipped_machines()
    assert {"three_pole_mass", "eight_pole_mass", "eight_pole_horizontal"} <= set(shipped_machines())


@pytest.mark.parametrize("topology", ["three_pole", "eight_pole"])
def test_a_topology_name_points_to_the_machines_that_carry_it(topology):
    with pytest.raises(ParameterError) as exc:
        mancal.load_system(topology)
    message = str(exc.value)
    carriers = [m for m in shipped_machines() if any(
        ph.topology.name == topology for b in load_machine(MACHINE_DIR / f"{m}.toml").bearings for ph in b.phases)]
    assert carriers and all(name in message for name in carriers)
    assert "three_pole_mass" in message if topology == "three_pole" else "three_pole_mass" not in message


def test_the_suggested_command_works_with_the_folder_named_like_the_machine(tmp_path, monkeypatch, capsys):
    """``--out three_pole_mass`` beside ``--topology three_pole_mass``: the folder that --out makes
    must not be taken for the machine file (the derivation reads the shipped file)."""
    pytest.importorskip("sympy")
    with pytest.raises(ParameterError) as exc:
        mancal.load_system("three_pole")
    name, out = re.search(r"`mancal derive --topology (\S+) --out (\S+)`", str(exc.value)).groups()
    assert (name, out) == ("three_pole_mass", "three_pole_mass")
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)      # the 3-pole centre is no equilibrium
        assert main(["derive", "--topology", name, "--out", out]) == 0
        capsys.readouterr()
        system = mancal.load_system(out)
    assert system.is_package and system.name == "three_pole_mass" and system.A.shape == (4, 4)
    # with that folder in the working directory the topology's name still gets its message
    with pytest.raises(ParameterError, match="shipped bearing topology.*three_pole_mass"):
        mancal.load_system("three_pole")
