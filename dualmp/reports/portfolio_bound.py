"""How close a portfolio MC can come to its target, from the result rows.

The target asks the portfolio (DMP-CBF's S1 and MC, CBF or MPC per escalated
instance) for DMP-MPC's success at DMP-CBF's runtime.  Whether that is reachable
at all is read off an *oracle* that knows each instance's outcomes beforehand
and uses the same parts:

* where DMP-CBF succeeds, the oracle is DMP-CBF (same S1, same call);
* where DMP-CBF fails and MPC alone solves the instance from the start, the
  oracle calls MPC instead of CBF: DMP-CBF's time less its S2 time plus MPC
  alone's time;
* where both fail, it calls no S2: DMP-CBF's time less its S2 time.

Its success is DMP-CBF's or MPC alone's.  It is an estimate, not a strict
bound: the MC's own MPC call starts with less budget left than MPC alone, and
DMP-MPC can solve an instance that neither does (its S1 is MPC-taught).  Read
with the portfolio's measured row beside it, it says how much of the gap a
better choice could close and how much no choice can.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..io import write_csv, write_text
from .cells import Cell
from .load import load_results
from .render import md_table
from .stats import paired_bootstrap

ARMS = ("DMP-CBF", "DMP-MPC", "DMP-Portfolio")
PLANNERS = (*ARMS, "MPC")
COLUMNS = ("family", "n", *(f"{a}_{c}" for a in (*ARMS, "oracle") for c in ("success_pct", "rt_mean_ms")),
           "portfolio_x_faster", "portfolio_x_lo", "portfolio_x_hi", "oracle_x_faster", "oracle_x_lo", "oracle_x_hi",
           "mpc_calls_needed")


def oracle(dmp_cbf: pd.DataFrame, mpc: pd.DataFrame) -> pd.DataFrame:
    """Per instance (aligned rows of DMP-CBF and MPC alone): the oracle's success and runtime (ms)."""
    if not np.array_equal(dmp_cbf["instance_id"].to_numpy(), mpc["instance_id"].to_numpy()):
        raise ValueError("DMP-CBF and MPC rows must cover the same instances in the same order")
    ok_c = dmp_cbf["success"].to_numpy(bool)
    ok_m = mpc["success"].to_numpy(bool)
    rt = dmp_cbf["runtime_ms"].to_numpy(float)
    s2 = np.nan_to_num(dmp_cbf["s2_ms"].to_numpy(float))
    call_mpc = ~ok_c & ok_m
    none = ~ok_c & ~ok_m
    rt = np.where(call_mpc, rt - s2 + mpc["runtime_ms"].to_numpy(float), np.where(none, rt - s2, rt))
    return pd.DataFrame({"instance_id": dmp_cbf["instance_id"].to_numpy(), "success": ok_c | ok_m,
                         "runtime_ms": rt, "call_mpc": call_mpc})


def _x_faster(target: np.ndarray, cbf: np.ndarray, mpc: np.ndarray) -> np.ndarray:
    """Family-averaged mean runtime of the target over the faster arm's (the smaller mean)."""
    return np.nanmean(target, axis=0) / np.minimum(np.nanmean(cbf, axis=0), np.nanmean(mpc, axis=0))


def portfolio_bound(results_dir: str | Path, families: Sequence[str]) -> pd.DataFrame:
    """One row per family and a macro row (means over families, the ratio of the
    family-averaged means with a family-stratified paired bootstrap interval)."""
    res = load_results(results_dir, families, PLANNERS)
    rows, runtimes = [], []
    for fam in families:
        r = res[fam]
        o = oracle(r["DMP-CBF"], r["MPC"])
        rts = [r[a]["runtime_ms"].to_numpy(float) for a in ARMS] + [o["runtime_ms"].to_numpy(float)]
        oks = [r[a]["success"].to_numpy(bool) for a in ARMS] + [o["success"].to_numpy(bool)]
        runtimes.append(rts)
        row = {"family": fam, "n": len(o), "mpc_calls_needed": int(o["call_mpc"].sum())}
        for name, rt, ok in zip((*ARMS, "oracle"), rts, oks):
            row[f"{name}_success_pct"] = 100 * ok.mean()
            row[f"{name}_rt_mean_ms"] = rt.mean()
        for key, j in (("portfolio", 2), ("oracle", 3)):
            row[f"{key}_x_faster"], row[f"{key}_x_lo"], row[f"{key}_x_hi"] = paired_bootstrap(
                [[rts[j], rts[0], rts[1]]], _x_faster)
        rows.append(row)
    macro = {"family": "macro", "n": sum(r["n"] for r in rows),
             "mpc_calls_needed": sum(r["mpc_calls_needed"] for r in rows)}
    for c in COLUMNS:
        if c.endswith(("_success_pct", "_rt_mean_ms")):
            macro[c] = float(np.mean([r[c] for r in rows]))
    for key, j in (("portfolio", 2), ("oracle", 3)):
        macro[f"{key}_x_faster"], macro[f"{key}_x_lo"], macro[f"{key}_x_hi"] = paired_bootstrap(
            [[rts[j], rts[0], rts[1]] for rts in runtimes], _x_faster)
    return pd.DataFrame([*rows, macro], columns=list(COLUMNS))


def write_portfolio_bound(df: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    out = Path(out_dir)
    head = ["family", "n", "success %: DMP-CBF / DMP-MPC / portfolio / oracle",
            "mean RT ms: DMP-CBF / DMP-MPC / portfolio / oracle",
            "portfolio / faster [95 % CI]", "oracle / faster [95 % CI]", "MPC calls the oracle makes"]
    body = []
    for d in df.to_dict("records"):
        body.append([d["family"], str(d["n"]),
                     " / ".join(f"{d[f'{a}_success_pct']:.1f}" for a in (*ARMS, "oracle")),
                     " / ".join(f"{d[f'{a}_rt_mean_ms']:.0f}" for a in (*ARMS, "oracle")),
                     *(Cell(d[f"{k}_x_faster"], d[f"{k}_x_lo"], d[f"{k}_x_hi"], 2).md()
                       for k in ("portfolio", "oracle")),
                     str(d["mpc_calls_needed"])])
    md = ("# The portfolio MC against an oracle over the same parts\n\n"
          "The portfolio's target: success >= the better of DMP-CBF and DMP-MPC in every family, mean runtime within "
          "10 % of the faster. The oracle knows each instance's outcomes: DMP-CBF where it succeeds, else MPC "
          "alone's call where that succeeds, else no S2 call (`dualmp.reports.portfolio_bound`). 'faster': the "
          "smaller mean runtime of DMP-CBF and DMP-MPC. Intervals: paired bootstrap over instances, stratified "
          "by family.\n\n" + md_table(head, body) + "\n")
    md_path, csv_path = out / "portfolio_bound.md", out / "portfolio_bound.csv"
    write_text(md_path, md)
    write_csv(df, csv_path)
    return [md_path, csv_path]
