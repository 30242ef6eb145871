"""Paper Tables 2, 3 and 5 from the result files, with 95 % confidence intervals.

Input: ``{results_dir}/{family}/{planner}.parquet`` (``solve.RESULT_COLUMNS``,
one row per eval instance).  Output (Markdown, CSV and LaTeX of each table,
plus ``comparison.md`` beside the paper's published numbers):

* Table 2 — macro-average over families (the paper's averaging: its NN success
  36.4 % is the mean of the six per-family rates): success %, mean and P90
  runtime, mean and P90 quality Q (successful rollouts only), S1 / S2 solves
  (mean per-family counts, comparable to the paper's per-500 counts).
* Table 3 — per family: success %, mean runtime, mean Q.
* Table 5 — warm-start ablation on the instances escalated (S2 called) by both
  a warm-starting configuration and its cold twin (DMP-Warm / DMP-MPC, and the
  paper profile's pair): n, mean cold / warm S2 time (s), Δ = cold − warm,
  S2 solves cold / warm.
* Beside Table 2, each dual configuration against its S2 alone (DMP-MPC vs
  MPC): the mean-runtime ratio and the success difference, per family and
  macro, with paired bootstrap intervals.

Rows, labels, the S2 partner of each dual configuration and the warm/cold
pairs all come from the configuration registry (``dualmp.configurations``).

Confidence intervals (95 %): Wilson score intervals for a single family's
rate (a count's interval is n × the rate's); percentile bootstrap (2000
resamples of the instances, fixed seed, so reruns give identical numbers) for
means and P90s; Δ by a paired bootstrap of the instance differences; a
macro-average resamples the instances within each family independently and
averages the per-family statistics of each resample (a stratified bootstrap).
P90 is numpy's linearly interpolated 90th percentile.  Q statistics ignore
failed rollouts (NaN quality); a family without any success drops out of a Q
macro-average, as does a resample of it that draws no success.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from statistics import NormalDist
from typing import Callable, Iterable, Sequence
import warnings

import numpy as np
import pandas as pd

from ..configurations import Configuration, cold_partner, s2_partner, shared_count
from ..io import write_csv, write_text

N_BOOT = 2000
SEED = 20240607
LEVEL = 0.95
REQUIRED = ("instance_id", "planner", "success", "solved_by", "escalated", "runtime_ms", "s2_ms", "quality",
            "quality_authors")

# ------------------------------------------------------------------ the paper's published numbers
# Typed from the paper (Dual Process Motion Planning, Tables 2, 3 and 5), NOT computed here: they
# are the reference our numbers are compared with in comparison.md.
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "NN": dict(success_pct=36.4, rt_mean_ms=230, rt_p90_ms=305, q_mean=0.601, q_p90=0.817, s1_solves=182, s2_solves=0),
    "CBF": dict(success_pct=82.0, rt_mean_ms=657, rt_p90_ms=1448, q_mean=0.795, q_p90=0.844, s1_solves=0, s2_solves=475),
    "MPC": dict(success_pct=84.8, rt_mean_ms=5708, rt_p90_ms=7092, q_mean=0.844, q_p90=0.875, s1_solves=0, s2_solves=496),
    "DMP-CBF": dict(success_pct=84.1, rt_mean_ms=983, rt_p90_ms=2279, q_mean=0.734, q_p90=0.850, s1_solves=204, s2_solves=217),
    "DMP-MPC": dict(success_pct=85.1, rt_mean_ms=4979, rt_p90_ms=8086, q_mean=0.780, q_p90=0.877, s1_solves=141, s2_solves=285),
    "DMP-Warm": dict(success_pct=83.6, rt_mean_ms=5008, rt_p90_ms=8161, q_mean=0.782, q_p90=0.877, s1_solves=140, s2_solves=278),
}
PAPER_FAMILIES = ("LS", "DC", "SW", "MB", "LSM", "BT")
_P3 = {
    "success_pct": {
        "NN": (82.8, 74.4, 12.0, 19.2, 13.0, 17.0), "CBF": (96.0, 94.0, 59.7, 65.0, 98.2, 78.8),
        "MPC": (98.2, 94.0, 77.5, 69.5, 76.2, 93.2), "DMP-CBF": (97.0, 94.8, 65.6, 70.0, 98.2, 79.2),
        "DMP-MPC": (98.2, 95.2, 77.8, 69.6, 76.6, 93.4), "DMP-Warm": (98.2, 95.2, 77.2, 67.8, 74.6, 88.8)},
    "rt_mean_ms": {
        "NN": (112, 135, 230, 255, 460, 185), "CBF": (121, 234, 934, 961, 1258, 437),
        "MPC": (3439, 3688, 4886, 6140, 12316, 3781), "DMP-CBF": (349, 449, 1131, 1212, 1974, 783),
        "DMP-MPC": (1473, 1670, 4866, 5988, 12490, 3385), "DMP-Warm": (1440, 1715, 4909, 6048, 12458, 3476)},
    "q_mean": {
        "NN": (0.781, 0.750, 0.580, 0.484, 0.425, 0.586), "CBF": (0.817, 0.817, 0.778, 0.772, 0.801, 0.787),
        "MPC": (0.860, 0.861, 0.836, 0.826, 0.827, 0.853), "DMP-CBF": (0.794, 0.763, 0.696, 0.679, 0.741, 0.729),
        "DMP-MPC": (0.761, 0.716, 0.793, 0.802, 0.817, 0.792), "DMP-Warm": (0.762, 0.709, 0.814, 0.790, 0.817, 0.796)},
}
PAPER_TABLE3: dict[str, dict[str, dict[str, float]]] = {
    m: {p: dict(zip(PAPER_FAMILIES, v)) for p, v in rows.items()} for m, rows in _P3.items()}
PAPER_TABLE5: dict[str, dict[str, float]] = {
    "LS": dict(n=137, cold_s=3.489, warm_s=3.492, delta_s=-0.003, s2_solves_cold=128, s2_solves_warm=128),
    "DC": dict(n=150, cold_s=3.764, warm_s=3.771, delta_s=-0.007, s2_solves_cold=126, s2_solves_warm=126),
    "SW": dict(n=449, cold_s=4.813, warm_s=4.803, delta_s=0.010, s2_solves_cold=339, s2_solves_warm=337),
    "MB": dict(n=461, cold_s=5.935, warm_s=6.067, delta_s=-0.133, s2_solves_cold=310, s2_solves_warm=300),
    "LSM": dict(n=477, cold_s=11.096, warm_s=11.057, delta_s=0.040, s2_solves_cold=370, s2_solves_warm=362),
    "BT": dict(n=364, cold_s=3.870, warm_s=4.001, delta_s=-0.131, s2_solves_cold=331, s2_solves_warm=311),
}


# ------------------------------------------------------------------ intervals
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


def _ratio_of_means(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Family-averaged mean of a over family-averaged mean of b (Table 2's averaging)."""
    return np.nanmean(a, axis=0) / np.nanmean(b, axis=0)


