"""A sweep's output folder cannot be silently wrong: corrupted, swapped, edited, truncated or
column-less chunks are caught on resume; the gain record, the lock, count extension; the yield."""
from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import mancal
from mancal.cli.main import main
from mancal.sweep import load_spec, parse_spec, prepare_sweep, run_sweep
from mancal.sweep.execute import MIN_CLUSTER_WORKERS, choose_execution
from mancal.sweep.store import SweepFolder
from mancal.sweep.summary import axis_unit, format_summary

SMALL = {
    "kind": "sweep", "name": "small", "system": "prototype", "gain": {"design": "pd2p"},
    "parameters": {"w": {"uniform": [0.25, 2.0], "scale": "nominal"}, "h": {"relative": 0.10},
                   "I_0": {"relative": 0.05}},
    "scenarios": {"count": 1200, "seed": 20261215, "chunk_size": 300},
}


@pytest.fixture(scope="module")
def prep():
    return prepare_sweep(parse_spec(SMALL, source="small.toml"))


@pytest.fixture(scope="module")
def reference(prep):
    return run_sweep(prep, scheduler="synchronous").table


def _variant(prep, **changes):
    return dataclasses.replace(prep, spec=prep.spec.with_options(**changes))


@pytest.fixture
def written(prep, tmp_path):
    out = tmp_path / "o"
    run_sweep(prep, out, scheduler="synchronous", plots=False)
    return out


def _chunk(out, k):
    return out / "chunks" / f"chunk-{k:06d}.parquet"


def _resume(prep, out):
    res = run_sweep(prep, out, scheduler="synchronous", plots=False)
    return res, {r["file"]: r["reason"] for r in res.summary["chunks"]["rejected"]}


# ----------------------------------------------------------------------------- damaged chunks

def test_corrupted_bytes_mid_chunk_are_recomputed(prep, reference, written):
    path = _chunk(written, 1)
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(64)  # the footer (row count, schema) stays intact
    path.write_bytes(bytes(data))
    assert pq.read_metadata(path).num_rows == 300  # what a row-count check would have trusted
    res, rejected = _resume(prep, written)
    assert rejected == {"chunk-000001.parquet": rejected["chunk-000001.parquet"]}
    assert "sha256" in rejected["chunk-000001.parquet"]
    assert res.summary["chunks"]["computed"] == 1 and res.summary["chunks"]["resumed"] == 3
    pd.testing.assert_frame_equal(res.table, reference)


def test_a_chunk_copied_over_another_is_recomputed(prep, reference, written):
    _chunk(written, 2).write_bytes(_chunk(written, 0).read_bytes())
    res, rejected = _resume(prep, written)
    assert list(rejected) == ["chunk-000002.parquet"]
    # Every scenario once, in order: no row duplicated, none lost.
    assert np.array_equal(res.table["scenario"], np.arange(1200))
    pd.testing.assert_frame_equal(res.table, reference)


def test_an_edited_chunk_is_recomputed_and_the_summary_stays_true(prep, reference, written):
    df = pd.read_parquet(_chunk(written, 3))
    df.loc[5, "current_limit"] = 3.12
    df.to_parquet(_chunk(written, 3), index=False)  # a valid parquet file with the right row count
    res, rejected = _resume(prep, written)
    assert list(rejected) == ["chunk-000003.parquet"]
    assert res.summary["quantiles"]["current_limit"]["1"] == pytest.approx(reference["current_limit"].max(),
                                                                           rel=1e-15)
    pd.testing.assert_frame_equal(res.table, reference)


