"""mancal.sweep and ``mancal sweep``: specs, seeding, figures against direct computations, Dask, resume."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import mancal
from mancal.cli.main import main
from mancal.sweep import evaluate_range, load_spec, parse_spec, prepare_sweep, run_sweep
from mancal.sweep.scenarios import SEED_BLOCK
from mancal.sweep.spec import GainSpec

ENVELOPE = {
    "kind": "sweep", "name": "small", "system": "prototype", "gain": {"design": "pd2p"},
    "parameters": {"w": {"uniform": [0.25, 2.0], "scale": "nominal"}, "h": {"relative": 0.10},
    "I_0": {"relative": 0.05}},
    "scenarios": {"count": 1000, "seed": 20261215, "chunk_size": 300},
    "plots": {"map": ["w", "h"]},
}


def _with(change: dict) -> dict:
    """ENVELOPE with some tables replaced (the map is dropped when the parameters change)."""
    d = {**ENVELOPE, **change}
    if "parameters" in change and "plots" not in change:
        d.pop("plots")
    return d


def _toml(d: dict) -> str:
    """A tiny TOML writer for the spec dicts of these tests (tables of scalars, lists, inline tables)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(v)

    top = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    tables = [f"\n[{k}]\n" + "\n".join(f"{kk} = {val(vv)}" for kk, vv in v.items())
              for k, v in d.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables) + "\n"