def _mean_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.nanmean(a - b, axis=0)


# ------------------------------------------------------------------ cells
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


def _rate_cell(k: int, n: int, scale: float, decimals: int) -> Cell:
    lo, hi = wilson_interval(k, n)
    v = k / n if n else math.nan
    return Cell(scale * v, scale * lo, scale * hi, decimals)


def _boot_cell(values: np.ndarray, stat: str, decimals: int | None) -> Cell:
    return Cell(point(values, stat), *bootstrap_ci(values, stat), decimals)


def _macro_cell(groups: list[np.ndarray], stat: str, decimals: int | None) -> Cell:
    return Cell(macro_point(groups, stat), *macro_bootstrap_ci(groups, stat), decimals)


# ------------------------------------------------------------------ loading
def result_path(results_dir: str | Path, family: str, planner: str) -> Path:
    return Path(results_dir) / family / f"{planner}.parquet"


def _bool(s: pd.Series) -> np.ndarray:
    if s.dtype == object:
        return s.map(lambda v: str(v).strip().lower() in ("true", "1", "yes") if isinstance(v, str) else bool(v)).to_numpy(bool)
    return s.fillna(False).astype(bool).to_numpy()


def load_results(results_dir: str | Path, families: Iterable[str], planners: Iterable[str],
                 first: int | None = None) -> dict[str, dict[str, pd.DataFrame]]:
    """family → planner → result frame, checked: every file exists, has the
    needed columns, one row per instance, the right planner, and all planners
    of a family cover the same instances (a table must compare like with like).
    ``first``: keep each file's first N instances (in instance order), for a table
    with a study evaluated on the leading eval instances only (``eval_count``)."""
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for fam in families:
        out[fam] = {}
        ids0: tuple[str, set] | None = None
        for pl in planners:
            p = result_path(results_dir, fam, pl)
            if not p.is_file():
                raise FileNotFoundError(f"missing result file {p} (family {fam}, planner {pl}); "
                                        f"run the evaluation for it first")
            df = pd.read_parquet(p)
            miss = [c for c in REQUIRED if c not in df.columns]
            if miss:
                raise ValueError(f"{p}: missing result columns {miss}")
            if df["instance_id"].duplicated().any():
                dup = df.loc[df["instance_id"].duplicated(), "instance_id"].iloc[0]
                raise ValueError(f"{p}: instance {dup} appears more than once (one row per instance expected)")
            bad = set(df["planner"].astype(str)) - {pl}
            if bad:
                raise ValueError(f"{p}: rows of planner {sorted(bad)} in the file of planner {pl}")
            if len(df) == 0:
                raise ValueError(f"{p}: no rows")
            if first is not None:
                df = df.sort_values("instance_id").head(first)
            df = df.copy()
            df["success"] = _bool(df["success"])
            df["escalated"] = _bool(df["escalated"])
            ids = set(df["instance_id"])
            if ids0 is None:
                ids0 = (pl, ids)
            elif ids != ids0[1]:
                raise ValueError(f"family {fam}: {pl} covers {len(ids)} instances, {ids0[0]} {len(ids0[1])}, "
                                 f"{len(ids ^ ids0[1])} differ (e.g. {sorted(ids ^ ids0[1])[0]}); "
                                 f"tables need the same instances for every planner")
            out[fam][pl] = df.sort_values("instance_id").reset_index(drop=True)
    return out


