"""Gain structures: presets, masks/labels/basis, files, projection, errors."""
import json

import numpy as np
import pytest

from mancal.laws.structure import (GainStructure, from_basis, from_labels, from_mask, load_structure, preset,
                              resolve_structure)


def test_pd2p_preset_is_pI_dI():
    s = preset("pd2p", 2, 4)
    assert s.k == 2 and s.parameter_names == ("p", "d")
    np.testing.assert_array_equal(s.gain([-4.0, -4.5]), np.hstack([-4.0 * np.eye(2), -4.5 * np.eye(2)]))


def test_decentralized_preset_is_the_pd_pattern_5_9():
    s = preset("decentralized", 4, 8)
    F = s.gain(np.arange(1.0, 9.0))
    expected = np.zeros((4, 8))
    for i in range(4):
        expected[i, i] = i + 1
        expected[i, 4 + i] = 4 + i + 1
    np.testing.assert_array_equal(F, expected)


def test_full_and_diagonal_blocks():
    assert preset("full", 2, 4).k == 8
    s = preset("diagonal-blocks", 4, 8)
    F = s.gain(np.ones(s.k))
    assert s.k == 16
    np.testing.assert_array_equal(F[:2, :2], 1.0)
    np.testing.assert_array_equal(F[:2, 2:4], 0.0)
    np.testing.assert_array_equal(F[2:, 6:], 1.0)
    assert preset("diagonal-blocks:1", 4, 8).k == 8


def test_labels_tie_entries_with_signs():
    s = from_labels([[1, 0, -2], [0, 1, 2]])
    assert s.k == 2
    np.testing.assert_array_equal(s.gain([3.0, 5.0]), [[3.0, 0.0, -5.0], [0.0, 3.0, 5.0]])


def test_basis_with_offset():
    E = np.zeros((1, 2, 2))
    E[0, 0, 1] = 1.0
    s = from_basis(E, offset=np.eye(2))
    np.testing.assert_array_equal(s.gain([2.0]), [[1.0, 2.0], [0.0, 1.0]])
    proj = s.project(np.array([[1.0, 7.0], [0.0, 1.0]]))
    assert proj.residual == pytest.approx(0.0, abs=1e-14)
    assert proj.theta[0] == pytest.approx(7.0)


def test_projection_is_least_squares():
    s = preset("pd2p", 2, 4)
    rng = np.random.default_rng(1)
    F = rng.standard_normal((2, 4))
    proj = s.project(F)
    # For [pI, dI] the least-squares p and d are the means of the two diagonals.
    assert proj.theta[0] == pytest.approx(np.mean(np.diag(F[:, :2])))
    assert proj.theta[1] == pytest.approx(np.mean(np.diag(F[:, 2:])))
    # Residual orthogonal to the structure, and projection idempotent.
    for E in s.basis:
        assert np.sum((F - proj.F) * E) == pytest.approx(0.0, abs=1e-13)
    assert proj.residual == pytest.approx(np.linalg.norm(F - proj.F))
    assert s.project(proj.F).residual == pytest.approx(0.0, abs=1e-13)
    assert s.contains(proj.F) and not s.contains(F)


@pytest.mark.parametrize("bad, match", [
    (lambda: from_mask(np.zeros((2, 4))), "no free entry"),
    (lambda: from_labels(np.zeros((2, 4))), "no free entry"),
    (lambda: from_mask([[1, 2], [0, 1]]), "only 0 and 1"),
    (lambda: from_mask([[1, np.nan]]), "finite"),
    (lambda: from_labels([[1.5, 0]]), "integers"),
    (lambda: from_basis(np.stack([np.eye(2), 2 * np.eye(2)])), "linearly dependent"),
    (lambda: preset("decentralized", 2, 5), "even n"),
    (lambda: preset("pd2p", 3, 4), "m = n/2"),
    (lambda: preset("nonsense", 2, 4), "unknown structure preset"),
    (lambda: preset("diagonal-blocks:3", 2, 4), "must divide"),
    (lambda: resolve_structure("pd2p", 2, 6), "m = n/2"),
    (lambda: resolve_structure(preset("pd2p", 2, 4), 4, 8), "the system needs 4x8"),
    (lambda: preset("pd2p", 2, 4).project(np.ones((2, 3))), "shape"),
    (lambda: preset("pd2p", 2, 4).gain([1.0]), "theta must have shape"),
])
def test_clear_errors(bad, match):
    with pytest.raises(ValueError, match=match):
        bad()


def test_files(tmp_path):
    mask = np.array([[1, 0, 1, 0], [0, 1, 0, 1]])
    np.save(tmp_path / "m.npy", mask)
    np.savetxt(tmp_path / "m.csv", mask, delimiter=",")
    (tmp_path / "m.json").write_text(json.dumps(mask.tolist()))
    for name in ("m.npy", "m.csv", "m.json"):
        s = load_structure(tmp_path / name)
        assert s.k == 4
        np.testing.assert_array_equal(s.gain([1, 2, 3, 4]), [[1, 0, 2, 0], [0, 3, 0, 4]])
    labels = [[1, 0, 2, 0], [0, 1, 0, 2]]
    (tmp_path / "l.json").write_text(json.dumps({"labels": labels, "parameters": ["p", "d"]}))
    s = load_structure(tmp_path / "l.json")
    assert s.parameter_names == ("p", "d")
    np.testing.assert_array_equal(s.gain([-4, -4.5]), preset("pd2p", 2, 4).gain([-4, -4.5]))
    # A one-parameter labels matrix needs the explicit key (a bare 0/1 matrix is a mask).
    (tmp_path / "one.json").write_text(json.dumps({"labels": mask.tolist()}))
    assert load_structure(tmp_path / "one.json").k == 1
    (tmp_path / "b.json").write_text(json.dumps({"basis": [np.eye(2).tolist()], "offset": np.ones((2, 2)).tolist()}))
    np.testing.assert_array_equal(load_structure(tmp_path / "b.json").gain([2.0]), [[3, 1], [1, 3]])
    assert resolve_structure(str(tmp_path / "m.csv"), 2, 4).k == 4
    with pytest.raises(ValueError, match="does not exist"):
        load_structure(tmp_path / "missing.json")
    (tmp_path / "x.txt").write_text("1")
    with pytest.raises(ValueError, match="unknown format"):
        load_structure(tmp_path / "x.txt")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read"):
        load_structure(tmp_path / "bad.json")
    (tmp_path / "two.json").write_text(json.dumps({"mask": mask.tolist(), "labels": labels}))
    with pytest.raises(ValueError, match="exactly one"):
        load_structure(tmp_path / "two.json")


def test_structure_is_frozen_and_validated():
    s = preset("pd2p", 2, 4)
    with pytest.raises(Exception):
        s.name = "x"
    with pytest.raises(ValueError, match="zero"):
        GainStructure("z", np.zeros((1, 2, 2)), None)
