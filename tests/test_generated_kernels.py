"""Generated kernels against their derivation: values, and only the structurally non-zero entries.

Every generated function of the thesis pipeline (``mancal.generated``), of the prototype's model
package (``mancal.generated.prototype``) and of a freshly generated 8-pole package is compared
with an independent evaluation of its :class:`~mancal.derive.codegen.FunctionSpec`: the
derivation's own expressions, stage by stage and call by call, with none of the generator's
planning (no dropped zeros, no shared subexpressions), in 30-digit arithmetic. The NumPy functions
(unbatched, on ``math``, and batched, on ``numpy``) and the CasADi functions must agree with it
to 1e-13 relative to the output's largest entry, at the shipped parameters and at random ones.

The tolerance: the float64 code evaluates the same expressions in another order; its error is a
few units in the last place (1.1e-16) per operation, times the conditioning of the sums (the
state matrix's entries are sums of terms of one sign or a few of either, and the force's are
differences of squared fluxes at displacements of a tenth of the gap, which lose less than two
digits); 1e-13 leaves a factor of ten above the worst seen (7e-15). A CasADi Jacobian is CasADi's
algorithmic differentiation, a second formulation of the same derivative, evaluated in float64
to the same order of error.

The kernels' structure: an entry the kernel computes is non-zero at random parameters, and an
entry it leaves out is zero in the 30-digit evaluation (below 1e-25 of the output: an entry that
is zero only after ``expand`` cancels to the working precision, not to 0).
"""
from __future__ import annotations

import doctest
import importlib
import importlib.util
import inspect
import itertools
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

sp = pytest.importorskip("sympy")
casadi = pytest.importorskip("casadi")

_counter = itertools.count()
_DIGITS = 30
_REL = 1e-13


