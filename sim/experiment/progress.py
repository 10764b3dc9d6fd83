"""A progress bar on stderr, for runs longer than a couple of seconds in a terminal."""

from __future__ import annotations

import os
import sys
import time


def progress_wanted(quiet: bool) -> bool:
    """Only for a person at a terminal: never in pipes, CI or with --quiet."""
    return not quiet and sys.stderr.isatty() and not os.environ.get("CI")


class Progress:
    """``update(done)`` redraws at most four times a second, from ``delay`` seconds on;
    with ``unit`` it counts (``3/12 runs``) and estimates the time left, otherwise it shows
    a percentage."""

    def __init__(self, total: float, enabled: bool, delay: float = 2.0, unit: str = ""):
        self.total, self.enabled, self.unit = total, enabled, unit
        self.start = time.perf_counter()
        self._next = self.start + delay
        self._shown = False

    def update(self, done: float) -> None:
        now = time.perf_counter()
        if not self.enabled or now < self._next:
            return
        self._next, self._shown = now + 0.25, True
        frac = min(done / self.total, 1.0) if self.total > 0 else 1.0
        amount = f"{done:.0f}/{self.total:.0f} {self.unit}" if self.unit \
            else f"{100 * frac:5.1f}%"
        elapsed = now - self.start
        eta = f", ETA {elapsed * (self.total - done) / done:5.0f} s" \
            if self.unit and 0 < done < self.total else ""
        sys.stderr.write(f"\r  [{'#' * int(30 * frac):<30}] {amount}  {elapsed:5.1f} s{eta}")
        sys.stderr.flush()

    def close(self) -> None:
        if self._shown:
            sys.stderr.write("\n")
