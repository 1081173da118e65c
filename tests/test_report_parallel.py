"""The report's extra sections in worker processes: the same report, in order, failures named."""
from __future__ import annotations

import json
import os
import sys

from mancal.errors import NumericalError
from mancal.report.thesis import build_report


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def first(out_dir, progress):
    progress(f"first: in process {os.getpid()}")
    (out_dir / "first.txt").write_text("x")
    return "## First\n\nfrom a worker\n", {"value": 1.5, "pid": os.getpid()}


def second(out_dir, progress):
    raise NumericalError("second: simulated failure")


def test_sections_in_workers(tmp_path, capfd):
    res = build_report(tmp_path / "rep", progress=_progress, extra_sections=(first, second), jobs=2)
    err = capfd.readouterr().err
    md = res.markdown.read_text()
    merit = json.loads(res.merit.read_text())
    assert merit["first"]["value"] == 1.5 and merit["first"]["pid"] != os.getpid()    # ran elsewhere
    assert (tmp_path / "rep" / "first.txt").exists()
    assert res.failed_sections == ("second",)
    assert "**This section failed**: `NumericalError: second: simulated failure`" in md
    assert md.index("## 7. First") < md.index("## 8. second")                        # in the given order
    assert "(in a worker process)" in err and "first: in process" in err
