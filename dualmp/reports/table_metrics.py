"""The metrics of Tables 2, 3 and 5 and their cells, computed from the result frames.

* Table 2 — macro-average over families (the paper's averaging: its NN success
  36.4 % is the mean of the six per-family rates): success %, mean and P90
  runtime, mean and P90 quality Q (successful rollouts only), S1 / S2 solves
  (mean per-family counts, comparable to the paper's per-500 counts).
* Table 3 — per family: success %, mean runtime, mean Q.
* Table 5 — warm-start ablation on the instances escalated (S2 called) by both
  a warm-starting configuration and its cold twin: n, mean cold / warm S2 time
  (s), Δ = cold − warm (paired: the same resampled instances), S2 solves.

Q statistics ignore failed rollouts (NaN quality); a family without any success
drops out of a Q macro-average, as does a resample of it that draws no success.
"""
from __future__ import annotations

import math
from typing import Sequence

import pandas as pd

from .cells import Cell, boot_cell, macro_cell, rate_cell
from .load import authors_quality, success_values


TABLE2_METRICS = (  # key, header, column → values, statistic, decimals
    ("success_pct", "Succ. (%)", lambda d: d["success"].to_numpy(float), "pct", 1),
    ("rt_mean_ms", "Mean RT (ms)", lambda d: d["runtime_ms"].to_numpy(float), "mean", None),
    ("rt_p90_ms", "P90 RT (ms)", lambda d: d["runtime_ms"].to_numpy(float), "p90", None),
    ("q_mean", "Mean Q", success_values, "mean", 3),
    ("q_p90", "P90 Q", success_values, "p90", 3),
    ("q_authors_mean", "Mean Q (authors' η_clear)", authors_quality, "mean", 3),
    ("s1_solves", "S1 solves", lambda d: (d["solved_by"] == "S1").to_numpy(float), "sum", 1),
    ("s2_solves", "S2 solves", lambda d: (d["solved_by"] == "S2").to_numpy(float), "sum", 1),
)
TABLE3_METRICS = (("success_pct", "Success rate (%)"), ("rt_mean_ms", "Mean planning runtime (ms)"),
                  ("q_mean", "Mean trajectory quality Q"),
                  ("q_authors_mean", "Mean trajectory quality Q, the authors' η_clear"))


def table2(res: dict[str, dict[str, pd.DataFrame]], planners: Sequence[str]) -> dict[str, dict[str, Cell]]:
    """planner → metric → Cell, macro-averaged over the families in res."""
    fams = list(res)
    return {pl: {key: macro_cell([f(res[fam][pl]) for fam in fams], stat, dec)
                 for key, _, f, stat, dec in TABLE2_METRICS} for pl in planners}


def table3(res: dict[str, dict[str, pd.DataFrame]], planners: Sequence[str]) -> dict[str, dict[str, dict[str, Cell]]]:
    """metric → planner → family → Cell."""
    out: dict[str, dict[str, dict[str, Cell]]] = {m: {pl: {} for pl in planners} for m, _ in TABLE3_METRICS}
    for pl in planners:
        for fam, by in res.items():
            d = by[pl]
            s = d["success"].to_numpy(bool)
            out["success_pct"][pl][fam] = rate_cell(int(s.sum()), len(s), 100.0, 1)
            out["rt_mean_ms"][pl][fam] = boot_cell(d["runtime_ms"].to_numpy(float), "mean", None)
            out["q_mean"][pl][fam] = boot_cell(success_values(d), "mean", 3)
            out["q_authors_mean"][pl][fam] = boot_cell(authors_quality(d), "mean", 3)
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
            "cold_s": boot_cell(cs, "mean", 3),
            "warm_s": boot_cell(ws, "mean", 3),
            "delta_s": boot_cell(cs - ws, "mean", 3),  # paired: the same resampled instances
            "s2_solves_cold": rate_cell(kc, n, float(n), 0),
            "s2_solves_warm": rate_cell(kw, n, float(n), 0),
        }
    return out


TABLE5_COLUMNS = (("n", "n"), ("cold_s", "Cold (s)"), ("warm_s", "Warm (s)"), ("delta_s", "Δ (s)"),
                  ("s2_solves_cold", "S2 solves cold"), ("s2_solves_warm", "S2 solves warm"))
