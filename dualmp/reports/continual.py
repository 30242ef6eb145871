"""Continual learning (paper Table 4, Figs. CL): S1 on the frozen probe set after each block.

Input: one result file per (family, teacher, stage) from ``dualmp solve
--planner NN`` on the probe split, stages ``Base`` (the bootstrap model) and
``B0``…``B{n-1}`` (after each block).  Output: the per-(family, teacher)
``probe.parquet`` of docs/data.md (one row per stage × probe instance), Table 4
(success % per stage, Δ = last − Base, ΔQ = the change in mean Q of
successful rollouts) as Markdown, CSV (with Wilson 95 % intervals) and LaTeX,
and the two figures (success and quality against the stage).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..io import write_text
from ..scenario import read_table
from .load import success_values
from .render import md_table, tex_escape, tex_table, write_md_csv_tex
from .stats import mean_difference, paired_bootstrap, wilson_interval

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


def _stage_arrays(df: pd.DataFrame, stage: str) -> tuple[np.ndarray, np.ndarray]:
    """Success (%) and Q of successes (NaN elsewhere) per probe instance, in instance order."""
    d = df[df["stage"] == stage].sort_values("instance_id")
    return 100.0 * d["success"].astype(bool).to_numpy(), success_values(d)


def table4(probes: dict[tuple[str, str], pd.DataFrame], stages: Sequence[str]) -> pd.DataFrame:
    """One row per (family, teacher): n, success % and Wilson interval per stage, Δ and
    ΔQ (last − Base) with paired bootstrap intervals (the same probe instances
    resampled for both stages)."""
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
        (s_last, q_last), (s_base, q_base) = _stage_arrays(df, stages[-1]), _stage_arrays(df, stages[0])
        row["delta"], row["delta_lo"], row["delta_hi"] = paired_bootstrap([(s_last, s_base)], mean_difference)
        row["delta_q"], row["delta_q_lo"], row["delta_q_hi"] = paired_bootstrap([(q_last, q_base)], mean_difference)
        row.update({f"q_{st}": q[st] for st in stages})
        rows.append(row)
    return pd.DataFrame(rows)


def teacher_difference(probes: dict[tuple[str, str], pd.DataFrame], stages: Sequence[str],
                       first: str = "cbf", second: str = "mpc") -> pd.DataFrame:
    """Does continual learning help one teacher's S1 more (the paper: the CBF-taught)?
    Per family and macro-averaged: (Δ of ``first``) − (Δ of ``second``) for success (pp)
    and for mean Q, with intervals from one paired resample of the probe instances
    shared by both teachers (families resampled independently)."""
    fams = [f for f in dict.fromkeys(f for f, _ in probes) if (f, first) in probes and (f, second) in probes]
    series = {}
    for f in fams:
        a, b = probes[f, first], probes[f, second]
        ids_a = sorted(a.loc[a["stage"] == stages[0], "instance_id"])
        if ids_a != sorted(b.loc[b["stage"] == stages[0], "instance_id"]):
            raise ValueError(f"family {f}: the {first} and {second} probe files cover different instances")
        (sa1, qa1), (sa0, qa0) = _stage_arrays(a, stages[-1]), _stage_arrays(a, stages[0])
        (sb1, qb1), (sb0, qb0) = _stage_arrays(b, stages[-1]), _stage_arrays(b, stages[0])
        series[f] = ((sa1, sa0, sb1, sb0), (qa1, qa0, qb1, qb0))

    def diff(a1, a0, b1, b0):
        return np.nanmean((a1 - a0) - (b1 - b0), axis=0)

    rows = []
    for where, groups in [(f, [f]) for f in fams] + ([("macro", fams)] if fams else []):
        row = {"family": where, "first": first, "second": second}
        for key, j in (("delta", 0), ("delta_q", 1)):
            v = paired_bootstrap([series[g][j] for g in groups], diff)
            row[key], row[f"{key}_lo"], row[f"{key}_hi"] = v
        rows.append(row)
    return pd.DataFrame(rows)


def _fmt_signed(v: float, d: int) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:+.{d}f}"


def macro_deltas(probes: dict[tuple[str, str], pd.DataFrame], stages: Sequence[str]) -> pd.DataFrame:
    """Per teacher: Δ success and ΔQ (last − Base) averaged over families, with the
    paired, family-stratified bootstrap interval."""
    rows = []
    for teacher in dict.fromkeys(t for _, t in probes):
        keys = [k for k in probes if k[1] == teacher]
        row = {"teacher": teacher, "families": len(keys)}
        for key, j in (("delta", 0), ("delta_q", 1)):
            groups = [(_stage_arrays(probes[k], stages[-1])[j], _stage_arrays(probes[k], stages[0])[j]) for k in keys]
            row[key], row[f"{key}_lo"], row[f"{key}_hi"] = paired_bootstrap(groups, mean_difference)
        rows.append(row)
    return pd.DataFrame(rows)


def _ci(d: dict, key: str, dec: int) -> str:
    v, lo, hi = d[key], d.get(f"{key}_lo", np.nan), d.get(f"{key}_hi", np.nan)
    if not np.isfinite(v):
        return "n/a"
    return _fmt_signed(v, dec) + (f" [{lo:+.{dec}f}, {hi:+.{dec}f}]" if np.isfinite(lo) and np.isfinite(hi) else "")


def write_table4(t4: pd.DataFrame, stages: Sequence[str], out_dir: str | Path, macro: pd.DataFrame | None = None,
                 teachers: pd.DataFrame | None = None) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    header = ["Family", "Arm", *stages, "Δ", "ΔQ"]
    rows = []
    for r in t4.itertuples(index=False):
        d = r._asdict()
        rows.append([d["family"], d["teacher"].upper(), *[f"{d[s]:.1f}" for s in stages],
                     _ci(d, "delta", 1), _ci(d, "delta_q", 3)])
    mean = t4.groupby("teacher", sort=False)[list(stages)].mean()
    mac = {} if macro is None else {r["teacher"]: r for r in macro.to_dict("records")}
    mean_rows = [["Mean", t.upper(), *[f"{mean.loc[t, s]:.1f}" for s in stages],
                  _ci(mac[t], "delta", 1) if t in mac else "n/a", _ci(mac[t], "delta_q", 3) if t in mac else "n/a"]
                 for t in mean.index]
    n = ", ".join(f"{f} {int(v)}" for f, v in t4.groupby("family", sort=False)["n"].first().items())
    note = (f"S1 strict success (%) on the frozen probe set (instances per family: {n}). Base: the bootstrap "
            f"policy; {stages[1]}–{stages[-1]}: after each continual-learning block. Δ: last − Base (percentage "
            "points); ΔQ: the change in mean Q of successful S1 rollouts; brackets: 95 % paired bootstrap "
            "intervals (the probe instances resampled once for both stages; Mean rows stratified by family). "
            "Wilson 95 % intervals of each stage's rate in table4.csv.")
    md = "# Table 4: continual learning\n\n" + md_table(header, rows + mean_rows) + "\n\n" + note + "\n"
    paths = []
    if teachers is not None and len(teachers):
        trows = [[r["family"], _ci(r, "delta", 1), _ci(r, "delta_q", 3)] for r in teachers.to_dict("records")]
        a, b = teachers["first"].iloc[0].upper(), teachers["second"].iloc[0].upper()
        md += (f"\n## Does continual learning help the {a}-taught S1 more than the {b}-taught?\n\n"
               + md_table(["Family", f"Δ success {a} − {b} (pp)", f"ΔQ {a} − {b}"], trows)
               + f"\n\n({a} Δ) − ({b} Δ), with one paired resample of the probe instances both teachers' S1 ran "
               "on (macro: families resampled independently); an interval that excludes 0 says the teachers "
               "differ.\n")
        p = out_dir / "table4_teachers.csv"
        write_text(p, teachers.to_csv(index=False))
        paths.append(p)
    tex = tex_table("Continual learning: " + note, header,
                    [(None, [[tex_escape(c) for c in r] for r in rows]), (None, mean_rows)])
    return write_md_csv_tex(out_dir, "table4", md, t4, tex) + paths


def plot_continual(t4: pd.DataFrame, stages: Sequence[str], out_dir: str | Path) -> list[Path]:
    """Figs. CL from ``table4``'s rows: S1 success and mean Q of its successes against
    the stage, one panel per family (grid of up to three columns), one curve per
    teacher. Success carries its Wilson 95 % band (table4's ``{stage}_lo/_hi``) and
    the paper's Table 4 values as open markers; Q a band where the frame has
    ``q_{stage}_lo/_hi`` (``cl_bands.with_q_intervals`` adds them), and the paper's
    ΔQ under the panels (it publishes no per-stage Q)."""
    import math

    # here, not at the top: probe-gather jobs need no plotting (.figures sets the Agg backend)
    from .figures import plt, save_figure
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


def build_table4(probes: dict[tuple[str, str], pd.DataFrame], stages: Sequence[str], out_dir: str | Path,
                 figures_dir: str | Path) -> list[Path]:
    """Table 4 with its macro deltas and teacher difference, and the continual-learning
    figures with the Q bands, from the probe frames keyed by (family, teacher)."""
    from .cl_bands import with_q_intervals  # it builds on the table4 frame

    t4 = table4(probes, stages)
    td = teacher_difference(probes, stages)
    return write_table4(t4, stages, out_dir, macro_deltas(probes, stages), td) + plot_continual(
        with_q_intervals(t4, probes, stages), stages, figures_dir)