def _q(df: pd.DataFrame, column: str = "quality") -> np.ndarray:
    """Quality of successful rollouts, NaN elsewhere."""
    return np.where(df["success"].to_numpy(bool), df[column].to_numpy(float), np.nan)


def _qa(df: pd.DataFrame) -> np.ndarray:
    """Q with the authors' clearance term (bare centre distance / r_body)."""
    return _q(df, "quality_authors")


# ------------------------------------------------------------------ the tables
TABLE2_METRICS = (  # key, header, column → values, statistic, decimals
    ("success_pct", "Succ. (%)", lambda d: d["success"].to_numpy(float), "pct", 1),
    ("rt_mean_ms", "Mean RT (ms)", lambda d: d["runtime_ms"].to_numpy(float), "mean", None),
    ("rt_p90_ms", "P90 RT (ms)", lambda d: d["runtime_ms"].to_numpy(float), "p90", None),
    ("q_mean", "Mean Q", _q, "mean", 3),
    ("q_p90", "P90 Q", _q, "p90", 3),
    ("q_authors_mean", "Mean Q (authors' η_clear)", _qa, "mean", 3),
    ("s1_solves", "S1 solves", lambda d: (d["solved_by"] == "S1").to_numpy(float), "sum", 1),
    ("s2_solves", "S2 solves", lambda d: (d["solved_by"] == "S2").to_numpy(float), "sum", 1),
)
TABLE3_METRICS = (("success_pct", "Success rate (%)"), ("rt_mean_ms", "Mean planning runtime (ms)"),
                  ("q_mean", "Mean trajectory quality Q"),
                  ("q_authors_mean", "Mean trajectory quality Q, the authors' η_clear"))


def table2(res: dict[str, dict[str, pd.DataFrame]], planners: Sequence[str]) -> dict[str, dict[str, Cell]]:
    """planner → metric → Cell, macro-averaged over the families in res."""
    fams = list(res)
    return {pl: {key: _macro_cell([f(res[fam][pl]) for fam in fams], stat, dec)
                 for key, _, f, stat, dec in TABLE2_METRICS} for pl in planners}


def table3(res: dict[str, dict[str, pd.DataFrame]], planners: Sequence[str]) -> dict[str, dict[str, dict[str, Cell]]]:
    """metric → planner → family → Cell."""
    out: dict[str, dict[str, dict[str, Cell]]] = {m: {pl: {} for pl in planners} for m, _ in TABLE3_METRICS}
    for pl in planners:
        for fam, by in res.items():
            d = by[pl]
            s = d["success"].to_numpy(bool)
            out["success_pct"][pl][fam] = _rate_cell(int(s.sum()), len(s), 100.0, 1)
            out["rt_mean_ms"][pl][fam] = _boot_cell(d["runtime_ms"].to_numpy(float), "mean", None)
            out["q_mean"][pl][fam] = _boot_cell(_q(d), "mean", 3)
            out["q_authors_mean"][pl][fam] = _boot_cell(_qa(d), "mean", 3)
    return out


