"""Linearly parametrized feedback gains ``F(theta) = F0 + sum_k theta_k E_k``.

A :class:`GainStructure` says which gains a structured design may use. It is built from

* a 0/1 *mask* (:func:`from_mask`): every 1 is a free entry with its own parameter;
* an integer *labels* matrix (:func:`from_labels`): 0 is a fixed zero, ``k`` (or ``-k``) puts
  ``+theta_k`` (or ``-theta_k``) in that entry, so that entries can be tied, e.g. ``[pI, dI]``;
* explicit basis matrices (:func:`from_basis`), optionally with a fixed offset ``F0``;
* a preset name (:func:`preset`): ``full``, ``decentralized`` (the PD pattern of [5.9]:
  ``F[i, i] = p_i``, ``F[i, p+i] = d_i``), ``pd2p`` (``[p I, d I]``) and ``diagonal-blocks``
  (block-diagonal position and velocity gains, blocks of two channels by default);
* a file (:func:`load_structure`): JSON, ``.npy`` or ``.csv``.

:meth:`GainStructure.project` maps any gain onto the structure by least squares and reports
the residual, so that an initial gain from elsewhere (e.g. the full LQR gain) can start a
structured design.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from mancal.errors import ArgumentError
from mancal.linalg.second_order import positions_for_inputs

__all__ = [
    "GainStructure",
    "Projection",
    "PRESETS",
    "from_mask",
    "from_labels",
    "from_basis",
    "preset",
    "load_structure",
    "resolve_structure",
]

PRESETS = ("full", "decentralized", "pd2p", "diagonal-blocks")


@dataclass(frozen=True)
class Projection:
    """Least-squares projection of a gain onto a structure.

    Attributes
    ----------
    theta : ndarray, shape (k,)
        Parameters of the nearest structured gain.
    F : ndarray, shape (m, n)
        The nearest structured gain ``F(theta)``.
    residual : float
        Frobenius norm of ``F_given - F(theta)``; zero when the gain already has the structure.
    relative_residual : float
        ``residual / ||F_given||`` (``residual`` itself when the given gain is zero).
    """

    theta: np.ndarray
    F: np.ndarray
    residual: float
    relative_residual: float


@dataclass(frozen=True)
class GainStructure:
    """Affine gain set ``F(theta) = offset + sum_k theta[k] basis[k]``.

    Attributes
    ----------
    name : str
        Preset name, file name or a short description.
    basis : ndarray, shape (k, m, n)
        Linearly independent basis matrices ``E_k``.
    offset : ndarray, shape (m, n)
        Fixed part ``F0`` (zero for masks, labels and presets).
    parameter_names : tuple of str
        One name per parameter (``p``, ``d`` for ``pd2p``; ``F[i,j]`` for masks).
    """

    name: str
    basis: np.ndarray = field(repr=False)
    offset: np.ndarray | None = field(repr=False)
    parameter_names: tuple[str, ...] = ()

    def __post_init__(self):
        basis = np.asarray(self.basis, dtype=float)
        if basis.ndim != 3:
            raise ArgumentError(f"structure {self.name!r}: basis must have shape (k, m, n), got {basis.shape}")
        k, m, n = basis.shape
        if k == 0:
            raise ArgumentError(f"structure {self.name!r} has no free entry (no parameter to design)")
        offset = np.zeros((m, n)) if self.offset is None else np.asarray(self.offset, dtype=float)
        if offset.shape != (m, n):
            raise ArgumentError(f"structure {self.name!r}: offset must have shape {(m, n)}, got {offset.shape}")
        if not (np.all(np.isfinite(basis)) and np.all(np.isfinite(offset))):
            raise ArgumentError(f"structure {self.name!r}: basis and offset must be finite")
        flat = basis.reshape(k, m * n)
        if np.any(np.linalg.norm(flat, axis=1) == 0):
            bad = int(np.flatnonzero(np.linalg.norm(flat, axis=1) == 0)[0])
            raise ArgumentError(f"structure {self.name!r}: basis matrix {bad} is zero")
        if np.linalg.matrix_rank(flat) < k:
            raise ArgumentError(f"structure {self.name!r}: the {k} basis matrices are linearly dependent")
        names = tuple(self.parameter_names) or tuple(f"theta{i + 1}" for i in range(k))
        if len(names) != k:
            raise ArgumentError(f"structure {self.name!r}: {len(names)} parameter names for {k} parameters")
        object.__setattr__(self, "basis", basis)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "parameter_names", names)

    @property
    def k(self) -> int:
        """Number of parameters."""
        return self.basis.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(m, n)`` of the gains."""
        return self.basis.shape[1], self.basis.shape[2]

    def gain(self, theta: Sequence[float]) -> np.ndarray:
        """The gain ``F(theta)``, shape (m, n)."""
        th = np.asarray(theta, dtype=float)
        if th.shape != (self.k,):
            raise ArgumentError(f"theta must have shape ({self.k},) for structure {self.name!r}, got {th.shape}")
        return self.offset + np.tensordot(th, self.basis, axes=1)

    def check_shape(self, m: int, n: int) -> None:
        """Raise ValueError unless the gains are ``m x n`` (inputs x states)."""
        if self.shape != (m, n):
            raise ArgumentError(
                f"structure {self.name!r} gives {self.shape[0]}x{self.shape[1]} gains, "
                f"but the system needs {m}x{n} (inputs x states)"
            )

    def project(self, F: np.ndarray) -> Projection:
        """Least-squares projection of ``F`` onto the structure.

        Parameters
        ----------
        F : array_like, shape (m, n)

        Returns
        -------
        Projection
        """
        F = np.asarray(F, dtype=float)
        if F.shape != self.shape:
            raise ArgumentError(f"gain must have shape {self.shape} for structure {self.name!r}, got {F.shape}")
        if not np.all(np.isfinite(F)):
            raise ArgumentError("gain to project must be finite")
        flat = self.basis.reshape(self.k, -1).T
        theta = np.linalg.lstsq(flat, (F - self.offset).ravel(), rcond=None)[0]
        Fs = self.gain(theta)
        res = float(np.linalg.norm(F - Fs))
        normF = float(np.linalg.norm(F))
        return Projection(theta=theta, F=Fs, residual=res, relative_residual=res / normF if normF > 0 else res)

    def contains(self, F: np.ndarray, rtol: float = 1e-12) -> bool:
        """True when ``F`` lies in the structure up to ``rtol`` (relative Frobenius residual)."""
        return self.project(F).relative_residual <= rtol

    def to_dict(self) -> dict:
        """JSON-ready description (name, parameter names, basis and offset)."""
        return {
            "name": self.name,
            "parameters": list(self.parameter_names),
            "basis": self.basis.tolist(),
            "offset": np.asarray(self.offset).tolist(),
        }


