"""Progress of a run: a bar on a terminal, a line now and then in a log.

A bar redrawn into a file (a CI log, a container's output, ``nohup``) writes a new
copy of itself every fraction of a second; where stderr is not a terminal, a line
every :data:`EVERY` seconds and one at the end say the same in a readable log.
"""

from __future__ import annotations

import sys
import time
from datetime import timedelta
from typing import Any, TextIO

EVERY = 10.0
"""Seconds between two progress lines in a log."""


class LineProgress:
    """What the orchestrator reports to (``n``, ``update``, ``refresh``, as tqdm's bar
    has), written as ``DESC: N/TOTAL episodes (P%), R ep/s, ETA H:MM:SS`` lines."""

    def __init__(self, total: int, desc: str, out: TextIO = sys.stderr, every: float = EVERY) -> None:
        self.total, self.desc, self.out, self.every = total, desc, out, every
        self.n = 0
        self.start = self.last = time.monotonic()

    def update(self, k: int = 1) -> None:
        self.n += k
        self.refresh()

    def refresh(self) -> None:
        if time.monotonic() - self.last >= self.every:
            self._line()

    def _line(self) -> None:
        self.last = now = time.monotonic()
        rate = self.n / max(now - self.start, 1e-9)
        left = (self.total - self.n) / rate if rate > 0 else float("inf")
        eta = str(timedelta(seconds=round(left))) if left != float("inf") else "?"
        share = 100 * self.n / self.total if self.total else 100.0
        self.out.write(
            f"{self.desc}: {self.n}/{self.total} episodes ({share:.0f}%), {rate:.1f} ep/s, ETA {eta}\n"
        )
        self.out.flush()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self._line()


def progress(total: int, desc: str) -> Any:
    """A tqdm bar if stderr is a terminal, else a :class:`LineProgress`."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, unit="ep", desc=desc, smoothing=0.05)
    return LineProgress(total, desc)
