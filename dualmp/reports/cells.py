"""A table cell: a value with its 95 % interval, shown in Markdown or LaTeX, and its makers.

Why one class: every table prints an interval the same way (decimals by
magnitude unless fixed, "—" for a missing value), so a Markdown table, its
LaTeX twin and its CSV columns (``key``, ``key_lo``, ``key_hi``) agree.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .stats import N_BOOT, SEED, bootstrap_ci, macro_bootstrap_ci, macro_point, point, wilson_interval


@dataclass(frozen=True)
class Cell:
    """A value with its 95 % interval and the decimals it is shown with (None: by magnitude)."""

    value: float
    lo: float
    hi: float
    decimals: int | None = None

    def _d(self) -> int:
        if self.decimals is not None:
            return self.decimals
        v = abs(self.value) if math.isfinite(self.value) else 0.0
        return 0 if v >= 100 else 1 if v >= 10 else 2

    def _f(self, x: float) -> str:
        return f"{x:.{self._d()}f}" if math.isfinite(x) else "nan"

    def md(self) -> str:
        if not math.isfinite(self.value):
            return "—"
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            return self._f(self.value)
        return f"{self._f(self.value)} [{self._f(self.lo)}, {self._f(self.hi)}]"

    def tex(self) -> str:
        if not math.isfinite(self.value):
            return "--"
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            return self._f(self.value).replace("-", "$-$")
        s = f"{self._f(self.value)} {{\\scriptsize [{self._f(self.lo)}, {self._f(self.hi)}]}}"
        return s.replace("-", "$-$")


def rate_cell(k: int, n: int, scale: float, decimals: int) -> Cell:
    """k of n with its Wilson interval, times scale (100: a percentage; n: a count)."""
    lo, hi = wilson_interval(k, n)
    v = k / n if n else math.nan
    return Cell(scale * v, scale * lo, scale * hi, decimals)


def boot_cell(values: np.ndarray, stat: str, decimals: int | None) -> Cell:
    """The statistic of values with its percentile-bootstrap interval."""
    return Cell(point(values, stat), *bootstrap_ci(values, stat), decimals)


def macro_cell(groups: list[np.ndarray], stat: str, decimals: int | None) -> Cell:
    """The macro-average of the groups' statistic with its stratified bootstrap interval."""
    return Cell(macro_point(groups, stat), *macro_bootstrap_ci(groups, stat), decimals)


def cells_csv(cells: dict[str, Cell]) -> dict[str, float]:
    """A CSV row's columns ``key``, ``key_lo``, ``key_hi`` for each cell."""
    row = {}
    for k, c in cells.items():
        row[k], row[f"{k}_lo"], row[f"{k}_hi"] = c.value, c.lo, c.hi
    return row


CI_NOTE = ("Brackets: 95 % CI (Wilson for a family's success rate and counts; percentile bootstrap, "
           f"{N_BOOT} resamples, seed {SEED}, for means and P90s; stratified by family for macro-averages).")
