"""The ``[[controller.blocks]]`` tables of a controller spec (``form = "blocks"``), the block
structure they name on a system's channels, the structure a controller file records, and a
block's transfer function.

Each table is one block (:class:`mancal.loop.blocks.Block`)::

    [[controller.blocks]]
    kind = "notch"                 # gain, integrator, derivative, leadlag, lowpass, lowpass2,
                                   # notch, statespace
    name = "ripple"                # label in parameter names (default the kind)
    f_hz = 240.0                   # the kind's parameters (statespace: A, B, C, D arrays)
    zeta_z = 0.05
    zeta_p = 0.5
    free = ["zeta_z", "zeta_p"]    # design parameters (default none: a fixed block)
    bounds = { zeta_z = [1e-3, 1.0] }   # box bounds of free parameters, in their units
    parallel = "pd"                # blocks with one label are summed into one stage
    mimo = false                   # a statespace block from every sensor to every input

Errors name the file and the key (``controller.blocks[2].zeta_z``). A block structure takes
the criterion, its blocks' bounds, ellipsoid output limits, the sampled loop's trajectory limits
(currents, gaps: exact second derivatives of the map), sensitivity zones and limits on the
nonlinear model; limits on the time-periodic (LTP) model, trajectory limits of a continuous loop
and ``[constraints.bounds]`` are refused with a message naming them.

Examples
--------
>>> from mancal.loop.block_spec import parse_blocks
>>> [b.kind for b in parse_blocks([{"kind": "gain", "k": -1.0, "free": ["k"]}], "f.toml")]
['gain']
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np

from mancal.errors import ParameterError
from mancal.loop.blocks import KINDS, Block, BlockStructure, block_structure, check_block
from mancal.model.tomlfile import boolean, check_keys, choice, numbers, string

__all__ = ["parse_blocks", "channel_names", "spec_block_structure", "structure_from_dict", "block_transfer"]

_COMMON = {"kind", "name", "parallel", "free", "bounds", "mimo"}


def _block(item: Any, where: str, src: str) -> Block:
    if not isinstance(item, Mapping):
        raise ParameterError(f"{src}: {where} must be a table")
    kind = choice(item.get("kind"), f"{where}.kind", src, tuple(KINDS))
    params = {"A", "B", "C", "D"} if kind == "statespace" else {nm for nm, _, _ in KINDS[kind]}
    check_keys(item, _COMMON | params, f"{where}.", src)
    free = item.get("free", [])
    if not isinstance(free, list) or not all(isinstance(f, str) for f in free):
        raise ParameterError(f"{src}: {where}.free must be a list of parameter names, got {free!r}")
    bounds_in = item.get("bounds", {})
    if not isinstance(bounds_in, Mapping):
        raise ParameterError(f"{src}: {where}.bounds must be a table {{name = [lo, hi]}}")
    bounds = {k: numbers(v, f"{where}.bounds.{k}", src, 2) for k, v in bounds_in.items()}
    name = string(item.get("name", ""), f"{where}.name", src)
    if name and not name.replace("_", "").isalnum():
        raise ParameterError(f"{src}: {where}.name must be letters, digits and _, got {name!r}")
    values = {k: item[k] for k in params if k in item}
    try:
        return Block(kind=kind, values=values, free=tuple(free), name=name,
                     parallel=string(item.get("parallel", ""), f"{where}.parallel", src), bounds=bounds,
                     mimo=boolean(item.get("mimo", False), f"{where}.mimo", src))
    except ParameterError as exc:
        raise ParameterError(f"{src}: {where}: {exc}") from None


def parse_blocks(items: Any, src: str) -> tuple[Block, ...]:
    """The blocks of ``controller.blocks`` (a TOML array of tables), checked.

    Parameters
    ----------
    items : list of mappings
        The parsed ``[[controller.blocks]]`` tables.
    src : str
        The file, first in every message.

    Returns
    -------
    tuple of Block

    Raises
    ------
    ParameterError
        Not a list of tables, an unknown kind or key, a bad value (named).

    Examples
    --------
    >>> from mancal.loop.block_spec import parse_blocks
    >>> try:
    ...     parse_blocks([{"kind": "notch", "f_hz": 240.0, "zeta_z": 0.1, "zeta_p": -0.5}], "f.toml")
    ... except Exception as exc:
    ...     print(exc)
    f.toml: controller.blocks[0]: block notch: zeta_p must be finite and > 0 (a proper, stable block), got -0.5
    """
    if not isinstance(items, list) or not items:
        raise ParameterError(f"{src}: controller.blocks must be a non-empty array of tables ([[controller.blocks]])")
    blocks = tuple(_block(it, f"controller.blocks[{k}]", src) for k, it in enumerate(items))
    for k, blk in enumerate(blocks):
        try:
            check_block(blk)
        except ParameterError as exc:
            raise ParameterError(f"{src}: controller.blocks[{k}]: {exc}") from None
    return blocks


def channel_names(system: Any, m: int) -> list[str]:
    """The channels' names in parameter names: ``a.u_x`` gives ``a.x``; else ``c1``, ``c2``, ...

    Parameters
    ----------
    system : System or None
        Its ``input_names`` name the channels.
    m : int
        Number of channels.

    Returns
    -------
    list of str

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.block_spec import channel_names
    >>> channel_names(mancal.load_system("prototype"), 4)
    ['a.x', 'b.x', 'a.y', 'b.y']
    """
    names = list(getattr(system, "input_names", ()) or ())
    if len(names) != m:
        return [f"c{c + 1}" for c in range(m)]
    return [nm.replace("u_", "") for nm in names]


def spec_block_structure(blocks: Sequence[Block], tied: bool | str, m: int, q: int, system: Any,
                         src: str) -> BlockStructure:
    """The block structure of a spec on the system's channels (input ``i`` from sensor ``i``).

    Parameters
    ----------
    blocks : sequence of Block
    tied : bool or "axes"
        ``True``: one set of parameters; ``"axes"``: x and y of each bearing alike (a
        motor-bearing's 4 channels); ``False``: per channel.
    m, q : int
        Plant inputs and sensors.
    system : System
    src : str
        The spec, for messages.

    Returns
    -------
    BlockStructure

    Examples
    --------
    >>> import mancal
    >>> from mancal.loop.blocks import Block
    >>> from mancal.loop.block_spec import spec_block_structure
    >>> par = spec_block_structure([Block("gain", {"k": -1.0}, free=("k",))], "axes", 4, 4,
    ...                            mancal.load_system("prototype"), "f.toml")
    >>> par.names
    ('a.gain.k', 'b.gain.k')
    """
    names = channel_names(system, m)
    if tied == "axes" and (m != 4 or not getattr(system, "is_physical", False)):
        raise ParameterError(f"{src}: controller.tied = \"axes\" ties x and y of each bearing of a "
                             "motor-bearing (4 channels)")
    try:
        if tied == "axes":
            groups = [[0, 2], [1, 3]]                    # a.u_x with a.u_y, b.u_x with b.u_y
            gnames = [names[0].split(".")[0], names[1].split(".")[0]]
            return block_structure(blocks, m, q, groups=groups, group_names=gnames, channel_names=names)
        return block_structure(blocks, m, q, channel_names=names, tied=tied is True)
    except ParameterError as exc:
        raise ParameterError(f"{src}: {exc}") from None


def structure_from_dict(data: Mapping[str, Any], source: str = "controller") -> tuple[BlockStructure, np.ndarray]:
    """The block structure a controller file records (:meth:`BlockStructure.to_dict`) and its
    design variables: the designed controller rebuilt, for a redesign or a check.

    Parameters
    ----------
    data : mapping
        ``results["structure"]`` of a controller file.
    source : str
        Named in messages.

    Returns
    -------
    structure : BlockStructure
        Continuous, or sampled at the recorded ``Ts``.
    theta : ndarray, shape (p,)

    Raises
    ------
    ParameterError
        A missing key or a bad block.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.blocks import Block, block_structure
    >>> from mancal.loop.block_spec import structure_from_dict
    >>> par = block_structure([Block("lowpass", {"f_hz": 3.0}, free=("f_hz",))], 1, 1)
    >>> again, theta = structure_from_dict(par.to_dict(np.log([7.0])))
    >>> bool(np.allclose(again.K(theta), par.K(np.log([7.0]))))
    True
    """
    try:
        blocks = [Block(kind=b["kind"], values=b["values"], free=tuple(b["free"]), name=b["name"],
                        parallel=b["parallel"], bounds={k: tuple(v) for k, v in b["bounds"].items()},
                        mimo=bool(b["mimo"])) for b in data["blocks"]]
        names = list(data["channels"])
        groups = [[names.index(c) for c in g] for g in data["groups"]]
        par = block_structure(blocks, int(data["m"]), int(data["q"]), pairing=[tuple(p) for p in data["pairing"]],
                              groups=groups, group_names=list(data["group_names"]), channel_names=names)
        values = data["values"]
        Ts = data["Ts"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"{source}: structure is not a recorded block structure "
                             f"({exc!r} missing or bad)") from None
    except ParameterError as exc:
        raise ParameterError(f"{source}: structure: {exc}") from None
    par = par if Ts is None else par.discretized(Ts)
    return par, par.theta_of(values)


def block_transfer(block: Block, s: Any) -> np.ndarray:
    """A SISO block's transfer function at the complex frequencies ``s`` (its realization at
    the block's values: ``C (sI - A)^-1 B + D``), shape like ``s``.

    Parameters
    ----------
    block : Block
    s : array_like of complex
        Frequencies, rad/s (``1j * w``).

    Returns
    -------
    ndarray of complex

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.blocks import Block
    >>> from mancal.loop.block_spec import block_transfer
    >>> b = Block("notch", {"f_hz": 1.0, "zeta_z": 0.01, "zeta_p": 0.5})
    >>> round(abs(complex(block_transfer(b, 2j * np.pi))), 12)       # depth zeta_z / zeta_p at the centre
    0.02
    """
    par = block_structure([replace(block, free=(), bounds={})], 1, 1)
    A, B, C, D = par.blocks(np.zeros(0))
    s = np.asarray(s, dtype=complex)
    out = np.empty(s.shape, dtype=complex)
    n = A.shape[0]
    for idx in np.ndindex(*s.shape):
        out[idx] = (D + (C @ np.linalg.solve(s[idx] * np.eye(n) - A, B) if n else 0.0))[0, 0]
    return out
