"""Uncertainty of the continual-learning quality curve, for the Figs. CL bands.

Why: Table 4 carries Wilson intervals for success but none for the mean Q of
S1's successes; a band drawn without one would be invented.  This adds
``q_{stage}_lo/_hi`` (95 % percentile bootstrap of the mean Q over the
stage's successful probe rollouts, ``stats.bootstrap_ci``) to a copy of the
table4 frame for the figures only; columns table4 already has are kept.
"""
from __future__ import annotations

from typing import Sequence

import pandas as pd

from .stats import bootstrap_ci


def with_q_intervals(t4: pd.DataFrame, probes: dict[tuple[str, str], pd.DataFrame],
                     stages: Sequence[str]) -> pd.DataFrame:
    """A copy of ``t4`` with the Q intervals per stage (NaN where a stage has no success)."""
    out = t4.copy()
    for st in stages:
        lo_col, hi_col = f"q_{st}_lo", f"q_{st}_hi"
        if lo_col in out.columns and hi_col in out.columns:
            continue
        lo, hi = [], []
        for r in out.itertuples(index=False):
            d = probes[(r.family, r.teacher)]
            d = d[(d["stage"] == st) & d["success"].astype(bool)]
            a, b = bootstrap_ci(d["quality"].to_numpy(float), "mean")
            lo.append(a)
            hi.append(b)
        out[lo_col], out[hi_col] = lo, hi
    return out