def _write_spec(tmp_path: Path, d: dict, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(_toml(d))
    return path


@pytest.fixture(scope="module")
def small_spec():
    return parse_spec(ENVELOPE, source="small.toml")


@pytest.fixture(scope="module")
def small_prep(small_spec):
    return prepare_sweep(small_spec)


def _variant(prep, **changes):
    """The prepared sweep with scenario options changed (the gain and the system stay)."""
    return dataclasses.replace(prep, spec=prep.spec.with_options(**changes))


@pytest.fixture(scope="module")
def reference(small_prep):
    """The synchronous in-memory run: the table every other execution must reproduce."""
    return run_sweep(small_prep, scheduler="synchronous").table


# ----------------------------------------------------------------------------- spec errors

@pytest.mark.parametrize("change, key", [
    ({"kind": "grid"}, "kind"),
    ({"extra": 1}, "extra"),
    ({"gain": {}}, "[gain] needs exactly one"),
    ({"gain": {"design": "pid"}}, "gain.design"),
    ({"gain": {"file": "no-such-gain.json"}}, "gain.file"),
    ({"parameters": {}}, "[parameters] is empty"),
    ({"parameters": {"w": {"uniform": [2.0, 1.0]}}}, "parameters.w.uniform"),
    ({"parameters": {"w": {"normal": [1.0, -1.0]}}}, "parameters.w.normal"),
    ({"parameters": {"w": {"relative": 1.5}}}, "parameters.w.relative"),
    ({"parameters": {"w": {"uniform": [1, 2], "relative": 0.1}}}, "parameters.w needs exactly one"),
    ({"parameters": {"w": {"linspace": [1, 2, 0.5]}}}, "parameters.w.linspace[2]"),
    ({"parameters": {"w": {"relative": 0.1, "scale": "log"}}}, "parameters.w.scale"),
    ({"parameters": {"w": {"relative": 0.1, "spread": 2}}}, "parameters.w.spread"),
    ({"scenarios": {"seed": 1}}, "scenarios.count"),
    ({"scenarios": {"count": 10}}, "scenarios.seed"),
    ({"scenarios": {"count": 0, "seed": 1}}, "scenarios.count"),
    ({"scenarios": {"count": 10, "seed": 1, "chunk_size": 2.5}}, "scenarios.chunk_size"),
    ({"figures": {"compute": ["abscissa", "hinf"]}}, "figures.compute"),
    ({"figures": {"cost": "lambda_max"}}, "figures.cost"),
    ({"figures": {"x0": [0, 0]}}, "figures.x0"),
    ({"plots": {"map": ["w", "m"]}}, "plots.map"),
    ({"parameters": {"w": {"values": [1.0, 2.0]}}, "scenarios": {"count": 3}}, "scenarios.count"),
])
def test_bad_spec_names_the_key(tmp_path, change, key):
    d = _with(change)
    with pytest.raises(mancal.ParameterError) as err:
        load_spec(_write_spec(tmp_path, d))
    assert key in str(err.value) and "spec.toml" in str(err.value)


@pytest.mark.parametrize("change, key", [
    ({"parameters": {"speed": {"relative": 0.1}}}, "parameters.speed"),
    ({"parameters": {"pole_pairs": {"values": [1, 2]}}, "scenarios": {}}, "parameters.pole_pairs"),
    ({"figures": {"x0": [1e-4, 0, 0]}}, "figures.x0"),
    ({"system": "academic"}, "no physical parameters"),
    ({"system": "no-such-system"}, "system"),
])
def test_spec_refused_against_the_system(change, key):
    spec = parse_spec(_with(change), source="s.toml")
    with pytest.raises(mancal.MancalError) as err:
        prepare_sweep(spec)
    assert key in str(err.value)


def test_gain_file_shape_is_checked(tmp_path):
    (tmp_path / "g.json").write_text(json.dumps([[1.0, 2.0]]))
    spec = load_spec(_write_spec(tmp_path, {**ENVELOPE, "gain": {"file": "g.json"}}))
    with pytest.raises(mancal.ParameterError, match="gain.file"):
        prepare_sweep(spec)


def test_cli_bad_spec_exit_2(tmp_path, capsys):
    path = _write_spec(tmp_path, _with({"parameters": {"w": {"uniform": [3.0, 1.0]}}}))
    assert main(["sweep", "--spec", str(path), "--out", str(tmp_path / "o"), "--scheduler", "synchronous"]) == 2
    err = capsys.readouterr().err
    assert "parameters.w.uniform" in err and len(err.strip().splitlines()) == 1


# ----------------------------------------------------------------------------- seeding and chunking

def test_seed_blocks_are_spawned_children():
    root = np.random.SeedSequence(ENVELOPE["scenarios"]["seed"])
    child = root.spawn(3)[2]
    direct = np.random.SeedSequence(ENVELOPE["scenarios"]["seed"], spawn_key=(2,))
    assert np.array_equal(np.random.default_rng(child).random(4), np.random.default_rng(direct).random(4))


def test_results_do_not_depend_on_chunking(small_prep, reference):
    for chunk in (1000, 333, SEED_BLOCK - 1):
        table = run_sweep(_variant(small_prep, chunk_size=chunk), scheduler="synchronous").table
        pd.testing.assert_frame_equal(table, reference)
    # A smaller count is a prefix of a larger one.
    prefix = run_sweep(_variant(small_prep, count=1100), scheduler="synchronous").table
    pd.testing.assert_frame_equal(prefix.iloc[:1000], reference)
    # Another seed is another sample.
    other = run_sweep(_variant(small_prep, seed=1, count=50), scheduler="synchronous").table
    assert not np.allclose(other["w"], reference["w"].iloc[:50])


def test_distributions_and_grid():
    spec = parse_spec(_with({"parameters": {
        "m": {"values": [4.5, 5.0]}, "h": {"linspace": [0.9, 1.1, 3], "scale": "nominal"},
        "w": {"uniform": [0.25, 2.0], "scale": "nominal"}, "I_0": {"normal": [1.17, 0.01]},
        "sigma": {"log_uniform": [0.01, 0.1]}}, "scenarios": {"count": 500, "seed": 3, "chunk_size": 1000}}))
    assert spec.n_scenarios == 2 * 3 * 500
    t = evaluate_range(prepare_sweep(spec), 0, spec.n_scenarios)
    w0 = 240 * math.pi
    assert set(t["m"].iloc[:1500]) == {4.5} and set(t["m"].iloc[1500:]) == {5.0}
    assert np.allclose(sorted(set(np.round(t["h"], 12))), [3.6e-4, 4e-4, 4.4e-4])
    assert t["w"].between(0.25 * w0, 2 * w0).all() and abs(t["w"].mean() / w0 - 1.125) < 0.03
    assert abs(t["I_0"].mean() - 1.17) < 2e-3 and abs(t["I_0"].std() - 0.01) < 1e-3
    assert t["sigma"].between(0.01, 0.1).all() and abs(np.log(t["sigma"]).mean() - np.log(0.01 * 10 ** 0.5)) < 0.05


def test_meaningless_scenarios_are_marked_invalid():
    spec = parse_spec(_with({"parameters": {"h": {"normal": [4e-4, 3e-4]}},
                       "scenarios": {"count": 400, "seed": 5}}))
    prep = prepare_sweep(spec)
    t = evaluate_range(prep, 0, 400)
    neg = t["h"] <= 0
    assert neg.any() and (~t["valid"][neg]).all() and t["valid"][~neg].all()
    assert t["spectral_abscissa"][neg].isna().all() and not t["stable"][neg].any()
    s = mancal.sweep.summarize(t, prep)
    assert s["n_invalid"] == int(neg.sum()) and s["stable_fraction"] == t["stable"][~neg].mean()


# ----------------------------------------------------------------------------- figures

def test_figures_match_a_direct_computation(small_spec, reference):
    from mancal.analysis.floquet import floquet_analysis

    spec = small_spec.with_options(count=6, figures=["abscissa", "cost", "current_limit", "floquet", "sensitivity"])
    prep = prepare_sweep(spec)
    t = evaluate_range(prep, 0, 6)
    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "pd2p").F
    assert np.allclose(prep.F, F)
    x0 = 1e-4 * np.eye(8)[0]
    for i in range(6):
        r = t.iloc[i]
        s = proto.with_parameters(w=r["w"], h=r["h"], I_0=r["I_0"])
        Acl = s.A + s.B @ F
        alpha = np.linalg.eigvals(Acl).real.max()
        assert r["spectral_abscissa"] == pytest.approx(alpha, rel=1e-10)
        ev = mancal.evaluate_gain(s, F, x0=x0)
        assert bool(r["stable"]) == ev.stabilizing
        assert r["cost"] == pytest.approx(ev.cost_x0, rel=1e-9)
        bound = max(math.sqrt(ev.cost_x0 * f @ np.linalg.solve(ev.P, f)) for f in F)
        assert r["current_bound"] == pytest.approx(bound, rel=1e-8)
        assert r["current_limit"] == pytest.approx(bound / r["I_0"], rel=1e-8)
        # Sensitivity at the plant input on a dense grid, by direct solves.
        w = np.logspace(0, 5, 4000)
        G = np.linalg.solve(1j * w[:, None, None] * np.eye(8) - s.A, s.B.astype(complex))
        S = np.linalg.norm(np.linalg.inv(np.eye(4) - F @ G), 2, axis=(1, 2))
        assert S.max() <= r["sensitivity_peak"] * (1 + 1e-9)
        assert r["sensitivity_peak"] == pytest.approx(S.max(), rel=1e-4)
        if i < 2:  # the Floquet analysis of one loop is the slow part
            assert r["floquet_multiplier"] == pytest.approx(floquet_analysis(s, F).max_abs_multiplier, rel=1e-5)
    # The same scenarios in the default-figure table.
    assert np.allclose(t["cost"], reference["cost"].iloc[:6], rtol=1e-12)


