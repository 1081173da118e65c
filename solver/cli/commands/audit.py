"""``mancal audit``: the derivation audit (computed by ``mancal derive``), or a user's claims.

Without ``--claims`` it prints the thesis audit: each printed equation of the thesis against
the derivation, read from ``generated/audit.py`` (no SymPy). Its findings are a report on the
thesis, so the command exits 0 whatever they are.

With ``--claims FILE`` it checks a claims file (:mod:`mancal.derive.claims`; needs SymPy)
against ``--system`` (a bearing topology file or shipped name, or a machine file for entries
of ``A`` and ``B``; default: the file's ``system``). A claims file states that its formulas
hold, so a claim that does not is a failed result: the exit status is 0 when every claim holds
as claimed (``holds``, or ``holds to first order`` for a claim with ``order = 1``), and 1 when
any does not -- as ``mancal derive --check`` exits 1 on stale files. The shipped
``eight_pole`` claims exit 1: ROSS's ``k_s`` is among them, and it differs.
"""
from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import textwrap
import time
from pathlib import Path

from mancal.cli.commands._common import print_json
from mancal.errors import ArgumentError, ParameterError
from mancal.model import topology as mt
from mancal.model.machine import load_machine, shipped_machines
from mancal.model.shipped import AUDIT
from mancal.model.tomlfile import read_toml, resolve_file

def run(args: argparse.Namespace) -> int:
    if args.claims is None:
        if args.system is not None:
            raise ArgumentError("--system is for --claims (the thesis audit is about the shipped model)")
        return _thesis(args)
    return _claims(args)


def _thesis(args: argparse.Namespace) -> int:
    findings = [f for f in AUDIT if args.status is None or f["status"] == args.status]
    if args.json:
        print_json(list(findings))
        return 0
    width = max(80, min(shutil.get_terminal_size((110, 20)).columns, 140))
    idw = max(len(f["id"]) for f in findings)
    stw = max(len(f["status"]) for f in findings)
    print(f"{'equation':<{idw}}  {'status':<{stw}}  what")
    print("-" * width)
    for f in findings:
        # A verdict that rests on SPEC's word rather than on a computation says so.
        basis = "" if f.get("basis", "computed") == "computed" else f"  [basis: {f['basis']}]"
        print(f"{f['id']:<{idw}}  {f['status']:<{stw}}  {f['title']}{basis}")
        if args.brief:
            continue
        pad = " " * (idw + stw + 4)
        for label in ("evidence", "corrected"):
            if f[label]:
                body = textwrap.wrap(f"{label}: {f[label]}", width - len(pad))
                print("\n".join(pad + line for line in body))
    counts = {}
    for f in AUDIT:
        counts[f["status"]] = counts.get(f["status"], 0) + 1
    print("-" * width)
    print(", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {sum(f.get('basis', 'computed') != 'computed' for f in AUDIT)} resting on SPEC's word")
    return 0


def _load_system(given: str):
    """A topology or a machine, by file (its ``kind``) or shipped name (topologies first)."""
    path = Path(given)
    if path.suffix == ".toml" or "/" in given or "\\" in given or path.exists():
        found, shown = resolve_file(given, "system file", mt.topology_path)
        kind = read_toml(found, shown, "system file").get("kind")
        if kind == "machine":
            return load_machine(given)
        if kind == "topology":
            return mt.load_topology(given)
        raise ParameterError(f"system file {shown!r}: kind must be \"topology\" or \"machine\" for "
                             f"--claims, got {kind!r}")
    if given in mt.shipped_topologies():
        return mt.load_topology(given)
    if given in shipped_machines():
        return load_machine(given)
    raise ParameterError(f"--system {given!r}: no shipped topology or machine of that name; topologies: "
                         f"{', '.join(mt.shipped_topologies())}; machines: {', '.join(shipped_machines())}")


class _Progress:
    """One stderr line per claim once the check has run for :attr:`AFTER_S` (a large network's
    claims take seconds each; short checks stay quiet)."""

    AFTER_S = 2.0

    def __init__(self) -> None:
        self.start = time.perf_counter()

    def __call__(self, k: int, n: int, result) -> None:
        elapsed = time.perf_counter() - self.start
        if elapsed >= self.AFTER_S:
            print(f"claim {k} of {n} ({result.name}): {result.status}, {elapsed:.1f} s", file=sys.stderr,
                  flush=True)


def _claims(args: argparse.Namespace) -> int:
    if args.status is not None:
        raise ArgumentError("--status filters the thesis audit; with --claims every claim is reported")
    if importlib.util.find_spec("sympy") is None:
        raise ArgumentError("--claims derives the topology's model and needs SymPy: pip install 'mancal[derive]'")
    from mancal.derive.claims import check_claims, load_claims

    claims = load_claims(args.claims)
    given = args.system if args.system is not None else claims.system
    if given is None:
        raise ArgumentError(f"--system: {claims.source} names no system; pass --system TOPOLOGY")
    results = check_claims(claims, _load_system(given), progress=_Progress())
    failed = [r for r in results if not r.as_claimed]
    if args.json:
        print_json({"claims": claims.source, "system": given, "results": [r.to_dict() for r in results],
                    "all_as_claimed": not failed})
        return 1 if failed else 0
    width = max(80, min(shutil.get_terminal_size((110, 20)).columns, 140))
    nw = max(len(r.name) for r in results)
    stw = max(len(r.status) for r in results)
    print(f"claims {claims.source} against {given}")
    print(f"{'claim':<{nw}}  {'status':<{stw}}  quantity")
    print("-" * width)
    pad = " " * (nw + stw + 4)
    for r in results:
        mark = "" if r.as_claimed else "  [not as claimed]"
        print(f"{r.name:<{nw}}  {r.status:<{stw}}  {r.quantity}{mark}")
        if args.brief:
            continue
        for label, text in (("printed", r.formula), ("derived", r.derived), ("evidence", r.evidence)):
            body = textwrap.wrap(f"{label}: {text}", width - len(pad))
            print("\n".join(pad + line for line in body))
    counts: dict[str, int] = {}
    for r in results:
        counts[r.status] = counts.get(r.status, 0) + 1
    print("-" * width)
    print(", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {len(failed)} of {len(results)} not as claimed")
    return 1 if failed else 0
