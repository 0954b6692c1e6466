"""Progress of a study run on stderr: a tqdm bar on a terminal, a plain line every ~2 s otherwise."""

from __future__ import annotations

import io
import os
import sys
import time
from collections.abc import Iterable, Mapping
from typing import IO, Any

from .conventions import Status

__all__ = ["Progress"]

_PROGRESS_INTERVAL = 2.0


def _is_terminal(stream) -> bool:
    """A terminal with a width (a pseudo-terminal of size 0 would hide the bar: plain lines then)."""
    if not getattr(stream, "isatty", lambda: False)():
        return False
    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return True  # a terminal-like stream without a descriptor (tests): let tqdm decide


class Progress:
    """tqdm bar on a terminal; plain lines every ~2 s otherwise; nothing when quiet."""

    def __init__(self, name: str, total: int, *, quiet: bool, stream: IO[str] | None):
        self.name, self.total = name, total
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        self.done = self.succeeded = self.unsuccessful = self.failed = 0
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._bar = None
        if not quiet and total and _is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=self.stream, unit="case", desc=name, dynamic_ncols=True,
                             smoothing=0.1)

    def update(self, rows: Iterable[Mapping[str, Any]]) -> None:
        n = 0
        for row in rows:
            n += 1
            if row["status"] == Status.FAILED:
                self.failed += 1
            elif row.get("success"):
                self.succeeded += 1
            else:
                self.unsuccessful += 1
        self.done += n
        if self.quiet or not n:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(self._counts(), refresh=False)
            self._bar.update(n)
            return
        now = time.perf_counter()
        if now - self._last >= _PROGRESS_INTERVAL or self.done == self.total:
            self._last = now
            print(self.line(), file=self.stream, flush=True)

    def _counts(self) -> str:
        return f"ok {self.succeeded}, unsuccessful {self.unsuccessful}, failed {self.failed}"

    def rate(self) -> float:
        elapsed = time.perf_counter() - self.t0
        return self.done / elapsed if elapsed > 0 else 0.0

    def line(self) -> str:
        rate = self.rate()
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        share = 100.0 * self.done / self.total if self.total else 100.0
        return (f"[{self.name}] {self.done}/{self.total} cases ({share:.0f} %), {self._counts()}; "
                f"{rate:.1f} cases/s, ETA {eta}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
