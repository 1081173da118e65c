"""Regeneration time and evaluation speed of the generated model.

Times ``mancal derive --check`` (the whole derivation of the thesis model with its audit; wall
clock and the CPU time of the child processes, which load from other users does not inflate
as much), the audit alone after the model's derivation (in this process, as ``mancal derive``
runs it), and ``mancal audit --claims eight_pole`` (the shipped 8-pole claims). Then compares,
in the same run, the generated NumPy ``A(p), B(p)`` against ``sympy.lambdify`` of the raw
(uncompressed, no CSE) derived expressions and against the generated CasADi functions, for
one parameter set and for a batch of 10 000.

    python benchmarks/bench_derive.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _timing import best_of  # noqa: E402  (benchmarks/ is the script directory)


def main() -> None:
    import sympy as sp

    import mancal.generated.casadi_model as gc
    import mancal.generated.numpy_model as gn
    from mancal.derive.statespace import state_space
    from mancal.derive.symbols import P, PARAMETERS
    from mancal.model.evaluate import pack
    from mancal.model.params import load_parameters

    def child(cmd: list[str], ok: tuple[int, ...] = (0,)) -> tuple[float, float]:
        """Wall and CPU (user + system of the children) seconds of one command."""
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, cwd=ROOT, capture_output=True).returncode
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        assert rc in ok, (cmd, rc)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    regen, regen_cpu = child([sys.executable, "-m", "mancal.derive", "--check"])
    # The claims differ in part (ROSS's k_s): exit status 1 is the expected result.
    claims, claims_cpu = child([sys.executable, "-m", "mancal.cli.main", "audit", "--claims", "eight_pole",
                                "--json"], ok=(1,))
    from mancal.derive import audit as audit_mod
    from mancal.derive.generate import function_specs

    t0 = time.process_time()
    function_specs()
    model_cpu = time.process_time() - t0
    t0 = time.process_time()
    audit_mod.run_audit()
    audit_cpu = time.process_time() - t0

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p0 = pack(load_parameters("prototype"))
    rng = np.random.default_rng(0)
    batch = p0 * rng.uniform(0.9, 1.1, (10_000, p0.size))
    batch[:, PARAMETERS.index("pole_pairs")] = 2

    ss = state_space()
    syms = [P[k] for k in PARAMETERS]
    raw_A = sp.lambdify(syms, ss.A, modules="numpy", cse=False)
    raw_B = sp.lambdify(syms, ss.B, modules="numpy", cse=False)
    n_ops = sum(sp.count_ops(e) for e in (*ss.A, *ss.B))

    def lam_single():
        raw_A(*p0), raw_B(*p0)

    def lam_batch():
        # lambdify of a Matrix cannot broadcast (zeros are scalars): loop over the batch.
        for p in batch:
            raw_A(*p), raw_B(*p)

    fA, fB = gc.function("A"), gc.function("B")
    fA_map, fB_map = fA.map(batch.shape[0]), fB.map(batch.shape[0])
    bT = batch.T.copy()
    rows = [
        ("generated NumPy, 1 set", best_of(lambda: (gn.A(p0), gn.B(p0)), number=200)[0]),
        ("sympy.lambdify raw, 1 set", best_of(lam_single, number=50)[0]),
        ("CasADi Function, 1 set", best_of(lambda: (fA(p0), fB(p0)), number=200)[0]),
        ("generated NumPy, 10 000 sets (batched)", best_of(lambda: (gn.A(batch), gn.B(batch)), repeat=5)[0]),
        ("sympy.lambdify raw, 10 000 sets (loop)", best_of(lam_batch, repeat=1)[0]),
        ("CasADi Function.map, 10 000 sets", best_of(lambda: (fA_map(bT), fB_map(bT)), repeat=5)[0]),
    ]
    # correctness of what is timed
    assert np.allclose(raw_A(*p0), gn.A(p0), rtol=1e-12, atol=0)
    assert np.allclose(np.array(fA_map(bT)).reshape(8, 8, -1, order="F").transpose(2, 0, 1)[:3], gn.A(batch[:3]),
                       rtol=1e-12)

    print(f"regeneration (mancal derive --check, full derivation + audit): {regen:.1f} s wall, "
          f"{regen_cpu:.1f} s CPU")
    print(f"  in this process: the model's derivation {model_cpu:.1f} s CPU, then the audit {audit_cpu:.1f} s CPU")
    print(f"mancal audit --claims eight_pole (14 claims): {claims:.1f} s wall, {claims_cpu:.1f} s CPU")
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"raw A, B expressions: {n_ops} operations before CSE")
    print()
    print(f"{'evaluation of A, B':44s} {'time':>12s} {'per set':>12s} {'vs NumPy':>9s}")
    ref = {1: rows[0][1], 10_000: rows[3][1]}
    for name, t in rows:
        n = 10_000 if "10 000" in name else 1
        print(f"{name:44s} {t * 1e3:10.3f} ms {t / n * 1e6:10.2f} us {t / ref[n]:8.1f}x")


if __name__ == "__main__":
    main()