def test_trace_criterion_and_gain_file(tmp_path):
    proto = mancal.load_system("prototype")
    F = mancal.design(proto, "lqr").F
    (tmp_path / "gain.json").write_text(json.dumps({"F": F.tolist()}))
    spec = load_spec(_write_spec(tmp_path, {**ENVELOPE, "gain": {"file": "gain.json"},
                                            "figures": {"cost": "trace"}, "scenarios": {"count": 3, "seed": 1}}))
    t = evaluate_range(prepare_sweep(spec), 0, 3)
    for i in range(3):
        s = proto.with_parameters(w=t["w"][i], h=t["h"][i], I_0=t["I_0"][i])
        assert t["cost"][i] == pytest.approx(mancal.evaluate_gain(s, F).cost_trace, rel=1e-9)


def test_circuit_parameters_follow_replace():
    spec = parse_spec(_with({"parameters": {"R_r": {"relative": 0.3}}, "scenarios": {"count": 3, "seed": 2},
                             "gain": {"design": "lqr"}}))
    prep = prepare_sweep(spec)
    t = evaluate_range(prep, 0, 3)
    proto = mancal.load_system("prototype")
    F = prep.F
    assert np.allclose(F, mancal.design(proto, "lqr").F)
    for i in range(3):
        s = proto.with_parameters(R_r=t["R_r"][i])
        assert t["spectral_abscissa"][i] == pytest.approx(np.linalg.eigvals(s.A + s.B @ F).real.max(), rel=1e-10)


# ----------------------------------------------------------------------------- files, resume, CLI

