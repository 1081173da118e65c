"""A sweep's output folder: its spec record, its chunk manifest, its lock; chunks checked on resume.

Layout
------
::

    DIR/spec.json          the spec as run, its hashes, the gain F, the scenario and chunk counts
    DIR/manifest.json      one record per chunk file: sha256, scenario range, rows, columns
    DIR/chunks/*.parquet   one file per chunk
    DIR/.lock              held (``flock``) while a sweep writes the folder

Every file is written under a temporary name and renamed, so a file is complete or absent, also
when a sweep is interrupted. The manifest is rewritten (atomically) after each chunk file, so it
never names a chunk that is not on disk. A resumed sweep keeps a chunk only when its record
exists, its scenario range and columns are the ones this sweep expects, its bytes hash to the
recorded sha256 and its ``scenario`` column is that range; any other chunk is recomputed and
reported (:attr:`SweepFolder.rejected`).

Examples
--------
>>> import tempfile, pandas as pd
>>> from mancal.sweep.spec import load_spec
>>> spec = load_spec("prototype-envelope").with_options(count=10, chunk_size=5)
>>> with SweepFolder(tempfile.mkdtemp(), spec) as folder:
...     folder.write_chunk(0, pd.DataFrame({"scenario": range(5), "x": 1.0}))
...     sorted(folder.verified_chunks([(0, 5), (5, 10)], ["scenario", "x"]))
[0]
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mancal.errors import ArgumentError, NumericalError, OutputPathError
from mancal.guards import prepare_output_dir

try:  # POSIX; elsewhere two sweeps on one folder are not detected
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = ["FORMAT", "SweepFolder", "sha256_file", "write_atomic"]

#: ``format`` of DIR/spec.json and DIR/manifest.json.
FORMAT = "mancal-sweep/2"
LOCK = ".lock"


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    str
        The 64 hexadecimal digits.

    Examples
    --------
    >>> import tempfile, os
    >>> p = Path(tempfile.mkdtemp()) / "x"
    >>> _ = p.write_bytes(b"abc")
    >>> sha256_file(p)[:12]
    'ba7816bf8f01'
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_atomic(path: Path, write: Any) -> None:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it to ``path``.

    A reader (or a resumed sweep) sees the old file or the new one, never a partial one.

    Parameters
    ----------
    path : Path
        The file to write.
    write : callable
        ``write(tmp)`` writes the whole content to the temporary path ``tmp`` (a Path).

    Examples
    --------
    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "a.txt"
    >>> write_atomic(p, lambda t: t.write_text("done"))
    >>> p.read_text(), sorted(x.name for x in p.parent.iterdir())
    ('done', ['a.txt'])
    """
    tmp = path.with_name(path.name + ".part")
    write(tmp)
    os.replace(tmp, path)


