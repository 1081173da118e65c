"""One result type for every design: same class, same JSON keys, same history records.

Every (law, method) combination of :func:`mancal.design` returns a
:class:`mancal.laws.results.Design`; what does not apply is ``None`` (``null``), never a
missing key. ``converged`` (the stopping rule) and ``optimal`` (the certificate) are both
reported, and an absurd tolerance is refused.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import mancal
from mancal.laws.cost import evaluate_gain
from mancal.laws.lqrd import lqrd
from mancal.laws.pd2p import pd2p
from mancal.laws.results import JSON_KEYS, Design, IterationRecord
from mancal.errors import ArgumentError
from mancal.laws.structured import StructuredDesign, design_structured

X0 = [1e-4, 1e-4, 0.0, 0.0]
F1 = np.array([[0.9501, 0.6068, 0.8913, 0.4565], [0.2311, 0.4860, 0.7621, 0.0185]])

# (law, method, options): every registered combination, some with other criteria/structures.
CASES = [
    ("lqr", "riccati", {}),
    ("lqr", "fixed-point", {}),
    ("lqrd", "fixed-point", {"x0": X0}),
    ("lqrd", "nlp-reduced", {"x0": X0}),
    ("lqrd", "nlp", {"x0": X0}),
    ("lqrd", "nlp-reduced", {"criterion": "trace"}),
    ("pd2p", "fixed-point", {}),
    ("pd2p", "nlp-reduced", {}),
    ("pd2p", "nlp", {}),
    ("pd2p", "nlp-reduced", {"criterion": "lambda_max"}),
    ("structured", "nlp-reduced", {"structure": "full"}),
    ("structured", "nlp", {"structure": "decentralized"}),
    ("structured", "nlp-reduced", {"structure": "pd2p", "x0": X0}),
]
IDS = [f"{law}-{method}-{'-'.join(f'{k}={v}' for k, v in kw.items() if k != 'x0')}".rstrip("-")
       for law, method, kw in CASES]


@pytest.fixture(scope="module")
def acad():
    return mancal.load_system("academic")


@pytest.fixture(scope="module")
def results(acad):
    return {i: mancal.design(acad, law, method, **kw) for i, (law, method, kw) in zip(IDS, CASES)}


def test_every_combination_is_registered():
    from mancal.laws.dispatch import METHODS

    assert set(METHODS) == {(law, method) for law, method, _ in CASES}


@pytest.mark.parametrize("case", IDS)
def test_same_type_and_same_json_keys(results, case):
    r = results[case]
    assert type(r) is Design and StructuredDesign is Design
    d = r.to_dict()
    assert list(d) == list(JSON_KEYS)
    assert list(r.to_dict(history=True)) == list(JSON_KEYS) + ["history"]
    assert r.ok and r.stabilizing and r.optimal is True, r.message
    assert isinstance(r.time_s, float) and r.time_s > 0
    assert d["spectral_abscissa"] == pytest.approx(float(np.max(r.eigenvalues.real)))


@pytest.mark.parametrize("case", IDS)
def test_json_round_trip(results, case):
    d = results[case].to_dict(history=True)
    text = json.dumps(d, allow_nan=False)  # no NaN or Infinity: plain JSON
    assert json.loads(text) == d


@pytest.mark.parametrize("case", IDS)
def test_optional_fields_are_null_exactly_where_they_do_not_apply(results, case):
    r = results[case]
    d = r.to_dict()
    structured = r.law != "lqr"
    for key in ("structure", "criterion", "theta", "parameters", "cost", "gradient", "gradient_norm",
                "stationarity", "hessian_eigenvalues", "second_order"):
        assert (d[key] is not None) == structured, key
    assert d["suboptimality"] is not None and d["optimal"] is True  # lqr: 0, optimal by the Riccati equation
    assert (d["p"] is not None) == (d["structure"] == "pd2p")
    assert (d["channel_gains"] is not None) == (d["structure"] in ("pd2p", "decentralized"))
    assert (d["global_check"] is not None) == (structured and len(d["theta"]) == 2)
    assert (d["stabilization"] is not None) == r.method.startswith("nlp")
    assert (d["cost_lambda_max"] is not None) == (d["criterion"] == "lambda_max")
    if structured:
        assert d["parameters"] == dict(zip(r.parameter_names, d["theta"]))
        np.testing.assert_allclose(mancal.preset(r.structure, 2, 4).gain(r.theta) if r.structure in
                                   ("full", "decentralized", "pd2p") else r.F, r.F, rtol=0, atol=1e-15)


def test_lqr_is_optimal_without_a_certificate(results):
    r = results["lqr-riccati"]
    assert r.optimal is True and r.suboptimality == 0.0
    assert r.certificate is None and r.criterion is None and r.structure is None
    assert r.p is None and r.d is None and r.channel_gains is None and r.theta is None


@pytest.mark.parametrize("case", [i for i in IDS if i.startswith("pd2p") or "structure=pd2p" in i])
def test_pd2p_p_and_d_are_the_gain_entries(results, case):
    r = results[case]
    F = r.F
    assert isinstance(r.p, float) and isinstance(r.d, float)
    np.testing.assert_array_equal(F, np.hstack([r.p * np.eye(2), r.d * np.eye(2)]) + 0.0)
    assert (r.to_dict()["p"], r.to_dict()["d"]) == (r.p, r.d)
    assert r.parameters == {"p": r.p, "d": r.d}
    np.testing.assert_array_equal(r.channel_gains, [[r.p, r.d], [r.p, r.d]])


def test_pd2p_methods_agree(results):
    fp, nr, ip = (results[f"pd2p-{m}"] for m in ("fixed-point", "nlp-reduced", "nlp"))
    for r in (fp, nr, ip):
        assert (r.p, r.d) == (pytest.approx(-3.6959, abs=5e-5), pytest.approx(-4.3791, abs=5e-5))
    np.testing.assert_allclose([fp.p, fp.d], [nr.p, nr.d], rtol=1e-6)


@pytest.mark.parametrize("case", [i for i in IDS if i.startswith("lqrd") or "structure=decentralized" in i])
def test_lqrd_channel_gains_are_the_nonzero_entries(results, case):
    r = results[case]
    F = r.F
    cg = r.channel_gains
    assert cg.shape == (2, 2)
    for i in range(2):
        assert tuple(cg[i]) == (F[i, i], F[i, 2 + i])
    # Nothing else is nonzero: the channel gains are the whole gain.
    rest = F.copy()
    rest[[0, 1, 0, 1], [0, 1, 2, 3]] = 0.0
    assert not rest.any()
    assert sorted(F[F != 0].tolist()) == sorted(cg.ravel().tolist())
    assert r.to_dict()["channel_gains"] == cg.tolist()
    assert r.parameters == {"p1": cg[0, 0], "p2": cg[1, 0], "d1": cg[0, 1], "d2": cg[1, 1]}


def test_lqrd_fixed_point_gives_the_published_FD(results):
    np.testing.assert_allclose(results["lqrd-fixed-point"].channel_gains, [[-3.2271, -4.4479], [-4.7713, -4.2231]],
                               atol=5e-5)
    np.testing.assert_allclose(results["lqrd-fixed-point"].F, results["lqrd-nlp-reduced"].F, rtol=1e-6)


@pytest.mark.parametrize("case", ["lqrd-fixed-point", "pd2p-fixed-point", "pd2p-nlp-reduced",
                                  "structured-nlp-reduced-structure=full"])
def test_history_records_have_the_same_fields(results, case):
    r = results[case]
    names = [f.name for f in dataclasses.fields(IterationRecord)]
    assert names == ["iteration", "cost", "step", "abscissa", "stationarity"]
    assert len(r.history) >= 1 and all(type(h) is IterationRecord for h in r.history)
    assert [h.iteration for h in r.history] == list(range(1, len(r.history) + 1))
    assert all(list(h.to_dict()) == names for h in r.history)


@pytest.mark.parametrize("case", ["pd2p-nlp-reduced", "lqrd-nlp-reduced", "pd2p-nlp-reduced-criterion=lambda_max",
                                  "structured-nlp-reduced-structure=full"])
def test_newton_history_is_in_physical_cost_units(results, case):
    # The last Newton record is the returned point: its cost is the criterion's value.
    r = results[case]
    last = r.history[-1]
    assert last.cost == pytest.approx(r.cost, rel=1e-9)
    assert last.stationarity <= 1e-10 and math.isnan(last.step)
    assert all(h.cost >= last.cost * (1 - 1e-12) for h in r.history)  # a descent method


def test_fixed_point_history_costs(results):
    r = results["pd2p-fixed-point"]
    assert r.history[-1].cost == pytest.approx(r.cost_trace, rel=1e-6)
    assert math.isnan(r.history[0].step) and all(math.isnan(h.stationarity) for h in r.history)
    r = results["lqrd-fixed-point"]
    assert r.history[-1].cost == pytest.approx(r.cost_x0, rel=1e-6)


def test_non_stabilizing_fixed_point_is_not_optimal(acad):
    r = mancal.design(acad, "pd2p", method="fixed-point", init=F1, tol=1e-11)
    assert r.converged and not r.stabilizing and r.optimal is False and r.certificate is None
    assert r.p == pytest.approx(-3.8777, abs=5e-5) and r.cost == math.inf
    d = r.to_dict()
    assert list(d) == list(JSON_KEYS) and d["cost"] is None and d["stationarity"] is None


# --- converged and optimal: both reported, never one for the other ------------------------------

@pytest.mark.parametrize("method", ["nlp-reduced", "fixed-point"])
def test_loose_tol_converges_but_is_not_certified_optimal(acad, method):
    loose = mancal.design(acad, "pd2p", method=method, tol=0.5)
    tight = mancal.design(acad, "pd2p", method=method)
    assert loose.converged and loose.stabilizing and loose.optimal is False
    assert tight.converged and tight.optimal is True
    assert "NOT certified optimal" in loose.message and not loose.message.startswith("converged")
    assert loose.message.startswith(("stopping rule met", "NOT certified optimal"))
    assert loose.cost_trace > tight.cost_trace and loose.suboptimality > 1e-8 >= tight.suboptimality
    assert loose.global_check is not None and not loose.global_check.is_global
    d = loose.to_dict()
    assert d["converged"] is True and d["optimal"] is False


def test_suboptimality_predicts_the_newton_step(acad):
    # g' H^-1 g / (2 J) is the decrease a Newton step predicts; near the optimum it is the
    # actual relative decrease of the cost, computed here independently by a Lyapunov solve.
    r = mancal.design(acad, "pd2p", method="fixed-point", tol=1e-3)
    cert = r.certificate
    step = -np.linalg.solve(cert.hessian, cert.gradient)
    p, d = r.theta + step
    J_new = evaluate_gain(acad, np.hstack([p * np.eye(2), d * np.eye(2)])).cost_trace
    actual = (r.cost_trace - J_new) / r.cost_trace
    assert 1e-12 < r.suboptimality < 1e-3
    assert actual == pytest.approx(r.suboptimality, rel=0.05)


@pytest.mark.parametrize("tol", [1e9, 1.0, 0.0, -1.0, float("nan"), float("inf"), True, "1e-6"])
@pytest.mark.parametrize("law, method, kw", [("pd2p", "nlp-reduced", {}), ("pd2p", "fixed-point", {}),
                                             ("lqrd", "fixed-point", {"x0": X0}), ("structured", "nlp",
                                                                                 {"structure": "full"})])
def test_absurd_tol_is_refused_naming_tol(acad, tol, law, method, kw):
    with pytest.raises(ArgumentError, match=r"^tol must be a positive number below 1"):
        mancal.design(acad, law, method, tol=tol, **kw)


@pytest.mark.parametrize("call", [lambda s, t: pd2p(s, tol=t), lambda s, t: lqrd(s, X0, tol=t),
                                  lambda s, t: design_structured(s, "pd2p", tol=t)], ids=["pd2p", "lqrd", "nlp"])
def test_absurd_tol_is_refused_by_each_method(acad, call):
    for tol in (1e9, 1.0, 0.0, float("nan")):
        with pytest.raises(ArgumentError, match="tol must be a positive number below 1"):
            call(acad, tol)


@pytest.mark.parametrize("max_iter", [0, -3, 2.5, True, "10"])
def test_bad_max_iter_is_refused(acad, max_iter):
    with pytest.raises(ArgumentError, match="max_iter must be a positive integer"):
        mancal.design(acad, "pd2p", max_iter=max_iter)


def test_design_is_the_function_whatever_was_imported(acad):
    # The design algorithms live in mancal.laws, so importing one never rebinds mancal.design.
    import mancal.laws.structure  # noqa: F401
    from mancal.laws.dispatch import design

    assert mancal.design is design
    r = mancal.design(acad, "pd2p", "fixed-point")
    assert type(r) is Design and r.p == pytest.approx(-3.6959, abs=5e-5)
