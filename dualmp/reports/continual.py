"""Continual learning (paper Table 4, Figs. CL): S1 on the frozen probe set after each block.

Input: one result file per (family, teacher, stage) from ``dualmp solve
--planner NN`` on the probe split, stages ``Base`` (the bootstrap model) and
``B0``…``B{n-1}`` (after each block).  Output: the per-(family, teacher)
``probe.parquet`` of DESIGN §7 (one row per stage × probe instance), Table 4
(success % per stage, Δ = last − Base, ΔQ = the change in mean Q of
successful rollouts) as Markdown, CSV (with Wilson 95 % intervals) and LaTeX,
and the two figures (success and quality against the stage).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..io import save_figure
from ..scenario import read_table
from .tables import _md_table, _tex_escape, _tex_table, _write, wilson_interval

PROBE_COLUMNS = ("stage", "instance_id", "family", "teacher", "success", "quality", "runtime_ms", "status")


def stage_names(blocks: int) -> list[str]:
    return ["Base"] + [f"B{k}" for k in range(blocks)]


def probe_frame(stage_files: dict[str, str | Path], family: str, teacher: str) -> pd.DataFrame:
    """One row per (stage, probe instance); every stage must cover the same instances."""
    frames, ids = [], None
    for stage, path in stage_files.items():
        df = read_table(path, ("instance_id", "success", "quality", "runtime_ms", "status"), "probe result")
        if ids is None:
            ids = list(df["instance_id"])
        elif list(df["instance_id"]) != ids:
            raise ValueError(f"{path}: stage {stage} does not cover the same probe instances as the others")
        frames.append(df.assign(stage=stage, family=family, teacher=teacher)[list(PROBE_COLUMNS)])
    return pd.concat(frames, ignore_index=True)


def table4(probes: dict[tuple[str, str], pd.DataFrame], stages: Sequence[str]) -> pd.DataFrame:
    """One row per (family, teacher): n, success % and Wilson interval per stage, Δ, ΔQ."""
    rows = []
    for (fam, teacher), df in probes.items():
        row: dict = {"family": fam, "teacher": teacher}
        q = {}
        for st in stages:
            d = df[df["stage"] == st]
            k, n = int(d["success"].astype(bool).sum()), len(d)
            lo, hi = wilson_interval(k, n)
            row["n"] = n
            row[st], row[f"{st}_lo"], row[f"{st}_hi"] = 100.0 * k / max(n, 1), 100.0 * lo, 100.0 * hi
            q[st] = float(d.loc[d["success"].astype(bool), "quality"].mean()) if k else float("nan")
        row["delta"] = row[stages[-1]] - row[stages[0]]
        row["delta_q"] = q[stages[-1]] - q[stages[0]]
        row.update({f"q_{st}": q[st] for st in stages})
        rows.append(row)
    return pd.DataFrame(rows)


def _fmt_signed(v: float, d: int) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:+.{d}f}"


def write_table4(t4: pd.DataFrame, stages: Sequence[str], out_dir: str | Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    header = ["Family", "Arm", *stages, "Δ", "ΔQ"]
    rows = []
    for r in t4.itertuples(index=False):
        d = r._asdict()
        rows.append([d["family"], d["teacher"].upper(), *[f"{d[s]:.1f}" for s in stages],
                     _fmt_signed(d["delta"], 1), _fmt_signed(d["delta_q"], 3)])
    mean = t4.groupby("teacher", sort=False)[[*stages, "delta", "delta_q"]].mean()
    mean_rows = [["Mean", t.upper(), *[f"{mean.loc[t, s]:.1f}" for s in stages],
                  _fmt_signed(mean.loc[t, "delta"], 1), _fmt_signed(mean.loc[t, "delta_q"], 3)] for t in mean.index]
    n = ", ".join(f"{f} {int(v)}" for f, v in t4.groupby("family", sort=False)["n"].first().items())
    note = (f"S1 strict success (%) on the frozen probe set (instances per family: {n}). Base: the bootstrap "
            f"policy; {stages[1]}–{stages[-1]}: after each continual-learning block. Δ: last − Base; ΔQ: the change "
            "in mean Q of successful S1 rollouts. Wilson 95 % intervals in table4.csv.")
    md = "# Table 4: continual learning\n\n" + _md_table(header, rows + mean_rows) + "\n\n" + note + "\n"
    tex = _tex_table("Continual learning: " + note, header,
                     [(None, [[_tex_escape(c) for c in r] for r in rows]), (None, mean_rows)])
    return _write(out_dir, "table4", md, t4, tex)


def plot_continual(t4: pd.DataFrame, stages: Sequence[str], out_dir: str | Path) -> list[Path]:
    """Figs. CL from ``table4``'s rows: S1 success and mean Q of its successes against
    the stage, one panel per family, one curve per teacher."""
    import matplotlib  # here, not at the top: probe-gather jobs need no plotting

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fams = list(dict.fromkeys(t4["family"]))
    paths = []
    for what, ylabel in (("success", "S1 success on the probe set (%)"), ("quality", "mean Q of S1 successes")):
        cols = list(stages) if what == "success" else [f"q_{st}" for st in stages]
        fig, axes = plt.subplots(1, len(fams), figsize=(2.6 * len(fams), 2.6), squeeze=False, sharey=True)
        for ax, fam in zip(axes[0], fams):
            for r in t4[t4["family"] == fam].itertuples(index=False):
                ax.plot(range(len(stages)), [getattr(r, c) for c in cols], "o-", ms=3,
                        label=f"{r.teacher.upper()}-taught")
            ax.set_xticks(range(len(stages)), stages, fontsize=7)
            ax.set_title(fam, fontsize=9)
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel(ylabel, fontsize=8)
        axes[0][-1].legend(fontsize=7)
        fig.tight_layout()
        for ext in ("png", "pdf"):
            path = out_dir / f"continual_{what}.{ext}"
            save_figure(fig, path, dpi=150)
            paths.append(path)
        plt.close(fig)
    return paths