class SweepFolder:
    """The output folder of one sweep, locked while open (use as a context manager).

    Parameters
    ----------
    out : str or Path
    spec : SweepSpec
    flag : str
        How messages name the folder (``"--out"`` on the command line).

    Attributes
    ----------
    extends : int or None
        The scenario count of the sweep found in the folder when this one extends it (a larger
        ``count`` of the same spec), else ``None``.
    rejected : list of (str, str)
        Chunk files that failed their check in :meth:`verified_chunks`: name and reason.

    Raises
    ------
    OutputPathError
        The folder cannot be written, holds something other than a sweep, or another sweep holds
        its lock.
    ArgumentError
        The folder holds a sweep of another spec, or of the same spec with more scenarios or
        another count on a grid.
    """

    def __init__(self, out: str | Path, spec: Any, flag: str = "out"):
        self.out, self.spec, self.flag = Path(out), spec, flag
        self.chunks = self.out / "chunks"
        self.extends: int | None = None
        self.rejected: list[tuple[str, str]] = []
        self._records: dict[str, dict[str, Any]] = {}
        self._lock: Any = None
        self._created = False

    # -- opening ---------------------------------------------------------------------------------
    def __enter__(self) -> "SweepFolder":
        self._created = not self.out.exists()
        prepare_output_dir(self.out, flag=self.flag)
        self._acquire()
        try:
            self._check_spec()
            self.chunks.mkdir(exist_ok=True)
            for part in self.chunks.glob("*.part"):  # a chunk being written when the last run stopped
                part.unlink()
            self._records = self._read_manifest()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close()
        if exc_type is not None and self._created and not (self.out / "spec.json").exists():
            self._remove_empty()

    def _remove_empty(self) -> None:
        """Remove the folder this sweep created when it stopped before writing anything of value."""
        try:
            for part in self.chunks.glob("*.part"):
                part.unlink()
            if self.chunks.is_dir() and not any(self.chunks.iterdir()):
                self.chunks.rmdir()
            (self.out / LOCK).unlink(missing_ok=True)
            if not any(self.out.iterdir()):
                self.out.rmdir()
        except OSError:  # another process wrote there meanwhile: leave it
            pass

    def close(self) -> None:
        """Release the folder's lock."""
        if self._lock is not None:
            self._lock.close()  # closing the descriptor releases the flock
            self._lock = None

    def _acquire(self) -> None:
        if fcntl is None:  # pragma: no cover
            return
        f = open(self.out / LOCK, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            who = f.read().strip()
            f.close()
            raise OutputPathError(f"{self.flag} {self.out}: another sweep is writing this folder"
                                  f"{f' (process {who})' if who else ''}; wait for it to finish or give another "
                                  f"{self.flag}") from None
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        self._lock = f

    def _meta(self) -> dict[str, Any] | None:
        path = self.out / "spec.json"
        if not path.exists():
            return None
        try:
            meta = json.loads(path.read_text())
            if not isinstance(meta, dict) or not isinstance(meta["spec_hash"], str):
                raise TypeError
        except (OSError, ValueError, KeyError, TypeError):
            raise ArgumentError(f"{self.flag} {self.out}: spec.json is unreadable; it is not a sweep folder written "
                                "by mancal (give another folder)") from None
        return meta

    def _check_spec(self) -> None:
        spec, flag, out = self.spec, self.flag, self.out
        meta = self._meta()
        if meta is None:
            # Empty, or left by a run that stopped before writing spec.json (chunks/ with at most partial files).
            stray = [p.name for p in out.iterdir() if p.name != LOCK and not (
                p.name == "chunks" and p.is_dir() and all(f.suffix == ".part" for f in p.iterdir()))]
            if stray:
                raise OutputPathError(f"{flag} {out} is not empty and holds no sweep ({', '.join(stray[:3])}"
                                      f"{', ...' if len(stray) > 3 else ''}): give an empty or new folder")
            return
        if meta["spec_hash"] == spec.spec_hash():
            return
        old_n = meta.get("n_scenarios")
        if meta.get("prefix_hash") != spec.prefix_hash() or not isinstance(old_n, int):
            raise ArgumentError(f"{flag} {out} holds a sweep of another spec ({meta.get('source', '?')}, hash "
                                f"{meta['spec_hash'][:12]}); this spec ({spec.source}) has hash "
                                f"{spec.spec_hash()[:12]}: give another {flag} or remove the folder")
        if spec.grid and meta.get("count") != spec.count:
            raise ArgumentError(f"{flag} {out} holds this spec with count {meta.get('count')} per grid point; with "
                                f"a grid, count {spec.count} changes every scenario: give another {flag}")
        if spec.n_scenarios < old_n:
            raise ArgumentError(f"{flag} {out} holds {old_n} scenarios of this spec; this run asks for "
                                f"{spec.n_scenarios}, which are the first rows of {out / 'scenarios.parquet'} "
                                f"(a prefix): read them there or give another {flag}")
        if spec.n_scenarios > old_n:
            self.extends = old_n

    def check_gain(self, F: np.ndarray, source: str) -> None:
        """Refuse chunks computed with another gain than ``F`` (a design that changed between versions).

        Raises
        ------
        NumericalError
            The folder's spec.json records another gain.
        ArgumentError
            The folder's spec.json records no readable gain (not written by this format).
        """
        meta = self._meta()
        if meta is None:
            return
        try:
            old = np.asarray(meta["F"], dtype=float)
        except (KeyError, ValueError, TypeError):
            raise ArgumentError(f"{self.flag} {self.out}: spec.json does not record the gain F its chunks were "
                                f"computed with; they cannot be checked against this run's ({source}): give "
                                f"another {self.flag} or remove the folder") from None
        if old.shape != F.shape or not np.allclose(old, F, rtol=1e-10, atol=0.0):
            raise NumericalError(f"{self.flag} {self.out}: its chunks were computed with another gain than this "
                                 f"run's ({source}); give another {self.flag} or remove the folder")

    def write_meta(self, meta: dict[str, Any]) -> None:
        """Write spec.json (with the format, both hashes and the counts added to ``meta``)."""
        spec = self.spec
        data = {"format": FORMAT, "spec_hash": spec.spec_hash(), "prefix_hash": spec.prefix_hash(),
                "source": spec.source, "n_scenarios": spec.n_scenarios, "count": spec.count,
                "chunk_size": spec.chunk_size, "n_chunks": spec.n_chunks, **meta, "spec": spec.to_dict()}
        write_atomic(self.out / "spec.json",
                     lambda t: t.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n"))

    # -- chunks ----------------------------------------------------------------------------------
    def chunk_path(self, k: int) -> Path:
        """Path of chunk ``k``'s file."""
        return self.chunks / f"chunk-{k:06d}.parquet"

    def _read_manifest(self) -> dict[str, dict[str, Any]]:
        path = self.out / "manifest.json"
        if not path.exists():
            return {}
        try:
            data = json.loads(path.read_text())
            records = data["chunks"]
            if data.get("format") != FORMAT or not isinstance(records, dict):
                raise TypeError
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            # Every chunk is then unrecorded and recomputed (and reported as such).
            self.rejected.append(("manifest.json", "unreadable or of another format: every chunk is recomputed"))
            return {}
        return records

    def _write_manifest(self) -> None:
        data = {"format": FORMAT, "spec_hash": self.spec.spec_hash(), "chunks": self._records}
        write_atomic(self.out / "manifest.json",
                     lambda t: t.write_text(json.dumps(data, indent=0, sort_keys=True) + "\n"))

    def write_chunk(self, k: int, df: Any) -> None:
        """Write chunk ``k`` (a DataFrame with a ``scenario`` column) and record it in the manifest."""
        path = self.chunk_path(k)
        write_atomic(path, lambda t: df.to_parquet(t, index=False))
        sc = df["scenario"].to_numpy()
        self._records[str(k)] = {"file": path.name, "sha256": sha256_file(path), "first": int(sc[0]),
                                 "stop": int(sc[-1]) + 1, "rows": int(len(df)), "columns": [str(c) for c in df.columns]}
        self._write_manifest()

    def _problem(self, k: int, first: int, stop: int, columns: Sequence[str]) -> str | None:
        """Why chunk ``k`` cannot be kept for scenarios ``first <= i < stop`` (``None``: it can)."""
        import pyarrow.parquet as pq

        path = self.chunk_path(k)
        rec = self._records.get(str(k))
        if rec is None:
            return "not in manifest.json"
        try:
            if (int(rec["first"]), int(rec["stop"]), int(rec["rows"])) != (first, stop, stop - first):
                return (f"holds scenarios {rec['first']}..{int(rec['stop']) - 1}; this sweep's chunk {k} is "
                        f"{first}..{stop - 1}")
            if list(rec["columns"]) != list(columns):
                return f"columns {rec['columns']} recorded; this sweep writes {list(columns)}"
            if sha256_file(path) != rec["sha256"]:
                return "its sha256 differs from the one recorded when it was written (changed since)"
            sc = pq.read_table(path, columns=["scenario"]).column("scenario").to_numpy()
        except FileNotFoundError:
            return "missing"
        except Exception as exc:  # unreadable record or file: recompute it  # noqa: BLE001
            return f"unreadable ({type(exc).__name__})"
        if not np.array_equal(sc, np.arange(first, stop)):
            return f"its scenario column is not {first}..{stop - 1}"
        return None

    def recorded(self, ranges: Sequence[tuple[int, int]]) -> set[int]:
        """Chunks whose file exists and whose record has the expected range (not yet hashed: an estimate
        of the work left, before :meth:`verified_chunks`)."""
        out = set()
        for k, (first, stop) in enumerate(ranges):
            rec = self._records.get(str(k))
            if isinstance(rec, dict) and rec.get("first") == first and rec.get("stop") == stop \
                    and self.chunk_path(k).exists():
                out.add(k)
        return out

    def verified_chunks(self, ranges: Sequence[tuple[int, int]], columns: Sequence[str]) -> set[int]:
        """Indices of the chunks on disk that pass every check (see the module docstring).

        Parameters
        ----------
        ranges : sequence of (first, stop)
            Chunk ``k``'s scenarios ``first <= i < stop``.
        columns : sequence of str
            The columns this sweep writes, in order.

        Returns
        -------
        set of int
            Failed chunks (files present but not kept) are appended to :attr:`rejected`; their
            records are dropped.
        """
        ok: set[int] = set()
        for k, (first, stop) in enumerate(ranges):
            present = self.chunk_path(k).exists()
            if not present and str(k) not in self._records:
                continue
            why = self._problem(k, first, stop, columns)
            if why is None:
                ok.add(k)
                continue
            self.rejected.append((self.chunk_path(k).name, why))
            self._records.pop(str(k), None)
        return ok

    def read_table(self, n_chunks: int, total: int) -> Any:
        """The whole table from the chunk files, checked to hold scenarios ``0 .. total - 1`` once, in order.

        Raises
        ------
        NumericalError
            A chunk file changed while the sweep ran (naming it).
        """
        import pandas as pd

        parts = []
        for k in range(n_chunks):
            path = self.chunk_path(k)
            rec = self._records.get(str(k))
            if rec is None or sha256_file(path) != rec["sha256"]:
                raise NumericalError(f"{self.flag} {self.out}: {path.name} changed while the sweep ran (its sha256 "
                                     "is not the one recorded); rerun to recompute it")
            parts.append(pd.read_parquet(path))
        table = pd.concat(parts, ignore_index=True)
        if not np.array_equal(table["scenario"].to_numpy(), np.arange(total)):
            raise NumericalError(f"{self.flag} {self.out}: the chunks do not hold scenarios 0..{total - 1} once each, "
                                 "in order; remove the folder and rerun")
        return table
