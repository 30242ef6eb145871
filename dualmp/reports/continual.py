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

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ..scenario import read_table  # noqa: E402
from .tables import _md_table, _tex_escape, _tex_table, _write, wilson_interval  # noqa: E402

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
    the stage, one panel per family (grid of up to three columns), one curve per
    teacher. Success carries its Wilson 95 % band (table4's ``{stage}_lo/_hi``) and
    the paper's Table 4 values as open markers; Q a band only where table4 has
    ``q_{stage}_lo/_hi``, and the paper's ΔQ in the panel title (it publishes no
    per-stage Q)."""
    import math

    from .figures import save_figure
    from .paper_values import PAPER_TABLE4_DELTA_Q, PAPER_TABLE4_SUCCESS

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fams = list(dict.fromkeys(t4["family"]))
    colors = {"cbf": "tab:green", "mpc": "tab:blue"}
    x = np.arange(len(stages))
    ncol = min(3, len(fams))
    nrow = math.ceil(len(fams) / ncol)
    paths = []
    for what, ylabel in (("success", "S1 success on the probe set (%)"), ("quality", "mean Q of S1 successes")):
        fig, axes = plt.subplots(nrow, ncol, figsize=(7.0, 2.1 * nrow + 0.9), squeeze=False, sharex=True,
                                 sharey=(what == "success"))
        paper_dq: list[str] = []
        for ax, fam in zip(axes.flat, fams):
            notes = []
            for r in t4[t4["family"] == fam].itertuples(index=False):
                d, t = r._asdict(), r.teacher
                c = colors.get(t, "tab:gray")
                cols = list(stages) if what == "success" else [f"q_{st}" for st in stages]
                ax.plot(x, [d[k] for k in cols], "o-", ms=3.5, lw=1.4, color=c, label=f"{t.upper()}-taught (ours)")
                lo, hi = [f"{k}_lo" for k in cols], [f"{k}_hi" for k in cols]
                if all(k in d for k in lo + hi):
                    ax.fill_between(x, [d[k] for k in lo], [d[k] for k in hi], color=c, alpha=0.15, lw=0,
                                    label=f"{t.upper()}-taught 95 % CI")
                paper = PAPER_TABLE4_SUCCESS.get((fam, t), {})
                if what == "success" and paper:
                    px = [i for i, st in enumerate(stages) if st in paper]
                    ax.plot(px, [paper[stages[i]] for i in px], "D", ms=4, mfc="none", mec=c, mew=1.0,
                            label=f"{t.upper()}-taught (paper)")
                if what == "quality" and (fam, t) in PAPER_TABLE4_DELTA_Q:
                    notes.append(f"{PAPER_TABLE4_DELTA_Q[fam, t]:+.3f}")
            n = int(t4.loc[t4["family"] == fam, "n"].iloc[0])
            ax.set_title(f"{fam} (n = {n} probe instances)", fontsize=8.5)
            if notes:
                paper_dq.append(f"{fam} {' / '.join(notes)}")
            ax.set_xticks(x, stages, fontsize=8)
            ax.tick_params(axis="y", labelsize=8)
            ax.grid(alpha=0.3)
        for k, ax in enumerate(axes.flat):
            if k >= len(fams):
                ax.set_visible(False)
            elif k + ncol >= len(fams):  # nothing drawn below it: it shows the stage labels
                ax.xaxis.set_tick_params(labelbottom=True)
        for ax in axes[:, 0]:
            ax.set_ylabel(ylabel if nrow == 1 else ylabel.replace(" on the probe set", ""), fontsize=8.5)
        if what == "success":
            for ax in axes.flat:
                ax.set_ylim(-3, 103)
        h, l = axes.flat[0].get_legend_handles_labels()
        order = sorted(range(len(l)), key=lambda i: (["(ours)" in l[i], "CI" in l[i], "(paper)" in l[i]].index(True)
                                                     if any(k in l[i] for k in ("(ours)", "CI", "(paper)")) else 3, i))
        foot = 0.035 * (1 + math.ceil(len(paper_dq) / 3)) if paper_dq else 0.0
        fig.legend([h[i] for i in order], [l[i] for i in order], loc="lower center", ncol=3, fontsize=8,
                   frameon=False, bbox_to_anchor=(0.5, foot))
        if paper_dq:
            lines = ["; ".join(paper_dq[i:i + 3]) for i in range(0, len(paper_dq), 3)]
            fig.text(0.5, 0.01, "\n".join(["Paper's ΔQ (Base → B4), CBF / MPC-taught:"] + lines), ha="center",
                     va="bottom", fontsize=7.5)
        bottom = (0.30 if nrow == 1 else 0.20) + foot
        fig.supxlabel("stage: Base (bootstrap policy), then after continual-learning block k", fontsize=8.5,
                      y=bottom - (0.13 if nrow == 1 else 0.085))
        fig.subplots_adjust(left=0.09, right=0.98, top=0.94, bottom=bottom, wspace=0.25, hspace=0.35)
        for ext in ("png", "pdf"):
            paths += save_figure(fig, out_dir / f"continual_{what}.{ext}", dpi=150)
        plt.close(fig)
    return paths