def versus_s2(res: dict[str, dict[str, pd.DataFrame]], pairs: Sequence[tuple[str, str]]) -> dict:
    """(dual, s2) -> {'ratio': family/macro -> Cell, 'success_diff': ...}: the mean-runtime
    ratio dual / S2 alone and the success difference dual − S2 (percentage points),
    per family and macro-averaged, by the paired, family-stratified bootstrap."""
    fams = list(res)
    out = {}
    for dual, s2 in pairs:
        rt = {f: (res[f][dual]["runtime_ms"].to_numpy(float), res[f][s2]["runtime_ms"].to_numpy(float)) for f in fams}
        # the same ratio of CPU times: robust to other work sharing the machine (results
        # without the column, written before it existed, give NaN)
        cpu = {f: tuple(res[f][p]["cpu_ms"].to_numpy(float) if "cpu_ms" in res[f][p] else
                        np.full(len(res[f][p]), np.nan) for p in (dual, s2)) for f in fams}
        ok = {f: (100.0 * res[f][dual]["success"].to_numpy(float), 100.0 * res[f][s2]["success"].to_numpy(float))
              for f in fams}
        cells = {"ratio": {}, "cpu_ratio": {}, "success_diff": {},
                 "n": {f: len(res[f][dual]) for f in fams} | {"macro": sum(len(res[f][dual]) for f in fams)}}
        for key, data, fn, dec in (("ratio", rt, _ratio_of_means, 3), ("cpu_ratio", cpu, _ratio_of_means, 3),
                                   ("success_diff", ok, _mean_difference, 1)):
            for f in fams:
                cells[key][f] = Cell(*paired_bootstrap([data[f]], fn), dec)
            cells[key]["macro"] = Cell(*paired_bootstrap([data[f] for f in fams], fn), dec)
        out[dual, s2] = cells
    return out


def warmstart_pairs(cold: pd.DataFrame, warm: pd.DataFrame) -> pd.DataFrame:
    """The instances escalated (S2 called) by both arms, with both S2 times and outcomes."""
    c = cold.loc[cold["escalated"], ["instance_id", "s2_ms", "solved_by"]]
    w = warm.loc[warm["escalated"], ["instance_id", "s2_ms", "solved_by"]]
    return c.merge(w, on="instance_id", suffixes=("_cold", "_warm")).sort_values("instance_id")


def table5(res: dict[str, dict[str, pd.DataFrame]], cold: str, warm: str) -> dict[str, dict[str, Cell]]:
    """family → n, cold_s, warm_s, delta_s, s2_solves_cold, s2_solves_warm."""
    out = {}
    for fam, by in res.items():
        m = warmstart_pairs(by[cold], by[warm])
        n = len(m)
        cs, ws = m["s2_ms_cold"].to_numpy(float) / 1e3, m["s2_ms_warm"].to_numpy(float) / 1e3
        kc, kw = int((m["solved_by_cold"] == "S2").sum()), int((m["solved_by_warm"] == "S2").sum())
        out[fam] = {
            "n": Cell(float(n), math.nan, math.nan, 0),
            "cold_s": _boot_cell(cs, "mean", 3),
            "warm_s": _boot_cell(ws, "mean", 3),
            "delta_s": _boot_cell(cs - ws, "mean", 3),  # paired: the same resampled instances
            "s2_solves_cold": _rate_cell(kc, n, float(n), 0),
            "s2_solves_warm": _rate_cell(kw, n, float(n), 0),
        }
    return out


TABLE5_COLUMNS = (("n", "n"), ("cold_s", "Cold (s)"), ("warm_s", "Warm (s)"), ("delta_s", "Δ (s)"),
                  ("s2_solves_cold", "S2 solves cold"), ("s2_solves_warm", "S2 solves warm"))


