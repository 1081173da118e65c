"""The runtime (generated/ and solver/) never needs SymPy."""
import subprocess
import sys

import pytest

SCRIPT = """
import sys, io, contextlib, warnings
warnings.simplefilter("ignore")
from mancal.cli.main import main
with contextlib.redirect_stdout(io.StringIO()):
    assert main(["model", "--system", "prototype", "--json"]) == 0
    assert main(["design", "pd2p", "--system", "prototype", "--json"]) == 0
    assert main(["audit", "--json"]) == 0
import mancal.generated.casadi_model, mancal.simulation.simulate, mancal.analysis.floquet  # noqa: E401
import mancal.analysis.margins, mancal.laws.structured, mancal.report.thesis  # noqa: E401
print("sympy" in sys.modules)
"""


def test_runtime_does_not_import_sympy():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr


@pytest.mark.slow
def test_derive_check_command_reports_current(tmp_path):
    from mancal.cli.main import main

    # `mancal derive --check` runs the derivation in a subprocess; generated/ must be current.
    assert main(["derive", "--check"]) == 0
