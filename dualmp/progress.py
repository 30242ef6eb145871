"""Progress lines for long steps: "k/N, elapsed, ETA", through the ``logging`` module.

Why: a rule's log file is the only window into a job that runs for minutes;
one line per finished item (instance, epoch, DAgger instance) says how far it
got and when it will end.  ``dualmp.cli.main`` sends the records to stderr,
which every rule redirects into its ``log:`` file.
"""
from __future__ import annotations

import logging
import time
from typing import Callable


def fmt_seconds(s: float) -> str:
    """Compact duration: 42.0s, 3m07s, 1h02m."""
    if not s == s or s < 0:  # NaN or negative
        return "?"
    if s < 60:
        return f"{s:.1f}s"
    m, sec = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m}m{sec:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


class Progress:
    """Counts finished items of a known total and logs one line per item.

    The ETA is the mean time per finished item times the items left, the
    simplest estimate that needs no tuning (items of one batch cost alike on
    average)."""

    def __init__(self, total: int, what: str, logger: logging.Logger | None = None,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.total = int(total)
        self.what = what
        self.done = 0
        self.logger = logger or logging.getLogger("dualmp.progress")
        self._clock = clock
        self._t0 = clock()

    def line(self) -> str:
        """The progress text after the items counted so far."""
        el = self._clock() - self._t0
        left = self.total - self.done
        eta = el / self.done * left if self.done else float("nan")
        return f"{self.what} {self.done}/{self.total}, elapsed {fmt_seconds(el)}, ETA {fmt_seconds(eta)}"

    def step(self, note: str = "") -> str:
        """Count one finished item and log the progress line (with ``note``)."""
        self.done += 1
        msg = self.line() + (f" | {note}" if note else "")
        self.logger.info(msg)
        return msg