def _load(folder: Path, name: str):
    spec = importlib.util.spec_from_file_location(f"_gen_kernels_{next(_counter)}_{name}", folder / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _reference(spec, values: dict, specs: dict) -> list[np.ndarray]:
    """The outputs of ``spec`` at ``values`` (input name -> list of SymPy Floats), 30 digits."""
    from mancal.derive.codegen import Call
    from mancal.derive.dag import xreplace_dag

    sub = {}
    for inp in spec.inputs:
        sub.update(zip(inp.symbols, values[inp.name]))
    memo: dict = {}

    def value(expr):
        return sp.sympify(xreplace_dag(sp.sympify(expr), sub, memo)).evalf(_DIGITS)

    for stage in spec.stages:
        for item in stage:
            if not isinstance(item, Call):
                sub[item[0]] = value(item[1])
                memo.clear()   # a node evaluated before this symbol was bound would be stale
                continue
            callee = specs[item.function]
            args = {cin.name: values[a] if isinstance(a, str) else [value(e) for e in a]
                    for cin, a in zip(callee.inputs, item.args)}
            first = _reference(callee, args, specs)[0]
            for sym, idx in item.targets:
                sub[sym] = sp.Float(first[tuple(idx)] if first.ndim == len(idx) else first.flat[idx[0]], _DIGITS)
            memo.clear()
    out = []
    for o in spec.outputs:
        M = o.expr if isinstance(o.expr, sp.MatrixBase) else sp.Matrix([[o.expr]])
        vals = np.array([[float(value(M[i, j])) for j in range(M.cols)] for i in range(M.rows)])
        shape = () if not isinstance(o.expr, sp.MatrixBase) else ((M.rows,) if M.cols == 1 else (M.rows, M.cols))
        out.append(vals.reshape(shape))
    return out


def _inputs(spec, p: np.ndarray, rng) -> dict[str, np.ndarray]:
    """Inputs of one evaluation: ``p`` and a random state, input, time, displacement, currents."""
    vals = {}
    for inp in spec.inputs:
        n = 1 if inp.shape == () else inp.shape[0]
        if inp.name == "p":
            v = p
        elif inp.name == "q":                 # a tenth of the gap (5e-4 m)
            v = rng.uniform(-5e-5, 5e-5, n)
        elif inp.name == "x":                 # displacements as q, then rates of 0.1 m/s
            v = np.concatenate([rng.uniform(-5e-5, 5e-5, n // 2), rng.uniform(-0.1, 0.1, n - n // 2)])
        elif inp.name == "t":
            v = rng.uniform(0.0, 0.02, 1)
        elif inp.name == "l":
            v = rng.uniform(-0.1, 0.1, 1)
        else:                                 # control currents (A) or coil currents around bias
            v = rng.uniform(-1.0, 1.0, n) + (2.0 if inp.name == "i" else 0.0)
        vals[inp.name] = np.asarray(v, float).reshape(inp.shape if inp.shape else ())
    return vals


def _placed(text: str, name: str, output: str) -> list[int] | None:
    """Flat indices of the entries the kernel of ``name`` computes for ``output`` (``None``: all)."""
    body = text[text.index(f"\ndef {name}("):]
    body = body[:body.index("\n\n\ndef ") if "\n\n\ndef " in body else len(body)]
    m = re.search(rf"_out_{re.escape(output)}\[\[([0-9, ]+)\]\] = _e\[", body)
    if m:
        return [int(k) for k in m.group(1).split(",")]
    return [] if re.search(rf"_out_{re.escape(output)} = numpy\.zeros\(\(", body) else None


def _check_module(specs: list, numpy_mod, casadi_mod, text: str, p0: np.ndarray, seed: int) -> list[str]:
    by_name = {s.name: s for s in specs}
    rng = np.random.default_rng(seed)
    failures = []
    for spec in specs:
        f = getattr(numpy_mod, spec.name)
        assert list(inspect.signature(f).parameters) == [i.name for i in spec.inputs], spec.name
        cf = casadi_mod.function(spec.name)
        for trial, p in enumerate((p0, p0 * rng.uniform(0.8, 1.2, p0.size))):
            vals = _inputs(spec, p, rng)
            exact = {k: [sp.Float(float(x), _DIGITS) for x in np.atleast_1d(v)] for k, v in vals.items()}
            ref = _reference(spec, exact, by_name)
            got = f(*vals.values())
            got = got if isinstance(got, tuple) else (got,)
            batched = f(*[np.stack([v, v]) for v in vals.values()])
            batched = batched if isinstance(batched, tuple) else (batched,)
            cas = cf.call([np.atleast_1d(v) for v in vals.values()])
            for o, r, g, b, c in zip(spec.outputs, ref, got, batched, cas):
                scale = np.max(np.abs(r)) or 1.0
                for what, v in (("numpy", g), ("batched", b[1]), ("casadi", np.array(c).reshape(r.shape))):
                    err = np.max(np.abs(v - r)) / scale
                    if not err < _REL:
                        failures.append(f"{spec.name}.{o.name} ({what}, set {trial}): {err:.2e}")
                placed = _placed(text, spec.name, o.name)
                if trial == 1 and placed is not None:
                    flat = np.abs(r.ravel()) / scale
                    left = [k for k in range(flat.size) if k not in placed]
                    if any(flat[k] == 0 for k in placed):
                        failures.append(f"{spec.name}.{o.name}: computes a zero entry")
                    if any(flat[k] > 1e-25 for k in left):
                        failures.append(f"{spec.name}.{o.name}: leaves out a non-zero entry")
    return failures


def _package_p(numpy_mod) -> np.ndarray:
    return np.array(numpy_mod.DEFAULTS, float)


@pytest.fixture(scope="module")
def thesis_model():
    from mancal.derive.machine import derive_machine
    from mancal.model.machine import load_machine

    return derive_machine(load_machine("thesis"))


def test_prototype_package_against_its_derivation(thesis_model):
    import mancal.generated.prototype.casadi_model as cm
    import mancal.generated.prototype.numpy_model as nm

    text = Path(nm.__file__).read_text()
    failures = _check_module(list(thesis_model.specs), nm, cm, text, _package_p(nm), seed=1)
    assert not failures, failures


def test_prototype_package_kernels_skip_structural_zeros():
    """B and B_t of the prototype: 16 of 32 entries are the rotor's, 8 of them zero (no coupling
    between the x and y currents of a bearing); the kernels compute the other 8."""
    import mancal.generated.prototype.numpy_model as nm

    text = Path(nm.__file__).read_text()
    for name in ("B", "B_t"):
        assert len(_placed(text, name, name)) == 8, name
        kernel = text[text.index(f"def _k_{name}("):text.index(f"\ndef {name}(")]
        assert kernel.count("yield ") == 8 and "= 0.0" not in kernel and " = 0\n" not in kernel, name


def test_thesis_pipeline_against_its_derivation():
    from mancal.derive.generate import function_specs
    import mancal.generated.casadi_model as cm
    import mancal.generated.numpy_model as nm
    from mancal.model.evaluate import pack
    from mancal.model.params import load_parameters

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the printed I_zz's plausibility note
        p0 = pack(load_parameters("prototype"))
    text = Path(nm.__file__).read_text()
    failures = _check_module(function_specs(), nm, cm, text, p0, seed=2)
    assert not failures, failures


@pytest.mark.parametrize("machine", ["eight_pole_rotor", "three_pole_mass"])
def test_package_against_its_derivation(tmp_path, machine):
    """A rigid rotor on two 8-pole bearings with a magnetizing excitation, and a point mass on
    one 3-pole bearing with DC coils (its ``B_t`` is ``B``)."""
    from mancal.derive.machine import derive_machine
    from mancal.derive.package import model_files
    from mancal.model.machine import load_machine

    model = derive_machine(load_machine(machine))
    files = model_files(model, f"{machine}.toml")
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    nm, cm = _load(tmp_path, "numpy_model"), _load(tmp_path, "casadi_model")
    failures = _check_module(list(model.specs), nm, cm, files["numpy_model.py"], _package_p(nm), seed=3)
    assert not failures, failures
    assert model_files(model, f"{machine}.toml") == files   # the same text on a second run


@pytest.mark.parametrize("name", ["specs", "plan", "codegen"])
def test_generator_examples(name):
    """The examples of the generator's modules (a zero staged symbol dropped, a refused function)."""
    module = importlib.import_module(f"mancal.derive.{name}")
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in doctest.DocTestFinder().find(module, module.__name__) if t.examples]
    assert tests, f"mancal.derive.{name} has no examples"
    for test in tests:
        runner.run(test)
    assert runner.summarize(verbose=False).failed == 0