def _finite_matrix(values, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(f"{what} must be a numeric matrix") from None
    if arr.ndim != 2:
        raise ArgumentError(f"{what} must be a 2-D matrix, got {arr.ndim} dimension(s)")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{what} must be finite")
    return arr


def from_mask(mask, name: str = "mask") -> GainStructure:
    """Every nonzero (must be 1) entry of ``mask`` is a free gain with its own parameter.

    Parameters
    ----------
    mask : array_like, shape (m, n)
        0/1 matrix; parameters are numbered row by row.
    name : str
        The structure's name (in messages and in :attr:`GainStructure.name`).

    Returns
    -------
    GainStructure
        One parameter ``F[i,j]`` per entry 1, a basis of shape (k, m, n), no offset.

    Raises
    ------
    ArgumentError
        Not a finite 2-D matrix, an entry other than 0 and 1, or no entry 1.

    Examples
    --------
    >>> from_mask([[1, 0, 1, 0], [0, 1, 0, 1]]).parameter_names
    ('F[0,0]', 'F[0,2]', 'F[1,1]', 'F[1,3]')
    """
    mask = _finite_matrix(mask, f"structure {name!r} mask")
    if not np.all((mask == 0) | (mask == 1)):
        raise ArgumentError(f"structure {name!r}: a mask must contain only 0 and 1 (use labels to tie entries)")
    idx = np.argwhere(mask == 1)
    if idx.size == 0:
        raise ArgumentError(f"structure {name!r} has no free entry (the mask is all zero)")
    basis = np.zeros((len(idx),) + mask.shape)
    for k, (i, j) in enumerate(idx):
        basis[k, i, j] = 1.0
    return GainStructure(name, basis, None, tuple(f"F[{i},{j}]" for i, j in idx))


def from_labels(labels, name: str = "labels", parameter_names: Sequence[str] | None = None) -> GainStructure:
    """Tied entries: 0 is a fixed zero; ``k`` / ``-k`` put ``+theta_k`` / ``-theta_k`` there.

    The distinct absolute labels, in increasing order, become the parameters (gaps allowed).

    Parameters
    ----------
    labels : array_like of int, shape (m, n)
        The label of each gain entry.
    name : str
        The structure's name (in messages and in :attr:`GainStructure.name`).
    parameter_names : sequence of str, optional
        One per distinct label, in increasing label order.

    Returns
    -------
    GainStructure
        One parameter per distinct absolute label (default names ``theta<label>``), a basis of
        shape (k, m, n) with entries 0 and +-1, no offset.

    Raises
    ------
    ArgumentError
        Not a finite 2-D integer matrix, or every label 0.

    Examples
    --------
    The PD2p structure ``F = [p I, d I]`` by labels:

    >>> s = from_labels([[1, 0, 2, 0], [0, 1, 0, 2]], parameter_names=("p", "d"))
    >>> s.parameter_names, s.gain([-4.0, -4.5]).tolist()
    (('p', 'd'), [[-4.0, 0.0, -4.5, 0.0], [0.0, -4.0, 0.0, -4.5]])
    """
    lab = _finite_matrix(labels, f"structure {name!r} labels")
    if not np.all(lab == np.round(lab)):
        raise ArgumentError(f"structure {name!r}: labels must be integers (0 = fixed zero, k = parameter k)")
    lab = lab.astype(int)
    keys = np.unique(np.abs(lab[lab != 0]))
    if keys.size == 0:
        raise ArgumentError(f"structure {name!r} has no free entry (all labels are 0)")
    basis = np.stack([np.sign(lab) * (np.abs(lab) == key) for key in keys]).astype(float)
    names = tuple(parameter_names) if parameter_names is not None else tuple(f"theta{key}" for key in keys)
    return GainStructure(name, basis, None, names)


def from_basis(basis, offset=None, name: str = "basis", parameter_names: Sequence[str] | None = None) -> GainStructure:
    """Explicit basis matrices ``E_k`` (shape (k, m, n)) and optional offset ``F0`` (m, n).

    The gain is ``F = F0 + sum_k theta_k E_k``.

    Parameters
    ----------
    basis : array_like, shape (k, m, n) or (m, n)
        The basis matrices (a single matrix is one parameter).
    offset : array_like, shape (m, n), optional
        The fixed part ``F0`` (input units per state unit); default zero.
    name : str
        The structure's name (in messages and in :attr:`GainStructure.name`).
    parameter_names : sequence of str, optional
        One per basis matrix; default ``theta1, theta2, ...``.

    Returns
    -------
    GainStructure
        The structure of ``F = F0 + sum_k theta_k E_k``.

    Raises
    ------
    ArgumentError
        A non-numeric basis; shapes or names that do not fit (:class:`GainStructure`).

    Examples
    --------
    >>> import numpy as np
    >>> E = np.stack([np.hstack([np.eye(2), np.zeros((2, 2))]), np.hstack([np.zeros((2, 2)), np.eye(2)])])
    >>> s = from_basis(E, parameter_names=("p", "d"))
    >>> s.parameter_names, s.gain([-4.0, -4.5])[0].tolist()
    (('p', 'd'), [-4.0, 0.0, -4.5, 0.0])
    """
    try:
        arr = np.asarray(basis, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(f"structure {name!r}: basis must be numeric, shape (k, m, n)") from None
    if arr.ndim == 2:
        arr = arr[None]
    return GainStructure(name, arr, offset, tuple(parameter_names) if parameter_names else ())


def _second_order_split(m: int, n: int, name: str) -> int:
    # The one second-order split of the package (positions then velocities, one input each).
    return positions_for_inputs(n, m, what=f"structure {name!r}")


def preset(name: str, m: int, n: int, block_size: int = 2) -> GainStructure:
    """A shipped structure for ``m`` inputs and ``n`` states.

    Parameters
    ----------
    name : {"full", "decentralized", "pd2p", "diagonal-blocks"}
        ``diagonal-blocks`` accepts a block size suffix, e.g. ``diagonal-blocks:2``.
    m, n : int
        Inputs and states. All presets but ``full`` need ``x = [q; q']`` with ``m = n/2``.
    block_size : int
        Channels per block of ``diagonal-blocks`` (must divide ``m``); for the prototype the
        sensor order ``[x_a, x_b, y_a, y_b]`` makes blocks of two the x-plane / y-plane split.

    Returns
    -------
    GainStructure
        Gains of shape (m, n): ``full`` has ``m n`` parameters ``F[i,j]``; ``decentralized``
        ``2m`` (``p1..pm`` on ``F[i, i]``, ``d1..dm`` on ``F[i, m+i]``); ``pd2p`` two (``p``,
        ``d``: ``F = [p I, d I]``); ``diagonal-blocks`` ``2 m b`` (one per entry of the
        position and velocity blocks).

    Raises
    ------
    ArgumentError
        Unknown name, a bad block size, or a preset that needs ``n = 2m`` used otherwise.

    Examples
    --------
    >>> from mancal import preset
    >>> s = preset("pd2p", 2, 4)
    >>> s.parameter_names, s.gain([-4.0, -4.5]).tolist()
    (('p', 'd'), [[-4.0, 0.0, -4.5, 0.0], [0.0, -4.0, 0.0, -4.5]])
    >>> preset("decentralized", 2, 4).parameter_names
    ('p1', 'p2', 'd1', 'd2')
    >>> preset("diagonal-blocks:2", 4, 8).k
    16
    """
    key = name.strip().lower()
    if key.startswith("diagonal-blocks:"):
        try:
            block_size = int(key.split(":", 1)[1])
        except ValueError:
            raise ArgumentError(f"structure {name!r}: block size after ':' must be an integer") from None
        key = "diagonal-blocks"
    if key == "full":
        s = from_mask(np.ones((m, n)), name="full")
        return s
    if key == "decentralized":
        p = _second_order_split(m, n, key)
        lab = np.zeros((m, n), dtype=int)
        for i in range(p):
            lab[i, i] = i + 1
            lab[i, p + i] = p + i + 1
        names = [f"p{i + 1}" for i in range(p)] + [f"d{i + 1}" for i in range(p)]
        return from_labels(lab, name="decentralized", parameter_names=names)
    if key == "pd2p":
        p = _second_order_split(m, n, key)
        lab = np.hstack([np.eye(p, dtype=int), 2 * np.eye(p, dtype=int)])
        return from_labels(lab, name="pd2p", parameter_names=("p", "d"))
    if key == "diagonal-blocks":
        p = _second_order_split(m, n, key)
        if block_size < 1 or p % block_size:
            raise ArgumentError(f"structure 'diagonal-blocks': block size {block_size} must divide m = {p}")
        mask = np.zeros((m, n))
        for b0 in range(0, p, block_size):
            blk = slice(b0, b0 + block_size)
            mask[blk, blk] = 1.0
            mask[blk, p + b0:p + b0 + block_size] = 1.0
        s = from_mask(mask, name=f"diagonal-blocks:{block_size}")
        return s
    raise ArgumentError(f"unknown structure preset {name!r}; choose one of {', '.join(PRESETS)} or give a file")


def _from_matrix(arr: np.ndarray, name: str) -> GainStructure:
    # A bare matrix with only 0/1 is a mask; any other integer matrix is a labels matrix.
    if arr.ndim == 3:
        return from_basis(arr, name=name)
    if arr.ndim != 2:
        raise ArgumentError(f"structure file {name!r}: expected a 2-D mask/labels matrix or a 3-D basis")
    if np.all((arr == 0) | (arr == 1)):
        return from_mask(arr, name=name)
    return from_labels(arr, name=name)


def load_structure(path: str | Path) -> GainStructure:
    """Read a structure from JSON, ``.npy`` or ``.csv``.

    A bare 2-D matrix containing only 0 and 1 is a mask (one parameter per 1); any other
    integer matrix is a labels matrix. A 3-D ``.npy`` array is a basis. JSON may also be an
    object with exactly one of ``"mask"``, ``"labels"`` or ``"basis"`` (then optional
    ``"offset"``) and optional ``"parameters"`` (names), which removes the ambiguity of a
    one-parameter labels matrix.

    Parameters
    ----------
    path : str or Path
        The structure file (``.json``, ``.npy`` or ``.csv``); its file name becomes the
        structure's name.

    Returns
    -------
    GainStructure
        The mask, labels or basis structure the file holds.

    Raises
    ------
    ArgumentError
        A missing file, an unknown suffix, unreadable content, or a JSON object without
        exactly one of ``mask``, ``labels`` and ``basis``.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "pd.json"
    ...     _ = path.write_text(json.dumps({"labels": [[1, 0, 2, 0], [0, 1, 0, 2]], "parameters": ["p", "d"]}))
    ...     s = load_structure(path)
    >>> s.name, s.parameter_names
    ('pd.json', ('p', 'd'))
    """
    path = Path(path)
    name = path.name
    if not path.is_file():
        raise ArgumentError(f"structure file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return _from_matrix(np.load(path, allow_pickle=False), name)
        if suffix == ".csv":
            return _from_matrix(np.loadtxt(path, delimiter=",", ndmin=2), name)
        if suffix == ".json":
            data = json.loads(path.read_text())
        else:
            raise ArgumentError(f"structure file {name!r}: unknown format {suffix!r} (use .json, .npy or .csv)")
    except ArgumentError:
        raise
    except (OSError, ValueError) as exc:  # ValueError: np.loadtxt on non-numeric text, bad JSON
        raise ArgumentError(f"structure file {name!r} cannot be read: {exc}") from None
    if isinstance(data, list):
        try:
            arr = np.asarray(data, dtype=float)
        except (TypeError, ValueError):
            raise ArgumentError(f"structure file {name!r}: a ragged or non-numeric matrix") from None
        return _from_matrix(arr, name)
    if not isinstance(data, dict):
        raise ArgumentError(f"structure file {name!r}: expected a matrix or an object with mask/labels/basis")
    kinds = [k for k in ("mask", "labels", "basis") if k in data]
    if len(kinds) != 1:
        raise ArgumentError(f"structure file {name!r}: give exactly one of 'mask', 'labels', 'basis', found {kinds}")
    names = data.get("parameters")
    if kinds[0] == "mask":
        s = from_mask(data["mask"], name=name)
        if names is not None:
            s = GainStructure(name, s.basis, s.offset, tuple(names))
        return s
    if kinds[0] == "labels":
        return from_labels(data["labels"], name=name, parameter_names=names)
    return from_basis(data["basis"], data.get("offset"), name=name, parameter_names=names)


def resolve_structure(spec: "str | Path | GainStructure", m: int, n: int) -> GainStructure:
    """A structure from a preset name, a file, or a :class:`GainStructure`, checked for ``m x n``.

    Parameters
    ----------
    spec : str, Path or GainStructure
        A preset name (:func:`preset`, ``diagonal-blocks:b`` included), a ``.json``, ``.npy``
        or ``.csv`` file (:func:`load_structure`) or a structure.
    m, n : int
        Numbers of inputs and states the gain must have.

    Returns
    -------
    GainStructure
        The structure, its gains of shape (m, n).

    Raises
    ------
    ArgumentError
        An unknown name or file type, or a structure of another shape.

    Examples
    --------
    >>> s = resolve_structure("pd2p", 2, 4)
    >>> s.name, s.parameter_names
    ('pd2p', ('p', 'd'))
    """
    if isinstance(spec, GainStructure):
        s = spec
    else:
        text = str(spec)
        key = text.strip().lower()
        if key in PRESETS or key.startswith("diagonal-blocks:"):
            s = preset(key, m, n)
        elif Path(text).suffix.lower() in (".json", ".npy", ".csv"):
            s = load_structure(text)
        else:
            raise ArgumentError(f"unknown structure {text!r}: choose one of {', '.join(PRESETS)} "
                                "or a .json/.npy/.csv file")
    s.check_shape(m, n)
    return s