# ------------------------------------------------------------------ writers
def _tex_escape(s: str) -> str:
    return (s.replace("\\", "\\textbackslash{}").replace("&", "\\&").replace("%", "\\%")
            .replace("_", "\\_").replace("#", "\\#").replace("Δ", "$\\Delta$"))


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _tex_table(caption: str, header: list[str], blocks: list[tuple[str | None, list[list[str]]]]) -> str:
    """A booktabs tabular; blocks are (title or None, rows), rows already LaTeX."""
    ncol = len(header)
    lines = ["\\begin{table}[t]", "\\centering", "\\small", f"\\caption{{{_tex_escape(caption)}}}",
             "\\resizebox{\\linewidth}{!}{", "\\begin{tabular}{l" + "c" * (ncol - 1) + "}", "\\toprule",
             " & ".join(f"\\textbf{{{_tex_escape(h)}}}" for h in header) + " \\\\", "\\midrule"]
    for i, (title, rows) in enumerate(blocks):
        if i:
            lines.append("\\midrule")
        if title:
            lines.append(f"\\multicolumn{{{ncol}}}{{l}}{{\\emph{{{_tex_escape(title)}}}}} \\\\")
        lines += [" & ".join(r) + " \\\\" for r in rows]
    lines += ["\\bottomrule", "\\end{tabular}", "}", "\\end{table}", ""]
    return "\n".join(lines)


def _cells_csv(cells: dict[str, Cell]) -> dict[str, float]:
    row = {}
    for k, c in cells.items():
        row[k], row[f"{k}_lo"], row[f"{k}_hi"] = c.value, c.lo, c.hi
    return row


CI_NOTE = ("Brackets: 95 % CI (Wilson for a family's success rate and counts; percentile bootstrap, "
           f"{N_BOOT} resamples, seed {SEED}, for means and P90s; stratified by family for macro-averages).")


def _write(out_dir: Path, stem: str, md: str, csv: pd.DataFrame, tex: str) -> list[Path]:
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.csv", out_dir / f"{stem}.tex"]
    write_text(paths[0], md)  # atomic writes: a killed job leaves no half table
    write_csv(csv, paths[1])
    write_text(paths[2], tex)
    return paths


def _versus_md(vs: dict, fams: list[str], labels: dict[str, str]) -> str:
    """Each dual configuration against its S2 alone: runtime ratio and success difference."""
    if not vs:
        return ""
    header = ["Configuration", "vs", "n", "Statistic", "Macro"] + fams
    rows = []
    for (dual, s2), cells in vs.items():
        for key, what in (("ratio", "mean RT ratio"), ("cpu_ratio", "mean CPU-time ratio"),
                          ("success_diff", "Δ success (pp)")):
            rows.append([labels[dual], labels[s2], str(cells["n"]["macro"]), what, cells[key]["macro"].md()]
                        + [cells[key][f].md() for f in fams])
    return ("\n\n## Against System-2 alone\n\n" + _md_table(header, rows)
            + "\n\nn = the instances compared, over all families (a study evaluated on the first N eval "
            "instances of each family only, `eval_count`, is compared with its S2 on those). "
            "Ratio = mean runtime of the configuration / mean runtime of its S2 alone on the same instances "
            "(macro: the ratio of the family-averaged means); the CPU-time ratio is the same for the process's CPU "
            "time of each call (`cpu_ms`), which other work on the machine does not inflate; Δ success = its success − the S2's, in percentage "
            f"points. 95 % CIs by a paired, family-stratified bootstrap ({N_BOOT} resamples, seed {SEED}): each "
            "family's instances are resampled once for both planners.\n")


def _versus_csv(vs: dict, fams: list[str]) -> pd.DataFrame:
    rows = []
    for (dual, s2), cells in vs.items():
        for where in ["macro"] + fams:
            rows.append({"planner": dual, "versus": s2, "family": where, "n": cells["n"][where],
                         **_cells_csv({k: cells[k][where] for k in ("ratio", "cpu_ratio", "success_diff")})})
    return pd.DataFrame(rows)


