"""The audit as shipped in generated/ covers every equation the issue names, with evidence."""
import json

import pytest

from mancal.generated.audit import AUDIT, STATUSES
from mancal.cli.main import main

REQUIRED = ["[2.6]", "[2.7]", "[2.13]", "[3.6]", "alpha", "beta", "[3.16]", "[3.17] / SPEC 8.1.2", "[3.20]",
            "[3.30-3.31]", "[3.32-3.33]", "[4.13]", "[4.14-4.15]", "T_B' T_c = I", "[3.5] / SPEC 8.1.4",
            "[3.12]", "[3.13]", "SPEC 8.2 superposition signs", "[5.3 text] / SPEC 8.1.5", "SPEC 8.1.6"]


def test_required_findings_present_with_evidence():
    ids = {f["id"]: f for f in AUDIT}
    for rid in REQUIRED:
        assert rid in ids, rid
        assert ids[rid]["status"] in STATUSES and ids[rid]["evidence"]
        if ids[rid]["status"] == "differs":
            assert ids[rid]["corrected"], rid


def test_known_verdicts():
    ids = {f["id"]: f["status"] for f in AUDIT}
    assert ids["[3.12]"] == "holds to first order"
    assert ids["[3.13]"] == "differs"
    assert ids["[3.17] / SPEC 8.1.2"] == "differs"
    assert ids["[4.14-4.15]"] == "holds"
    assert ids["SPEC 8.1.6"] == "implausible"


def test_generated_audit_is_current():
    pytest.importorskip("sympy")
    from dataclasses import asdict

    from mancal.derive.audit import run_audit

    assert [asdict(f) for f in run_audit()] == list(AUDIT)


def test_cli_audit_json(capsys):
    assert main(["audit", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == len(AUDIT)
    assert main(["audit", "--status", "differs", "--brief"]) == 0
    out = capsys.readouterr().out
    assert "[3.13]" in out and "[2.6]" not in out
