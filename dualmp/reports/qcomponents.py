"""The quality components table: mean η_path, η_smooth, η_clear and Q per planner and family.

Why: Q is a geometric mean, and which of its three terms pulls a planner down
(for S1: η_clear) is the interesting part, so it is a table built from the rows, not
numbers typed into docs/results.md.  Means are over the *successful* rollouts (Q and its
terms are NaN for failures), with the 95 % percentile-bootstrap intervals of
``stats.bootstrap_ci``; the "Macro" rows average the per-family means with the
stratified ``stats.macro_bootstrap_ci``, the same averaging as Table 2.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

from .cells import CI_NOTE, Cell
from .load import load_results, success_values
from .render import md_table, tex_escape, tex_table, write_md_csv_tex
from .stats import bootstrap_ci, macro_bootstrap_ci, macro_point, point

COMPONENTS = (("eta_path", "η_path"), ("eta_smooth", "η_smooth"), ("eta_clear", "η_clear"), ("quality", "Q"))
MACRO = "Macro"


def qcomponents(res: dict[str, dict[str, pd.DataFrame]], planners: Sequence[str]) -> pd.DataFrame:
    """One row per (planner, family) plus a ``Macro`` row per planner: n, the
    successes, each component's mean with its interval."""
    rows = []
    fams = list(res)
    for pl in planners:
        for fam in fams:
            d = res[fam][pl]
            row = {"planner": pl, "family": fam, "n": len(d), "n_success": int(d["success"].sum())}
            for col, _ in COMPONENTS:
                v = success_values(d, col)
                lo, hi = bootstrap_ci(v, "mean")
                row[col], row[f"{col}_lo"], row[f"{col}_hi"] = point(v, "mean"), lo, hi
            rows.append(row)
        row = {"planner": pl, "family": MACRO, "n": sum(len(res[f][pl]) for f in fams),
               "n_success": int(sum(res[f][pl]["success"].sum() for f in fams))}
        for col, _ in COMPONENTS:
            groups = [success_values(res[f][pl], col) for f in fams]
            lo, hi = macro_bootstrap_ci(groups, "mean")
            row[col], row[f"{col}_lo"], row[f"{col}_hi"] = macro_point(groups, "mean"), lo, hi
        rows.append(row)
    return pd.DataFrame(rows)


def _cell(r, col: str) -> Cell:
    return Cell(r[col], r[f"{col}_lo"], r[f"{col}_hi"], 3)


def write_qcomponents(df: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    header = ["Method", "Family", "n succ.", *[h for _, h in COMPONENTS]]
    md_rows, tex_blocks = [], []
    for pl, g in df.groupby("planner", sort=False):
        rows = [[str(pl), str(r["family"]), f"{int(r['n_success'])}/{int(r['n'])}",
                 *[_cell(r, c) for c, _ in COMPONENTS]] for _, r in g.iterrows()]
        md_rows += [r[:3] + [c.md() for c in r[3:]] for r in rows]
        tex_blocks.append((None, [[tex_escape(x) for x in r[:3]] + [c.tex() for c in r[3:]] for r in rows]))
    note = ("Means over successful rollouts only (Q and its terms are undefined for a failure); "
            f"'{MACRO}': the mean of the per-family means, as in Table 2. Q = (η_path · η_smooth · η_clear)^(1/3) "
            "per rollout, so the mean Q is not the geometric mean of the mean terms. " + CI_NOTE)
    md = ("# Quality components per planner and family\n\n" + md_table(header, md_rows) + "\n\n" + note + "\n")
    tex = tex_table("Mean quality components of successful rollouts (95 % CI in brackets).", header, tex_blocks)
    return write_md_csv_tex(Path(out_dir), "qcomponents", md, df, tex)


def build_qcomponents(results_dir: str | Path, out_dir: str | Path, families: Sequence[str],
                      planners: Sequence[str]) -> list[Path]:
    res = load_results(results_dir, families, list(dict.fromkeys(planners)))
    return write_qcomponents(qcomponents(res, list(dict.fromkeys(planners))), out_dir)