def write_table2(t2: dict[str, dict[str, Cell]], res: dict, out_dir: Path, labels: dict[str, str],
                 vs: dict | None = None) -> list[Path]:
    fams = list(res)
    header = ["Method"] + [h for _, h, *_ in TABLE2_METRICS]
    keys = [k for k, *_ in TABLE2_METRICS]
    n = {fam: len(next(iter(res[fam].values()))) for fam in fams}
    md = (f"# Table 2: results macro-averaged over {len(fams)} families ({', '.join(fams)})\n\n"
          + _md_table(header, [[labels[pl]] + [t2[pl][k].md() for k in keys] for pl in t2])
          + f"\n\nInstances per family: {', '.join(f'{f} {n[f]}' for f in fams)}. Q over successful rollouts only "
          "(ours: η_clear = the disc's gap / r_body; the authors': the centre distance / r_body, which is 1 for "
          "every strict success); S1/S2 solves are mean per-family counts.\n" + CI_NOTE + "\n"
          + _versus_md(vs or {}, fams, labels))
    csv = pd.DataFrame([{"planner": pl, "label": labels[pl], "families": " ".join(fams),
                         "n_instances": sum(n.values()), **_cells_csv(t2[pl])} for pl in t2])
    tex = _tex_table(f"Aggregate results averaged over {len(fams)} families (95 % CI in brackets).", header,
                     [(None, [[_tex_escape(labels[pl])] + [t2[pl][k].tex() for k in keys] for pl in t2])])
    paths = _write(out_dir, "table2", md, csv, tex)
    if vs:
        p = out_dir / "table2_versus_s2.csv"
        write_text(p, _versus_csv(vs, fams).to_csv(index=False))
        paths.append(p)
    return paths


def write_table3(t3: dict, res: dict, out_dir: Path, labels: dict[str, str]) -> list[Path]:
    fams = list(res)
    planners = list(t3["success_pct"])
    header = ["Method"] + fams
    md = ["# Table 3: per-family results\n"]
    blocks = []
    for key, title in TABLE3_METRICS:
        md += [f"## {title}\n", _md_table(header, [[labels[pl]] + [t3[key][pl][f].md() for f in fams]
                                                    for pl in planners]), ""]
        blocks.append((title, [[_tex_escape(labels[pl])] + [t3[key][pl][f].tex() for f in fams] for pl in planners]))
    n = {fam: len(next(iter(res[fam].values()))) for fam in fams}
    md.append(f"Instances per family: {', '.join(f'{f} {n[f]}' for f in fams)}. " + CI_NOTE + "\n")
    rows = []
    for pl in planners:
        for f in fams:
            d = res[f][pl]
            rows.append({"planner": pl, "label": labels[pl], "family": f, "n": len(d),
                         "n_success": int(d["success"].sum()),
                         **_cells_csv({k: t3[k][pl][f] for k, _ in TABLE3_METRICS})})
    tex = _tex_table("Per-family results (95 % CI in brackets).", header, blocks)
    return _write(out_dir, "table3", "\n".join(md), pd.DataFrame(rows), tex)


def write_table5(t5s: dict[tuple[str, str], dict], out_dir: Path, labels: dict[str, str]) -> list[Path]:
    """One block per (cold, warm) pair of configurations."""
    header = ["Family"] + [h for _, h in TABLE5_COLUMNS]
    keys = [k for k, _ in TABLE5_COLUMNS]
    md = ["# Table 5: warm-start ablation (instances escalated by both configurations of a pair)\n"]
    blocks, rows = [], []
    for (cold, warm), t5 in t5s.items():
        title = f"{labels[warm]} against {labels[cold]}"
        md += [f"## {title}\n", _md_table(header, [[f] + [t5[f][k].md() for k in keys] for f in t5]), ""]
        blocks.append((title, [[f] + [t5[f][k].tex() for k in keys] for f in t5]))
        rows += [{"cold": cold, "warm": warm, "family": f, **_cells_csv(t5[f])} for f in t5]
    md.append("Times: mean S2 time per escalated instance (s); Δ = cold − warm (paired bootstrap); "
              "S2 solves: successful fallbacks.\n" + CI_NOTE + "\n")
    tex = _tex_table("Warm-start ablation on instances escalated by both configurations of a pair "
                     "(95 % CI in brackets).", header, blocks)
    return _write(out_dir, "table5", "\n".join(md), pd.DataFrame(rows), tex)
def _cmp(ours: Cell, paper: float | None) -> list[str]:
    if paper is None or not math.isfinite(ours.value):
        return [ours.md(), "—" if paper is None else f"{paper:g}", "—", "—"]
    diff = Cell(ours.value - paper, math.nan, math.nan, ours.decimals)
    inside = "yes" if (math.isfinite(ours.lo) and ours.lo <= paper <= ours.hi) else "no"
    d = diff.md()
    return [ours.md(), f"{paper:g}", ("+" + d) if ours.value - paper > 0 else d, inside]


