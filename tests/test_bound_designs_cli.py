"""``mancal bound --designs``: a design that failed is marked as such, never shown as a result."""
from __future__ import annotations

import json

from mancal.cli.main import main


def test_failed_design_marked_in_table_and_json(capsys):
    assert main(["bound", "--designs", "--intervals", "40", "--json"]) == 0
    rows = {r["law"]: r for r in json.loads(capsys.readouterr().out)["designs"]}
    # LQRd from x0 alone does not converge (its gains grow without bound): no cost, no ratio
    assert rows["lqrd"]["failed"] and rows["lqrd"]["ratio"] is None and rows["lqrd"]["cost"] is None
    assert not rows["lqr"]["failed"] and rows["lqr"]["ratio"] >= 1.0 - 1e-9
    assert main(["bound", "--designs", "--intervals", "40"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("lqrd"))
    assert line.split("(")[0].split() == ["lqrd", "FAILED"] and "did not converge" in line   # no figures