def test_missing_column_and_truncated_and_deleted_chunks(prep, reference, written):
    pd.read_parquet(_chunk(written, 0)).drop(columns=["cost"]).to_parquet(_chunk(written, 0), index=False)
    data = _chunk(written, 1).read_bytes()
    _chunk(written, 1).write_bytes(data[: len(data) // 3])
    _chunk(written, 2).unlink()
    res, rejected = _resume(prep, written)
    assert set(rejected) == {"chunk-000000.parquet", "chunk-000001.parquet", "chunk-000002.parquet"}
    assert rejected["chunk-000002.parquet"] == "missing"
    assert res.summary["chunks"]["computed"] == 3
    assert not res.table.isna().any().any()
    pd.testing.assert_frame_equal(res.table, reference)


def test_cli_says_which_chunks_were_recomputed(tmp_path, capsys):
    out = tmp_path / "o"
    cmd = ["sweep", "--spec", "prototype-envelope", "--count", "400", "--chunk-size", "200", "--out", str(out),
           "--scheduler", "synchronous", "--no-plots"]
    assert main(cmd) == 0
    capsys.readouterr()
    path = _chunk(out, 1)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    assert main(cmd) == 0
    cap = capsys.readouterr()
    assert "recomputing 1 chunk file(s) that failed their check: chunk-000001.parquet" in cap.err
    assert cap.out.splitlines()[-1].startswith(
        "done: 400 scenarios in 2 chunks (1 computed, 1 resumed, 1 recomputed after failing their check: "
        "chunk-000001.parquet)")


def test_chunk_changed_during_the_run_is_refused(prep, written):
    folder = SweepFolder(written, prep.spec)
    with folder:
        folder.verified_chunks([(k * 300, (k + 1) * 300) for k in range(4)],
                               list(pd.read_parquet(_chunk(written, 0)).columns))
        _chunk(written, 1).write_bytes(_chunk(written, 0).read_bytes())
        with pytest.raises(mancal.NumericalError, match="chunk-000001.parquet changed"):
            folder.read_table(4, 1200)


# ----------------------------------------------------------------------------- spec.json, lock, count

def test_spec_json_without_its_gain_is_refused(prep, written):
    meta = json.loads((written / "spec.json").read_text())
    del meta["F"]
    (written / "spec.json").write_text(json.dumps(meta))
    with pytest.raises(mancal.ArgumentError, match="does not record the gain F"):
        run_sweep(prep, written, scheduler="synchronous", plots=False)


def test_a_folder_being_written_is_refused(prep, written):
    with SweepFolder(written, prep.spec, "--out"):
        with pytest.raises(mancal.OutputPathError, match="another sweep is writing"):
            run_sweep(prep, written, scheduler="synchronous", plots=False)
    # Released when the first one ends.
    assert run_sweep(prep, written, scheduler="synchronous", plots=False).summary["chunks"]["resumed"] == 4


def test_a_larger_count_extends_the_sweep(prep, reference, tmp_path):
    out = tmp_path / "o"
    run_sweep(_variant(prep, count=450), out, scheduler="synchronous", plots=False)
    res = run_sweep(prep, out, scheduler="synchronous", plots=False)
    c = res.summary["chunks"]
    # Chunk 0 (0..299) is kept; chunk 1 held 300..449 and is recomputed as 300..599.
    assert c["extended_from"] == 450 and c["resumed"] == 1 and c["computed"] == 3
    pd.testing.assert_frame_equal(res.table, reference)
    with pytest.raises(mancal.ArgumentError, match="holds 1200 scenarios of this spec"):
        run_sweep(_variant(prep, count=600), out, scheduler="synchronous", plots=False)
    with pytest.raises(mancal.ArgumentError, match="another spec"):
        run_sweep(_variant(prep, count=2000, seed=3), out, scheduler="synchronous", plots=False)


def test_a_larger_count_on_a_grid_is_refused(tmp_path):
    spec = parse_spec({**SMALL, "parameters": {"w": {"linspace": [0.5, 1.0, 2], "scale": "nominal"},
                                               "h": {"relative": 0.1}},
                       "scenarios": {"count": 20, "seed": 1, "chunk_size": 15}}, source="g.toml")
    out = tmp_path / "g"
    run_sweep(spec, out, scheduler="synchronous", plots=False)
    with pytest.raises(mancal.ArgumentError, match="changes every scenario"):
        run_sweep(spec.with_options(count=30), out, scheduler="synchronous", plots=False)


def test_cli_count_extends_and_the_final_line_says_so(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["sweep", "--spec", "prototype-envelope", "--out", str(out), "--scheduler", "synchronous", "--no-plots",
            "--quiet"]
    assert main(base + ["--count", "300", "--chunk-size", "200"]) == 0
    capsys.readouterr()
    assert main(base + ["--count", "500", "--chunk-size", "200"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("done: 500 scenarios in 3 chunks (2 computed, 1 resumed")
    assert "extending the 300 scenarios found there" in last
    assert len(pd.read_parquet(out / "scenarios.parquet")) == 500


# ----------------------------------------------------------------------------- the headline

def test_yield_counts_the_floquet_figure(tmp_path):
    spec = load_spec("prototype-envelope-floquet").with_options(count=1500)
    res = run_sweep(spec, scheduler="synchronous")
    t, s = res.table, res.summary
    meets = t["stable"] & t["floquet_stable"]
    assert s["yield"] == meets.mean() and s["n_yield"] == meets.sum()
    # The first 1500 scenarios hold ripple-unstable ones (the envelope's low-speed, narrow-gap
    # corner); the averaged model is stable in all: the yield is below the stable fraction.
    assert s["stable_fraction"] == 1.0 and 0 < s["n_yield"] < 1500
    head = format_summary(s).splitlines()[1]
    assert head.startswith(f"yield: {s['yield']:.6g} ({int(meets.sum())} of 1500 valid scenarios")
    assert "ripple loop stable (Floquet)" in head


def test_fractions_state_their_denominator_when_scenarios_are_invalid():
    # A gap drawn from N(4e-4, 3e-4) is negative in ~9 % of the draws: invalid, not unstable.
    spec = parse_spec({**SMALL, "parameters": {"h": {"normal": [4e-4, 3e-4]}},
                       "scenarios": {"count": 400, "seed": 5}}, source="wide.toml")
    s = run_sweep(spec, scheduler="synchronous").summary
    assert 0 < s["n_invalid"] < 400
    text = format_summary(s)
    assert f"of {s['n_valid']} valid scenarios; {s['n_invalid']} invalid ones not counted" in text
    assert s["yield"] == s["n_yield"] / s["n_valid"]


# ----------------------------------------------------------------------------- execution choice, plots

def test_auto_runs_in_process_where_a_cluster_cannot_pay_off(monkeypatch):
    import mancal.sweep.execute as ex

    monkeypatch.setattr(ex, "default_workers", lambda: 2)
    mode, n, why = choose_execution("auto", None, todo_chunks=20, todo_scenarios=10**5, floquet=False)
    assert (mode, n) == ("synchronous", 1) and f"needs {MIN_CLUSTER_WORKERS}" in why
    monkeypatch.setattr(ex, "default_workers", lambda: 16)
    assert choose_execution("auto", None, todo_chunks=1, todo_scenarios=5000, floquet=False)[0] == "synchronous"
    assert choose_execution("auto", None, todo_chunks=2, todo_scenarios=600, floquet=True)[0] == "synchronous"
    assert choose_execution("auto", None, todo_chunks=20, todo_scenarios=10**5, floquet=True)[:2] == ("local", 16)


def test_workers_beyond_the_cores_are_capped_with_a_warning(monkeypatch):
    import mancal.sweep.execute as ex

    monkeypatch.setattr(ex, "default_workers", lambda: 2)
    with pytest.warns(mancal.MancalWarning, match="--workers 64: .* 2 core"):
        mode, n, _ = choose_execution("local", 64, todo_chunks=20, todo_scenarios=10**5, floquet=False,
                                      flag="--workers")
    assert (mode, n) == ("local", 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning within the cores; one worker per chunk at most
        assert choose_execution("local", 2, todo_chunks=1, todo_scenarios=10, floquet=False)[1] == 1


def test_map_axes_in_mm():
    prep = prepare_sweep(load_spec("prototype-envelope").with_options(count=10))
    assert axis_unit(prep, "h", np.array([3.6e-4, 4.4e-4])) == (1e3, "h (mm)")
    assert axis_unit(prep, "h", np.array([3.6e-5, 4.4e-5])) == (1e6, "h (um)")
    assert axis_unit(prep, "w", np.array([200.0, 1500.0])) == (1.0, "w (rad/s)")


def test_plots_label_units_limits_and_empty_cells(prep, reference, tmp_path, monkeypatch):
    import mancal.sweep.summary as summary
    from mancal.sweep.summary import COST_LABELS, write_plots

    made = []
    real = summary.new_figure

    def recording(*a, **k):
        made.append(real(*a, **k))
        return made[-1]

    # summary holds the name it imported from mancal.plot.figures: record the figures there
    monkeypatch.setattr(summary, "new_figure", recording)
    mapped = dataclasses.replace(prep, spec=parse_spec({**SMALL, "plots": {"map": ["w", "h"]}}, source="small.toml"))
    # Two clusters of scenarios, at low w and h and at high w and h, leave the off-diagonal cells empty.
    w, h = reference["w"], reference["h"]
    low = reference[(w < w.quantile(0.25)) & (h < h.quantile(0.25))].iloc[:40]
    high = reference[(w > w.quantile(0.75)) & (h > h.quantile(0.75))].iloc[:40]
    paths = write_plots(pd.concat([low, high], ignore_index=True), mapped, tmp_path / "plots")
    figs = {p.stem: f for p, f in zip(paths, made)}
    assert figs["hist_cost"].axes[0].get_xlabel() == COST_LABELS["x0"]
    legend = figs["hist_current_limit"].axes[0].get_legend()
    assert legend is not None and [t.get_text() for t in legend.get_texts()] == ["1: bound equals I_0"]
    panels = [ax for ax in figs["map_w_h"].axes if ax.get_xlabel()]  # not the colour bars
    assert {ax.get_ylabel() for ax in panels} == {"h (mm)"}
    assert all("grey hatched: no data" in ax.get_title() for ax in panels)
    full = write_plots(reference, mapped, tmp_path / "full")
    assert len(full) == len(paths)