def _paper_versus(dual: str, s2: str, where: str) -> dict[str, float]:
    """The paper's runtime ratio and success difference of its rows ``dual`` and ``s2``
    (macro from Table 2, a family from Table 3); empty when the paper has no such rows."""
    if dual not in PAPER_TABLE2 or s2 not in PAPER_TABLE2:
        return {}
    if where == "macro":
        d, b = PAPER_TABLE2[dual], PAPER_TABLE2[s2]
        return {"ratio": d["rt_mean_ms"] / b["rt_mean_ms"], "success_diff": d["success_pct"] - b["success_pct"]}
    if where not in PAPER_FAMILIES:
        return {}
    rt, ok = PAPER_TABLE3["rt_mean_ms"], PAPER_TABLE3["success_pct"]
    return {"ratio": rt[dual][where] / rt[s2][where], "success_diff": ok[dual][where] - ok[s2][where]}


def write_comparison(t2: dict, t3: dict, t5s: dict, vs: dict, res: dict, out_dir: Path,
                     reg: dict[str, Configuration]) -> Path:
    """Each configuration with a ``compare`` row beside the paper's published numbers
    (both profiles, ours and the paper's, against the same paper row)."""
    fams = list(res)
    label = {n: c.label for n, c in reg.items()}
    cmp_of = {n: c.compare for n, c in reg.items() if c.compare and n in t2}
    L = ["# Our results beside the paper's",
         "",
         "The **paper** columns are the published numbers of DualMP Tables 2, 3 and 5, typed from the "
         "paper (`dualmp.reports.tables.PAPER_TABLE*`); they are not computed here. **Ours** are computed "
         "from `data/results`, with 95 % CIs. Diff = ours − paper; \"in CI\" says whether the paper's "
         "value lies inside our interval. Each configuration is set beside the paper row named by its "
         "registry entry's `compare` (the paper profile's rows, e.g. DMP-MPC (paper), and ours, e.g. "
         "DMP-MPC, beside the same paper row).",
         "",
         "Expect differences: our success is strict (swept robot disc on every segment, nothing appended; "
         "docs/deviations.md), our instances are all solvable, our η_clear measures the disc's gap (the "
         "\"authors' η_clear\" rows use their centre-distance definition, which is what their Q measured), "
         "and runtimes come from a 2-core machine (the paper: a 40-core Xeon).",
         ""]
    if tuple(fams) != PAPER_FAMILIES:
        L += [f"**Families differ**: ours {', '.join(fams)}, the paper's {', '.join(PAPER_FAMILIES)}; "
              "the Table 2 macro-averages are not like for like.", ""]
    sizes = sorted({len(next(iter(res[f].values()))) for f in fams})
    if sizes != [500]:
        L += [f"**Instances per family**: ours {', '.join(map(str, sizes))}, the paper's 500; the S1/S2 solve "
              "counts (and Table 5's n and solves) compare only as fractions of that.", ""]

    def paper_value(table: dict, row: str, key: str) -> float | None:
        return table.get(row, {}).get("q_mean" if key == "q_authors_mean" else key)

    L += ["## Table 2 (macro-average over families)", ""]
    rows = []
    for pl, row in cmp_of.items():
        for key, head, *_ in TABLE2_METRICS:
            rows.append([label[pl], row, head] + _cmp(t2[pl][key], paper_value(PAPER_TABLE2, row, key)))
    L += [_md_table(["Method", "Paper row", "Metric", "Ours", "Paper", "Diff", "in CI"], rows), "",
          "The paper's Mean Q is compared twice: with our η_clear and with the authors' definition.",
          "Note: the paper's S2 solves for CBF (475) and MPC (496) exceed 500 × their success rates "
          "(410 and 424); the paper's counts are internally inconsistent there, while the DMP rows add up.", ""]
    pairs = [(d, b) for (d, b) in vs if d in cmp_of and b in cmp_of]
    if pairs:
        L += ["## Against System-2 alone (runtime ratio, success difference)", ""]
        rows = []
        for d, b in pairs:
            for where in ["macro"] + fams:
                paper = _paper_versus(cmp_of[d], cmp_of[b], where)
                for key, head in (("ratio", "mean RT ratio"), ("success_diff", "Δ success (pp)")):
                    rows.append([label[d], label[b], where, head] + _cmp(vs[d, b][key][where], paper.get(key)))
        L += [_md_table(["Method", "vs", "Family", "Statistic", "Ours", "Paper", "Diff", "in CI"], rows), "",
              "Paper ratios are the ratios of the paper's mean runtimes (Tables 2 and 3); paired "
              "family-stratified bootstrap CIs for ours.", ""]
    L += ["## Table 3 (per family)", ""]
    for key, title in TABLE3_METRICS:
        rows = []
        for pl, row in cmp_of.items():
            for f in fams:
                paper_key = "q_mean" if key == "q_authors_mean" else key
                rows.append([label[pl], f] + _cmp(t3[key][pl][f], PAPER_TABLE3[paper_key].get(row, {}).get(f)))
        L += [f"### {title}", "", _md_table(["Method", "Family", "Ours", "Paper", "Diff", "in CI"], rows), ""]
    for (cold, warm), t5 in t5s.items():
        if reg[warm].compare != "DMP-Warm":
            continue
        L += [f"## Table 5 (warm-start ablation): {label[warm]} against {label[cold]}", ""]
        rows = []
        for f in t5:
            for key, head in TABLE5_COLUMNS:
                rows.append([f, head] + _cmp(t5[f][key], PAPER_TABLE5.get(f, {}).get(key)))
        L += [_md_table(["Family", "Column", "Ours", "Paper", "Diff", "in CI"], rows), "",
              "n depends on how often S1 is rejected, so the cold/warm times are compared over different "
              "instance sets from the paper's.", ""]
    p = out_dir / "comparison.md"
    write_text(p, "\n".join(L))
    return p


