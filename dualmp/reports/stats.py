"""The estimators behind every table's intervals (95 %, deterministic for a seed).

Wilson score intervals for a rate; percentile bootstrap (``N_BOOT`` resamples
of the instances, fixed ``SEED``, so reruns give identical numbers) for means,
sums and P90s; a macro-average resamples each family independently and
averages the per-family statistics of each resample (a stratified bootstrap);
a paired bootstrap resamples aligned series with one set of instance indices,
so a ratio or difference of two planners on the same instances carries only
their joint noise.  P90 is numpy's linearly interpolated 90th percentile;
NaNs (failed rollouts' Q) are ignored.
"""
from __future__ import annotations

import math
from statistics import NormalDist
from typing import Callable, Sequence
import warnings

import numpy as np

N_BOOT = 2000
SEED = 20240607
LEVEL = 0.95


def wilson_interval(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (NaNs when n = 0)."""
    if n <= 0:
        return math.nan, math.nan
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    z = NormalDist().inv_cdf(0.5 + level / 2)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (rounding leaves ~1e-17)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _nan_percentile(a: np.ndarray, q: float) -> np.ndarray:
    """np.nanpercentile(a, q, axis=-1) with linear interpolation, vectorised (numpy's
    nan version loops over rows, too slow for 2000 bootstrap resamples)."""
    s = np.sort(a, axis=-1)  # NaNs last
    n = np.isfinite(s).sum(axis=-1)
    pos = (np.maximum(n, 1) - 1) * (q / 100.0)
    lo = np.floor(pos).astype(int)
    hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
    frac = pos - lo
    vlo = np.take_along_axis(s, lo[..., None], axis=-1)[..., 0]
    vhi = np.take_along_axis(s, hi[..., None], axis=-1)[..., 0]
    return np.where(n > 0, vlo + frac * (vhi - vlo), np.nan)


def _nanstat(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """A statistic over the last axis that ignores NaNs (failed rollouts' Q)."""
    funcs = {
        "mean": lambda a: np.nanmean(a, axis=-1),
        "p90": lambda a: _nan_percentile(a, 90.0),
        "sum": lambda a: np.nansum(a, axis=-1),
        "pct": lambda a: 100.0 * np.nanmean(a, axis=-1),
    }
    if name not in funcs:
        raise ValueError(f"unknown statistic {name!r}; expected one of {sorted(funcs)}")
    f = funcs[name]

    def quiet(a: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(f(a), dtype=float)
    return quiet


def _boot_stats(values: np.ndarray, stat: str, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """The statistic of n_boot resamples (with replacement) of values."""
    x = np.asarray(values, dtype=float).ravel()
    if len(x) == 0:
        return np.full(n_boot, np.nan)
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    return _nanstat(stat)(x[idx])


def _percentile_ci(boot: np.ndarray, level: float) -> tuple[float, float]:
    b = boot[np.isfinite(boot)]
    if len(b) == 0:
        return math.nan, math.nan
    a = 100 * (1 - level) / 2
    lo, hi = np.percentile(b, [a, 100 - a])
    return float(lo), float(hi)


def point(values: np.ndarray, stat: str) -> float:
    """The observed statistic (NaNs ignored), the value an interval of ``bootstrap_ci`` is about."""
    x = np.asarray(values, dtype=float).ravel()
    return float(_nanstat(stat)(x[None])[0]) if len(x) else math.nan


def bootstrap_ci(values: Sequence[float] | np.ndarray, stat: str = "mean", n_boot: int = N_BOOT,
                 seed: int = SEED, level: float = LEVEL) -> tuple[float, float]:
    """Percentile-bootstrap interval of stat ('mean', 'p90', 'sum', 'pct') of values
    (NaNs ignored); deterministic for a given seed."""
    return _percentile_ci(_boot_stats(np.asarray(values), stat, n_boot, np.random.default_rng(seed)), level)


def macro_bootstrap_ci(groups: Sequence[Sequence[float] | np.ndarray], stat: str = "mean", n_boot: int = N_BOOT,
                       seed: int = SEED, level: float = LEVEL) -> tuple[float, float]:
    """Interval of the macro-average (mean over groups of each group's stat): each
    group is resampled independently (its own seeded stream) and the per-group
    statistics of a resample are averaged (groups without a value are skipped)."""
    if not groups:
        return math.nan, math.nan
    per = np.stack([_boot_stats(np.asarray(g), stat, n_boot, np.random.default_rng([seed, k]))
                    for k, g in enumerate(groups)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        macro = np.nanmean(per, axis=0)
    return _percentile_ci(macro, level)


def macro_point(groups: Sequence[Sequence[float] | np.ndarray], stat: str) -> float:
    """The mean over groups of each group's statistic (groups without a value are skipped)."""
    vals = [point(g, stat) for g in groups]
    vals = [v for v in vals if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


def paired_bootstrap(groups: Sequence[Sequence[np.ndarray]], combine: Callable[..., np.ndarray],
                     n_boot: int = N_BOOT, seed: int = SEED, level: float = LEVEL) -> tuple[float, float, float]:
    """Point value and percentile interval of ``combine(m_1, ..., m_j)`` where
    m_i is the (families, resamples) array of the i-th series' means (NaNs
    ignored).  ``groups[k]`` holds family k's series, aligned by instance: each
    family is resampled with one set of instance indices shared by its series
    (paired) and its own seeded stream (stratified), so a ratio or difference
    of two planners on the same instances carries only their joint noise.
    The point value applies ``combine`` to the observed means."""
    K = len(groups)
    if K == 0:
        return math.nan, math.nan, math.nan
    J = len(groups[0])
    obs = [np.empty((K, 1)) for _ in range(J)]
    boot = [np.empty((K, n_boot)) for _ in range(J)]
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        for k, series in enumerate(groups):
            xs = [np.asarray(x, dtype=float).ravel() for x in series]
            n = len(xs[0])
            if any(len(x) != n for x in xs):
                raise ValueError(f"paired series of unequal length in group {k}: {[len(x) for x in xs]}")
            idx = np.random.default_rng([seed, k]).integers(0, max(n, 1), size=(n_boot, n))
            for j, x in enumerate(xs):
                obs[j][k, 0] = np.nanmean(x) if n else math.nan
                boot[j][k] = np.nanmean(x[idx], axis=1) if n else math.nan
        value = float(np.asarray(combine(*obs)).ravel()[0])
        lo, hi = _percentile_ci(np.asarray(combine(*boot), dtype=float).ravel(), level)
    return value, lo, hi


def ratio_of_means(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Family-averaged mean of a over family-averaged mean of b (Table 2's averaging)."""
    return np.nanmean(a, axis=0) / np.nanmean(b, axis=0)


def mean_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Family-averaged mean of the paired differences a − b."""
    return np.nanmean(a - b, axis=0)
