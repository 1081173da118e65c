"""Claims files: reading and validating them (the format is :mod:`mancal.derive.claims`'s).

A claims file is TOML with ``kind = "claims"``; :func:`load_claims` reads one (a path, or a
shipped name), :func:`parse_claims` validates a parsed document. Formulas stay text here: they
are parsed against a system's names when checked (:func:`mancal.derive.formula.parse_formula`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import mancal.model.topology as _model_topology
from mancal.errors import ParameterError
from mancal.model.tomlfile import check_keys, number, read_toml, resolve_file

__all__ = ["Claim", "Claims", "load_claims", "parse_claims", "shipped_claims", "claims_path", "split_quantity",
           "CLAIMS_DIR", "QUANTITIES", "MACHINE_QUANTITIES"]

#: Folder of the shipped claims files (``mancal/model/data/claims/*.toml``).
CLAIMS_DIR = Path(_model_topology.__file__).parent / "data" / "claims"

#: The quantities a claim can be about (see :mod:`mancal.derive.claims`); the last two are a
#: machine's state-space matrices.
QUANTITIES = ("stiffness", "current_gain", "bias_force", "inductance", "flux_density", "force",
              "A", "B")
MACHINE_QUANTITIES = ("A", "B")


@dataclass(frozen=True)
class Claim:
    """One printed formula for one derived quantity.

    Attributes
    ----------
    name : str
    quantity : str
        As written (``"stiffness[x, x]"``).
    formula : str
        As written.
    order : int or None
        1 for a claim made only to first order.
    points : tuple of dict
        Stated sample points, name -> value (str of an exact number or expression).
    note : str
    key : str
        Where it is in its file (``claims[2]``), for messages.
    """

    name: str
    quantity: str
    formula: str
    order: int | None = None
    points: tuple[dict[str, str], ...] = ()
    note: str = ""
    key: str = ""


@dataclass(frozen=True)
class Claims:
    """A parsed claims file.

    Attributes
    ----------
    source : str
        The file as given (messages start with it).
    claims : tuple of Claim
    system : str or None
        The default system (``system = ...``), resolved against the file's folder when it is a
        relative path.
    description : str
    define, assume : dict
        Name -> expression string, in file order.
    seed : int
    """

    source: str
    claims: tuple[Claim, ...]
    system: str | None = None
    description: str = ""
    define: dict[str, str] = field(default_factory=dict)
    assume: dict[str, str] = field(default_factory=dict)
    seed: int = 0



def shipped_claims() -> list[str]:
    """Names of the shipped claims files.

    Examples
    --------
    >>> "eight_pole" in shipped_claims()
    True
    """
    return sorted(p.stem for p in CLAIMS_DIR.glob("*.toml"))


def claims_path(name: str) -> Path:
    """Path of a shipped claims file by name.

    Raises
    ------
    ParameterError
        No shipped claims file has that name (the message lists them).

    Examples
    --------
    >>> claims_path("eight_pole").name
    'eight_pole.toml'
    """
    path = CLAIMS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ParameterError(f"no shipped claims file {name!r}; shipped: {', '.join(shipped_claims())} "
                             "(or give a path to a .toml file)")
    return path


def load_claims(given: str | Path) -> Claims:
    """Read and validate a claims file (a path, or a shipped name such as ``"eight_pole"``).

    Returns
    -------
    Claims

    Raises
    ------
    ParameterError
        The file is missing, unreadable or invalid; the message starts with the file and
        names the key (``claims[1].quantity``).

    Examples
    --------
    >>> c = load_claims("eight_pole")
    >>> c.system, len(c.claims) > 4
    ('eight_pole', True)
    """
    path, shown = resolve_file(given, "claims file", claims_path)
    data = read_toml(path, shown, "claims file")
    claims = parse_claims(data, shown)
    if claims.system is not None and _looks_like_path(claims.system):
        # A relative system path is relative to the claims file, not to the working directory.
        sys_path = Path(claims.system)
        if not sys_path.is_absolute():
            sys_path = path.parent / sys_path
        claims = Claims(claims.source, claims.claims, str(sys_path), claims.description,
                        claims.define, claims.assume, claims.seed)
    return claims


def _looks_like_path(text: str) -> bool:
    return text.endswith(".toml") or "/" in text or "\\" in text


def _text(value: Any, key: str, source: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f"{source}: {key} must be a non-empty string, got {value!r}")
    return value.strip()


def _exact_text(value: Any, key: str, source: str) -> str:
    """A number or an expression string, kept as text (parsed later against the names)."""
    if isinstance(value, str):
        return _text(value, key, source)
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return repr(number(value, key, source))


def parse_claims(data: Mapping[str, Any], source: str) -> Claims:
    """Validate a parsed claims document (the format: :mod:`mancal.derive.claims`).

    Parameters
    ----------
    data : mapping
        The TOML document.
    source : str
        The file's name, for messages.

    Returns
    -------
    Claims

    Raises
    ------
    ParameterError
        An unknown or missing key, a wrong type, a malformed quantity or order; the message
        starts with ``source`` and names the key. Formulas are parsed by :func:`check_claims`,
        which knows the topology's names.

    Examples
    --------
    >>> c = parse_claims({"kind": "claims", "claims": [
    ...     {"name": "L", "quantity": "inductance[0, 0]", "formula": "2*mu0*N^2*A/h"}]}, "f.toml")
    >>> c.claims[0].key, c.claims[0].order
    ('claims[0]', None)
    >>> try:
    ...     parse_claims({"kind": "claims", "claims": [{"name": "L", "quantity": "speed[0]",
    ...                   "formula": "1"}]}, "f.toml")
    ... except ParameterError as exc:
    ...     print(str(exc).split("; ")[0])
    f.toml: claims[0].quantity: unknown quantity 'speed'
    """
    check_keys(data, {"kind", "system", "description", "seed", "define", "assume", "claims"}, "", source)
    if data.get("kind") != "claims":
        raise ParameterError(f"{source}: kind must be \"claims\", got {data.get('kind')!r}")
    system = None if "system" not in data else _text(data["system"], "system", source)
    description = "" if "description" not in data else _text(data["description"], "description", source)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"{source}: seed must be a non-negative integer, got {seed!r}")
    tables: dict[str, dict[str, str]] = {}
    for tname in ("define", "assume"):
        raw = data.get(tname, {})
        if not isinstance(raw, Mapping):
            raise ParameterError(f"{source}: {tname} must be a table")
        tables[tname] = {}
        for k, v in raw.items():
            if not k.isidentifier():
                raise ParameterError(f"{source}: {tname}.{k}: not a valid name (letters, digits, _)")
            tables[tname][k] = _exact_text(v, f"{tname}.{k}", source)
    raw_claims = data.get("claims")
    if not isinstance(raw_claims, list) or not raw_claims:
        raise ParameterError(f"{source}: claims must be a non-empty array of tables ([[claims]])")
    claims = []
    names: set[str] = set()
    for n, c in enumerate(raw_claims):
        key = f"claims[{n}]"
        if not isinstance(c, Mapping):
            raise ParameterError(f"{source}: {key} must be a table")
        check_keys(c, {"name", "quantity", "formula", "order", "points", "note"}, f"{key}.", source)
        for req in ("name", "quantity", "formula"):
            if req not in c:
                raise ParameterError(f"{source}: {key}: missing key {key}.{req}")
        name = _text(c["name"], f"{key}.name", source)
        if name in names:
            raise ParameterError(f"{source}: {key}.name: {name!r} is used by an earlier claim")
        names.add(name)
        quantity = _text(c["quantity"], f"{key}.quantity", source)
        split_quantity(quantity, f"{key}.quantity", source)
        formula = _text(c["formula"], f"{key}.formula", source)
        order = c.get("order")
        if order is not None and (isinstance(order, bool) or order != 1):
            raise ParameterError(f"{source}: {key}.order must be 1 (a first-order claim), got {order!r}")
        points_raw = c.get("points", [])
        if not isinstance(points_raw, list):
            raise ParameterError(f"{source}: {key}.points must be an array of tables")
        points = []
        for j, pt in enumerate(points_raw):
            if not isinstance(pt, Mapping) or not pt:
                raise ParameterError(f"{source}: {key}.points[{j}] must be a non-empty table name = value")
            points.append({k: _exact_text(v, f"{key}.points[{j}].{k}", source) for k, v in pt.items()})
        note = "" if "note" not in c else _text(c["note"], f"{key}.note", source)
        claims.append(Claim(name, quantity, formula, 1 if order == 1 else None, tuple(points), note, key))
    return Claims(source, tuple(claims), system, description, tables["define"], tables["assume"], seed)


_QUANTITY_RE = re.compile(r"^\s*([A-Za-z_]+)\s*\[\s*([^\]]*)\]\s*$")


def split_quantity(text: str, key: str, source: str) -> tuple[str, tuple[str, ...]]:
    """A claim's ``quantity`` as its name and index tokens (not yet resolved against a system).

    Raises
    ------
    ParameterError
        Not of the form ``name[index, ...]``, an unknown quantity, or the wrong number of
        indices; the message starts with ``source`` and names ``key``.

    Examples
    --------
    >>> split_quantity("current_gain[x, u_x]", "claims[0].quantity", "f.toml")
    ('current_gain', ('x', 'u_x'))
    """
    m = _QUANTITY_RE.match(text)
    if not m:
        raise ParameterError(f"{source}: {key}: {text!r} is not of the form name[index, ...] "
                             "(e.g. stiffness[x, x], current_gain[y, u_y], flux_density[3], A[4, 0])")
    name = m.group(1)
    if name not in QUANTITIES:
        raise ParameterError(f"{source}: {key}: unknown quantity {name!r}; known: {', '.join(QUANTITIES)}")
    idx = tuple(s.strip() for s in m.group(2).split(","))
    want = 1 if name in ("bias_force", "flux_density", "force") else 2
    if len(idx) != want or not all(idx):
        raise ParameterError(f"{source}: {key}: {name} takes {want} index{'es' if want == 2 else ''}, "
                             f"got {text!r}")
    return name, idx