def test_resume_after_a_partial_run(small_prep, reference, tmp_path, monkeypatch):
    import mancal.sweep.run as run_mod

    out = tmp_path / "out"
    real = run_mod.evaluate_chunk
    calls = []

    def interrupted(prep, k):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(k)
        return real(prep, k)

    monkeypatch.setattr(run_mod, "evaluate_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(small_prep, out, scheduler="synchronous", plots=False)
    assert sorted(p.name for p in (out / "chunks").glob("*.parquet")) == ["chunk-000000.parquet",
                                                                          "chunk-000001.parquet"]
    assert not (out / "scenarios.parquet").exists()
    monkeypatch.setattr(run_mod, "evaluate_chunk", real)
    res = run_sweep(small_prep, out, scheduler="synchronous", plots=False)
    assert res.summary["chunks"] == {"total": 4, "computed": 2, "resumed": 2, "chunk_size": 300, "rejected": []}
    pd.testing.assert_frame_equal(pd.read_parquet(out / "scenarios.parquet"), reference)
    again = run_sweep(small_prep, out, scheduler="synchronous", plots=False)
    assert again.summary["chunks"]["computed"] == 0
    # Another spec naming the same folder is refused, naming the folder and both hashes.
    with pytest.raises(mancal.ArgumentError, match="another spec"):
        run_sweep(_variant(small_prep, seed=7), out, scheduler="synchronous")
    # Chunks computed with another gain are not mixed with this one's.
    meta = json.loads((out / "spec.json").read_text())
    meta["F"] = (1.01 * np.asarray(meta["F"])).tolist()
    (out / "spec.json").write_text(json.dumps(meta))
    with pytest.raises(mancal.NumericalError, match="another gain"):
        run_sweep(small_prep, out, scheduler="synchronous")
    # A folder that is not a sweep's is refused too.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(mancal.OutputPathError):
        run_sweep(small_prep, tmp_path / "other", scheduler="synchronous")


def test_cli_ctrl_c_keeps_chunks_and_exits_130(tmp_path, monkeypatch, capsys):
    import mancal.sweep.run as run_mod

    path = _write_spec(tmp_path, ENVELOPE)
    real = run_mod.evaluate_chunk

    def interrupted(prep, k):
        if k == 1:
            raise KeyboardInterrupt
        return real(prep, k)

    monkeypatch.setattr(run_mod, "evaluate_chunk", interrupted)
    out = tmp_path / "o"
    assert main(["sweep", "--spec", str(path), "--out", str(out), "--scheduler", "synchronous", "--quiet"]) == 130
    assert [p.name for p in (out / "chunks").glob("*.parquet")] == ["chunk-000000.parquet"]


def test_cli_csv_json_summary_and_plots(small_spec, reference, tmp_path, capsys):
    path = _write_spec(tmp_path, ENVELOPE)
    out = tmp_path / "o"
    assert main(["sweep", "--spec", str(path), "--out", str(out), "--scheduler", "synchronous",
                 "--format", "csv", "--json"]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    assert cap.err == ""  # --json: no progress
    table = pd.read_csv(out / "scenarios.csv")
    assert np.allclose(table["cost"], reference["cost"], rtol=1e-12)
    assert summary == json.loads((out / "summary.json").read_text()) | {"out": str(out)}
    stable = reference["stable"]
    assert summary["stable_fraction"] == pytest.approx(stable.mean())
    worst = summary["worst"]["spectral_abscissa"]
    i = int(reference["spectral_abscissa"].idxmax())
    assert worst["scenario"] == i and worst["parameters"]["w"] == pytest.approx(reference["w"][i])
    j = int(reference["cost"][stable].idxmax())
    assert summary["worst"]["cost"]["scenario"] == j
    assert summary["quantiles"]["cost"]["0.5"] == pytest.approx(reference["cost"].median())
    for name in ("hist_spectral_abscissa.png", "hist_cost.png", "hist_current_limit.png", "map_w_h.png"):
        assert (out / "plots" / name).read_bytes()[:4] == b"\x89PNG"
    meta = json.loads((out / "spec.json").read_text())
    assert meta["spec_hash"] == small_spec.spec_hash() and meta["n_chunks"] == 4
    # Progress on stderr without --json; --count overrides the spec (a new folder).
    assert main(["sweep", "--spec", str(path), "--out", str(tmp_path / "p"), "--scheduler", "synchronous",
                 "--count", "500", "--no-plots"]) == 0
    cap = capsys.readouterr()
    assert "sweep: 2/2 chunks, 500/500 scenarios" in cap.err and "yield: " in cap.out
    assert not (tmp_path / "p" / "plots").exists()


def test_shipped_specs_load():
    env = load_spec("prototype-envelope")
    assert env.n_scenarios == 100_000 and env.gain == GainSpec(design="pd2p")
    assert env.gain.to_dict() == {"design": "pd2p", "method": None}
    w0 = 240 * math.pi
    vals = evaluate_range(prepare_sweep(env), 0, 2000)
    assert vals["w"].between(w0 / 4, 2 * w0).all() and vals["h"].between(3.6e-4, 4.4e-4).all()
    assert vals["I_0"].between(1.17 * 0.95, 1.17 * 1.05).all()
    grid = load_spec("prototype-map")
    assert grid.grid_shape == (41, 21) and "floquet" in grid.figures


# ----------------------------------------------------------------------------- Dask

def test_local_cluster_gives_the_synchronous_table(small_prep, reference, tmp_path):
    # One worker keeps the test short (process start-up dominates); the benchmark runs two.
    res = run_sweep(small_prep, tmp_path / "o", scheduler="local", workers=1, plots=False)
    assert res.summary["timing"]["workers"] == 1 and res.summary["timing"]["scheduler"] == "local"
    pd.testing.assert_frame_equal(res.table, reference)


@pytest.fixture
def dask_cluster(tmp_path):
    """A real scheduler and two single-threaded workers, as separate processes on loopback."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                       "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                                      env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 30
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.exists(), "the dask scheduler did not start"
        time.sleep(0.2)  # the file is written whole, then the scheduler serves
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for k in range(2):
            # --no-nanny: the worker is this one process, so stopping it stops everything.
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host",
                                           "127.0.0.1", "--name", f"w{k}"],
                                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=30)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=2)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_real_dask_scheduler_gives_the_synchronous_table(dask_cluster, reference, tmp_path, capsys):
    path = _write_spec(tmp_path, ENVELOPE)
    out = tmp_path / "o"
    assert main(["sweep", "--spec", str(path), "--out", str(out), "--scheduler", dask_cluster, "--json",
                 "--no-plots"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["timing"]["scheduler"] == dask_cluster and summary["timing"]["workers"] == 2
    pd.testing.assert_frame_equal(pd.read_parquet(out / "scenarios.parquet"), reference)


def test_model_package_gives_the_prototype_table(small_prep, reference, tmp_path):
    """A model package of the prototype's generated code sweeps to the same table (issue 9 systems)."""
    package = pytest.importorskip("mancal.model.package")
    if not hasattr(package, "write_test_package"):
        pytest.skip("mancal.model.package has no write_test_package")
    folder = package.write_test_package(tmp_path / "pkg")
    spec = parse_spec({**ENVELOPE, "system": str(folder)}, source="pkg.toml")
    table = run_sweep(spec, scheduler="synchronous").table
    pd.testing.assert_frame_equal(table, reference)


def test_failed_start_leaves_a_reusable_folder(small_prep, tmp_path):
    out = tmp_path / "o"
    with pytest.raises(mancal.ArgumentError, match="no physical parameters"):
        run_sweep(parse_spec({**ENVELOPE, "system": "academic"}, source="a.toml"), out, scheduler="synchronous")
    assert not out.exists()  # it made the folder and wrote nothing there: removed
    # A run killed before writing spec.json leaves at most partial chunk files: the folder is reusable.
    (out / "chunks").mkdir(parents=True)
    (out / "chunks" / "chunk-000000.parquet.part").write_bytes(b"partial")
    res = run_sweep(_variant(small_prep, count=10), out, scheduler="synchronous", plots=False)
    assert len(res.table) == 10 and not list((out / "chunks").glob("*.part"))


@pytest.mark.parametrize("sampled", [True, False])
def test_controller_file_loop_matches_controller_loop(tmp_path, sampled):
    from mancal.loop.augment import pd2p
    from mancal.loop.controller import controller_from_parametrization, controller_loop
    from mancal.loop.elements import LoopSpec

    loop = LoopSpec() if sampled else LoopSpec(digital=None)
    ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733], loop=loop, system="prototype")
    assert (ctl.discrete is not None) == sampled
    ctl.write(tmp_path / "ctl.json")
    d = _with({"gain": {"controller": "ctl.json"}, "scenarios": {"count": 40, "seed": 9, "chunk_size": 16}})
    d.pop("figures", None)
    spec = load_spec(_write_spec(tmp_path, d))
    assert spec.figures == ("abscissa",)
    prep = prepare_sweep(spec)
    t = run_sweep(prep, scheduler="synchronous").table
    proto = mancal.load_system("prototype")
    for i in (0, 17, 39):
        cl = controller_loop(proto.with_parameters(w=t["w"][i], h=t["h"][i], I_0=t["I_0"][i]), ctl)
        assert bool(t["stable"][i]) == cl.stabilizing
        if sampled:
            assert t["spectral_radius"][i] == pytest.approx(cl.spectral_radius, rel=1e-9)
            assert t["spectral_abscissa"][i] == pytest.approx(math.log(cl.spectral_radius) / ctl.discrete.Ts, rel=1e-7)
        else:
            assert t["spectral_abscissa"][i] == pytest.approx(cl.spectral_abscissa, rel=1e-9)
    # The state-feedback figures are refused for a controller, naming the key.
    with pytest.raises(mancal.ParameterError, match="figures.compute"):
        load_spec(_write_spec(tmp_path, {**d, "figures": {"compute": ["abscissa", "cost"]}}, "bad.toml"))