def build_tables(results_dir: str | Path, out_dir: str | Path, families: Sequence[str],
                 reg: dict[str, Configuration], planners: Sequence[str] | None = None) -> list[Path]:
    """Tables 2, 3 and 5 (Markdown, CSV, LaTeX), Table 2's comparison of each dual
    configuration with its S2 alone, and comparison.md, for the registry's
    configurations (or the named subset, in registry order); returns the paths.
    Table 5 has one block per warm-starting configuration whose cold twin is
    evaluated too, and is left out when there is none."""
    families = list(families)
    unknown = sorted(set(planners or ()) - set(reg))
    if unknown:
        raise ValueError(f"not in the configuration registry: {', '.join(unknown)}")
    planners = [n for n in reg if planners is None or n in set(planners)]
    if not families or not planners:
        raise ValueError("build_tables needs at least one family and one configuration")
    # the studies (eval_count: the first N eval instances only) are left out of Tables 2, 3
    # and 5; their comparison with their S2 alone is made on their own instances
    studies = [n for n in planners if reg[n].eval_count is not None]
    planners = [n for n in planners if n not in studies]
    if not planners:
        raise ValueError("build_tables needs at least one configuration evaluated on the whole eval split")
    res = load_results(results_dir, families, planners)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sub = {n: reg[n] for n in planners}
    labels = {n: c.label for n, c in reg.items()}
    vs_pairs = [(n, p.name) for n, c in sub.items() if (p := s2_partner(c, sub)) is not None]
    t5_pairs = [(p.name, n) for n, c in sub.items() if (p := cold_partner(c, sub)) is not None]
    t2, t3, vs = table2(res, planners), table3(res, planners), versus_s2(res, vs_pairs)
    by_count: dict[int | None, list[tuple[str, str]]] = {}  # each S2 file read once per study count
    for n in studies:
        if (p := s2_partner(reg[n], reg)) is not None:
            by_count.setdefault(shared_count(reg, (n, p.name)), []).append((n, p.name))
    for count, pairs in by_count.items():
        names = list(dict.fromkeys(x for pair in pairs for x in pair))
        vs |= versus_s2(load_results(results_dir, families, names, first=count), pairs)
    paths = write_table2(t2, res, out, labels, vs) + write_table3(t3, res, out, labels)
    t5s = {(c, w): table5(res, c, w) for c, w in t5_pairs}
    if t5s:
        paths += write_table5(t5s, out, labels)
    paths.append(write_comparison(t2, t3, t5s, vs, res, out, sub))
    return paths
