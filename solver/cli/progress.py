"""Progress lines of the long commands on stderr: one per stage with the elapsed seconds.

A command that finishes within ``after`` seconds (2 s) prints nothing; once it passes that, the
stages seen so far are printed with their times and every later stage as it starts; the final
line says what was done.

Examples
--------
>>> import io
>>> from mancal.cli.progress import StageProgress
>>> out = io.StringIO()
>>> p = StageProgress("bound", stream=out, after=0.0)
>>> p("solving the bound")
>>> p.done("bound and 3 designs")
>>> lines = out.getvalue().splitlines()
>>> lines[0].startswith("mancal bound: [") and lines[0].endswith("solving the bound")
True
>>> "done: bound and 3 designs" in lines[1]
True
"""
from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["StageProgress"]


class StageProgress:
    """A ``say(msg)`` callable that prints the stages of a long run on stderr.

    Parameters
    ----------
    command : str
        The command's name (``"reproduce"``), the prefix of every line.
    stream : file, optional
        Default ``sys.stderr``.
    after : float
        Seconds after which the run counts as long and its stages are shown.
    """

    def __init__(self, command: str, stream: TextIO | None = None, after: float = 2.0) -> None:
        self.command = command
        self.stream = stream
        self.after = float(after)
        self.start = time.perf_counter()
        self.held: list[tuple[float, str]] = []
        self.shown = False
        self.stages = 0

    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.perf_counter() - self.start

    def _print(self, t: float, msg: str) -> None:
        print(f"mancal {self.command}: [{t:6.1f} s] {msg}", file=self.stream or sys.stderr, flush=True)

    def __call__(self, msg: str) -> None:
        """Record the start of a stage (printed once the run is long)."""
        t = self.elapsed()
        self.stages += 1
        if not self.shown and t < self.after:
            self.held.append((t, msg))
            return
        if not self.shown:
            for tt, mm in self.held:
                self._print(tt, mm)
            self.held.clear()
            self.shown = True
        self._print(t, msg)

    def done(self, what: str) -> None:
        """The final line (only for a long run): what was done and the total time."""
        t = self.elapsed()
        if self.shown or t >= self.after:
            self._print(t, f"done: {what}")
