"""Each dual configuration against its S2 alone, beside Table 2 (DMP-MPC against MPC).

Per family and macro-averaged: the mean-runtime ratio, the same ratio of CPU
times (which other work on the machine does not inflate) and the success
difference, by the paired, family-stratified bootstrap (each family's
instances resampled once for both planners).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from .cells import Cell, cells_csv
from .render import md_table
from .stats import N_BOOT, SEED, mean_difference, paired_bootstrap, ratio_of_means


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
        for key, data, fn, dec in (("ratio", rt, ratio_of_means, 3), ("cpu_ratio", cpu, ratio_of_means, 3),
                                   ("success_diff", ok, mean_difference, 1)):
            for f in fams:
                cells[key][f] = Cell(*paired_bootstrap([data[f]], fn), dec)
            cells[key]["macro"] = Cell(*paired_bootstrap([data[f] for f in fams], fn), dec)
        out[dual, s2] = cells
    return out


def versus_md(vs: dict, fams: list[str], labels: dict[str, str]) -> str:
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
    return ("\n\n## Against System-2 alone\n\n" + md_table(header, rows)
            + "\n\nn = the instances compared, over all families (a study evaluated on the first N eval "
            "instances of each family only, `eval_count`, is compared with its S2 on those). "
            "Ratio = mean runtime of the configuration / mean runtime of its S2 alone on the same instances "
            "(macro: the ratio of the family-averaged means); the CPU-time ratio is the same for the process's CPU "
            "time of each call (`cpu_ms`), which other work on the machine does not inflate; Δ success = its success − the S2's, in percentage "
            f"points. 95 % CIs by a paired, family-stratified bootstrap ({N_BOOT} resamples, seed {SEED}): each "
            "family's instances are resampled once for both planners.\n")


def versus_csv(vs: dict, fams: list[str]) -> pd.DataFrame:
    """table2_versus_s2.csv: one row per (configuration, family or macro)."""
    rows = []
    for (dual, s2), cells in vs.items():
        for where in ["macro"] + fams:
            rows.append({"planner": dual, "versus": s2, "family": where, "n": cells["n"][where],
                         **cells_csv({k: cells[k][where] for k in ("ratio", "cpu_ratio", "success_diff")})})
    return pd.DataFrame(rows)
