"""Generated model packages before and after the generator's planning (structural zeros, shared
subexpressions, inlined figures, CasADi's ``cse``).

The baseline is ``derive/codegen.py`` at a git revision (``--baseline``, default the last one
before the planning), loaded from ``git show`` as a module of its own; both generators write
the packages of the same derived machines (the prototype's ``thesis`` and the 8-pole
``eight_pole_rotor``, or ``--machines``: shipped names or machine files) into a temporary
folder, from which both are imported.
Per machine: the generation time (the code generation alone, after one shared derivation) and
the file sizes; then, in the same process and alternating old and new, best of ``--rounds``:

- NumPy ``A(p)``, ``B(p)`` at one parameter set and at 2000, ``B_t(p, t)``, ``rhs`` and
  ``rhs_jacobian`` at one point, and ``rhs`` at 1000 points;
- CasADi: the SX instruction count of each function, one call from Python, and ``A``, ``B``
  mapped over the 2000 sets (the evaluation without Python's overhead);
- for ``thesis``, the package's batched ``A``, ``B`` and ``B_t`` against the thesis pipeline's
  ``mancal.generated`` (the same model, written in its own parameters).

Each line gives old, new and new / old; before timing, old and new are checked to agree (the
largest difference relative to the output's largest entry is printed).

    python benchmarks/bench_generated_kernels.py [--baseline REV] [--machines thesis ...]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from unittest import mock  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

#: The last revision whose generator wrote every entry and planned stage by stage.
BASELINE = "4abd0de2064586b04c811664d501a5293927fa86"


class _Generator:
    """A codegen module behind the current call signature of ``model_files``."""

    def __init__(self, module):
        self.module = module

    def numpy_module(self, header, parameters, specs, exports, plans=None):
        return self.module.numpy_module(header, parameters, specs, exports)

    def casadi_module(self, header, parameters, specs, exports, plans=None):
        return self.module.casadi_module(header, parameters, specs, exports)


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod   # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _baseline_codegen(rev: str, folder: Path):
    text = subprocess.run(["git", "show", f"{rev}:derive/codegen.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout
    (folder / "codegen_baseline.py").write_text(text)
    from mancal.derive import codegen

    old = _load(folder / "codegen_baseline.py", "codegen_baseline")
    # the derived specs are instances of the current classes: the baseline's checks must see them
    for name in ("Input", "Output", "Call", "FunctionSpec", "CodegenError"):
        setattr(old, name, getattr(codegen, name))
    return old


def _alternate(fns: tuple, rounds: int, number: int) -> list[float]:
    """Best seconds per call of each function, the functions taking turns in every round."""
    best = [float("inf")] * len(fns)
    for _ in range(rounds):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / number)
    return best


def _line(what: str, old: float, new: float, unit: str = "us", scale: float = 1e6) -> None:
    print(f"  {what:<40} old {old * scale:10.2f} {unit}  new {new * scale:10.2f} {unit}  new/old {new / old:5.2f}")


def _generate(machine: str, old_cg, folder: Path) -> dict:
    from mancal.derive import package
    from mancal.derive.machine import derive_machine
    from mancal.model.machine import load_machine

    t0 = time.process_time()
    model = derive_machine(load_machine(machine))
    derive_s = time.process_time() - t0
    out = {"derive_s": derive_s}
    machine = Path(machine).stem   # a machine file's path names its folders by its stem
    for tag, gen in (("old", _Generator(old_cg)), ("new", None)):
        t0 = time.process_time()
        if gen is None:
            files = package.model_files(model, f"{machine}.toml")
        else:
            with mock.patch.object(package, "cg", gen):
                files = package.model_files(model, f"{machine}.toml")
        out[f"{tag}_s"] = time.process_time() - t0
        where = folder / f"{machine}_{tag}"
        where.mkdir()
        for name, text in files.items():
            (where / name).write_text(text)
        out[tag] = (_load(where / "numpy_model.py", f"{machine}_{tag}_numpy"),
                    _load(where / "casadi_model.py", f"{machine}_{tag}_casadi"))
        out[f"{tag}_bytes"] = {name: len(text.encode()) for name, text in files.items()}
    return out


def _points(nm, rng, n: int | None = None) -> tuple:
    """Parameters near the defaults, a state of small displacements, inputs, a time."""
    p0 = np.array(nm.DEFAULTS, float)
    nx = nm.A(p0).shape[0]
    nu = nm.B(p0).shape[1]
    shape = () if n is None else (n,)
    x = np.concatenate([rng.uniform(-5e-5, 5e-5, shape + (nx // 2,)), rng.uniform(-0.1, 0.1, shape + (nx - nx // 2,))],
                       axis=-1)
    u = rng.uniform(-1.0, 1.0, shape + (nu,))
    return p0, x, u, 1.234e-3


def _agreement(old, new, calls: dict) -> float:
    worst = 0.0
    for name, args in calls.items():
        a, b = getattr(old, name)(*args), getattr(new, name)(*args)
        for ra, rb in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,)):
            worst = max(worst, float(np.max(np.abs(ra - rb)) / (np.max(np.abs(ra)) or 1.0)))
    return worst


def _bench_machine(machine: str, out: dict, rounds: int) -> None:
    (on, oc), (nn, nc) = out["old"], out["new"]
    rng = np.random.default_rng(0)
    p0, x, u, t = _points(nn, rng)
    batch = p0 * rng.uniform(0.9, 1.1, (2000, p0.size))
    _, X, U, _ = _points(nn, rng, 1000)
    calls = {"A": (p0,), "B": (p0,), "B_t": (p0, t), "rhs": (x, u, t, p0), "rhs_jacobian": (x, u, t, p0)}
    print(f"{machine}: derivation {out['derive_s']:.2f} s CPU; code generation old {out['old_s']:.2f} s, "
          f"new {out['new_s']:.2f} s CPU")
    for name in ("numpy_model.py", "casadi_model.py"):
        print(f"  {name:<40} old {out['old_bytes'][name]:10d} B   new {out['new_bytes'][name]:10d} B   "
              f"new/old {out['new_bytes'][name] / out['old_bytes'][name]:5.2f}")
    print(f"  old vs new, largest relative difference: NumPy {_agreement(on, nn, calls):.1e}, batched "
          f"{_agreement(on, nn, {'A': (batch,), 'B': (batch,), 'rhs': (X, U, t, p0)}):.1e}")
    timed = [("NumPy A, B, 1 set", lambda m: (m.A(p0), m.B(p0)), 200),
             ("NumPy A, B, 2000 sets", lambda m: (m.A(batch), m.B(batch)), 3),
             ("NumPy B_t, 1 set", lambda m: m.B_t(p0, t), 200),
             ("NumPy rhs, 1 point", lambda m: m.rhs(x, u, t, p0), 200),
             ("NumPy rhs_jacobian, 1 point", lambda m: m.rhs_jacobian(x, u, t, p0), 100),
             ("NumPy rhs, 1000 points", lambda m: m.rhs(X, U, t, p0), 5)]
    for what, fn, number in timed:
        _line(what, *_alternate((lambda: fn(on), lambda: fn(nn)), rounds, number))
    bT = batch.T.copy()
    for name in calls:
        fo, fn = oc.function(name), nc.function(name)
        args = [np.atleast_1d(v) for v in calls[name]]
        print(f"  CasADi {name:<33} old {fo.n_instructions():7d} SX instructions   new {fn.n_instructions():7d}"
              f"   new/old {fn.n_instructions() / fo.n_instructions():5.2f}")
        _line(f"CasADi {name}, 1 call", *_alternate((lambda: fo.call(args), lambda: fn.call(args)), rounds, 200))
    maps = [(oc.function(n).map(bT.shape[1]), nc.function(n).map(bT.shape[1])) for n in ("A", "B")]
    _line("CasADi A, B mapped, 2000 sets", *_alternate(
        (lambda: [m[0](bT) for m in maps], lambda: [m[1](bT) for m in maps]), rounds, 3))


def _against_thesis_pipeline(nn, old, rounds: int) -> None:
    """The prototype's package (old and new) against the thesis pipeline's ``mancal.generated``,
    the same model in its own 22 parameters: batched A, B and one B_t."""
    import warnings

    import mancal.generated.numpy_model as gn
    from mancal.model.evaluate import pack
    from mancal.model.params import load_parameters

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        pt = pack(load_parameters("prototype"))
    pp = np.array(nn.DEFAULTS, float)
    rng = np.random.default_rng(1)
    bt, bp = pt * rng.uniform(0.9, 1.1, (2000, pt.size)), pp * rng.uniform(0.9, 1.1, (2000, pp.size))
    print("  against the thesis pipeline (mancal.generated), the package's old and new / thesis:")
    for what, fns, number in (
            ("NumPy A, B, 2000 sets", (lambda: (gn.A(bt), gn.B(bt)), lambda: (old.A(bp), old.B(bp)),
                                       lambda: (nn.A(bp), nn.B(bp))), 3),
            ("NumPy B_t, 1 set", (lambda: gn.B_t(pt, 1e-3), lambda: old.B_t(pp, 1e-3), lambda: nn.B_t(pp, 1e-3)),
             200)):
        thesis, before, after = _alternate(fns, rounds, number)
        print(f"  {what:<40} thesis {thesis * 1e6:9.2f} us  old {before / thesis:5.2f}x  new {after / thesis:5.2f}x")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help="git revision of the baseline derive/codegen.py")
    parser.add_argument("--machines", nargs="+", default=["thesis", "eight_pole_rotor"])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        old_cg = _baseline_codegen(args.baseline, folder)
        print(f"baseline: derive/codegen.py at {args.baseline[:12]}; load average {os.getloadavg()[0]:.2f} "
              f"on {os.cpu_count()} cores")
        for machine in args.machines:
            out = _generate(machine, old_cg, folder)
            _bench_machine(machine, out, args.rounds)
            if machine == "thesis":
                _against_thesis_pipeline(out["new"][0], out["old"][0], args.rounds)


if __name__ == "__main__":
    main()
