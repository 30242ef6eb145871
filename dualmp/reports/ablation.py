"""The ablation table: from the paper's configuration to ours, one change at a time.

The ladder is a list of registry names (config key ``ablation``); each step's
change is read off the resolved settings (what differs from the step
before), so the table cannot mislabel a step.  Per family and macro-averaged:
success, mean runtime, mean Q and S1 solves with 95 % intervals (Wilson /
bootstrap, as in Tables 2 and 3), and what each step buys or costs against
the step before: Δ success, the mean-runtime ratio and ΔQ by the paired,
family-stratified bootstrap (the same instances resampled for both steps).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from ..configurations import Configuration, shared_count
from .cells import CI_NOTE, Cell, boot_cell, cells_csv, macro_cell, rate_cell
from .load import load_results, success_values
from .render import md_table, tex_escape, tex_table, write_md_csv_tex
from .stats import N_BOOT, SEED, mean_difference, paired_bootstrap, ratio_of_means

METRICS = (("success_pct", "Success (%)"), ("rt_mean_ms", "Mean runtime (ms)"), ("q_mean", "Mean Q"),
           ("s1_solves", "S1 solves"))
STEP_METRICS = (("d_success", "Δ success (pp)"), ("rt_ratio", "runtime ratio"), ("d_q", "Δ mean Q"))


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def changes(prev: Configuration, cur: Configuration) -> list[str]:
    """The settings in which ``cur`` differs from ``prev``, as 'key: old → new'."""
    a, b = _flatten(prev.settings()), _flatten(cur.settings())
    return [f"{k.replace('.settings', '').replace('.planner.', '.')}: {a.get(k)} → {b.get(k)}"
            for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def _values(d: pd.DataFrame, key: str):
    if key == "rt_mean_ms":
        return d["runtime_ms"].to_numpy(float)
    if key == "q_mean":
        return success_values(d)
    if key == "s1_solves":
        return (d["solved_by"] == "S1").to_numpy(float)
    return 100.0 * d["success"].to_numpy(float)


def ablation(res: dict[str, dict[str, pd.DataFrame]], ladder: Sequence[str]) -> dict:
    """name -> {'cells': metric -> family/macro -> Cell, 'step': metric -> family/macro -> Cell}."""
    fams = list(res)
    out = {}
    for i, n in enumerate(ladder):
        cells: dict[str, dict[str, Cell]] = {k: {} for k, _ in METRICS}
        for f in fams:
            d = res[f][n]
            s = d["success"].to_numpy(bool)
            cells["success_pct"][f] = rate_cell(int(s.sum()), len(s), 100.0, 1)
            cells["rt_mean_ms"][f] = boot_cell(_values(d, "rt_mean_ms"), "mean", None)
            cells["q_mean"][f] = boot_cell(success_values(d), "mean", 3)
            cells["s1_solves"][f] = rate_cell(int((d["solved_by"] == "S1").sum()), len(d), float(len(d)), 0)
        for key, stat, dec in (("success_pct", "pct", 1), ("rt_mean_ms", "mean", None), ("q_mean", "mean", 3),
                               ("s1_solves", "sum", 1)):
            groups = [_values(res[f][n], key) / (100.0 if key == "success_pct" else 1.0) for f in fams]
            cells[key]["macro"] = macro_cell(groups, stat, dec)
        step: dict[str, dict[str, Cell]] = {k: {} for k, _ in STEP_METRICS}
        if i:
            p = ladder[i - 1]
            for key, vkey, fn, dec in (("d_success", "success_pct", mean_difference, 1),
                                       ("rt_ratio", "rt_mean_ms", ratio_of_means, 3),
                                       ("d_q", "q_mean", mean_difference, 3)):
                pairs = {f: (_values(res[f][n], vkey), _values(res[f][p], vkey)) for f in fams}
                for f in fams:
                    step[key][f] = Cell(*paired_bootstrap([pairs[f]], fn), dec)
                step[key]["macro"] = Cell(*paired_bootstrap([pairs[f] for f in fams], fn), dec)
        out[n] = {"cells": cells, "step": step}
    return out


def write_ablation(results_dir: str | Path, out_dir: str | Path, families: Sequence[str],
                   reg: dict[str, Configuration], ladder: Sequence[str]) -> list[Path]:
    ladder = list(ladder)
    unknown = [n for n in ladder if n not in reg]
    if unknown:
        raise ValueError(f"ablation: {', '.join(unknown)} not in the configuration registry")
    fams = list(families)
    first = shared_count(reg, ladder)  # a ladder with studies compares them on their instances
    res = load_results(results_dir, fams, ladder, first=first)
    ab = ablation(res, ladder)
    steps = {n: (["the paper's configuration"] if i == 0 else changes(reg[ladder[i - 1]], reg[n]) or ["(none)"])
             for i, n in enumerate(ladder)}
    cols = ["macro"] + fams
    md = ["# Ablation: from the paper's configuration to ours, one change at a time\n",
          md_table(["Step", "Configuration", "Change from the step before"],
                   [[str(i), reg[n].label, "; ".join(steps[n])] for i, n in enumerate(ladder)]), ""]
    blocks = []
    for key, title in METRICS:
        rows = [[reg[n].label] + [ab[n]["cells"][key][c].md() for c in cols] for n in ladder]
        md += [f"## {title}\n", md_table(["Configuration"] + cols, rows), ""]
        blocks.append((title, [[tex_escape(reg[n].label)] + [ab[n]["cells"][key][c].tex() for c in cols]
                               for n in ladder]))
    for key, title in STEP_METRICS:
        rows = [[reg[n].label] + [ab[n]["step"][key][c].md() for c in cols] for n in ladder[1:]]
        md += [f"## What the step buys: {title} against the step before\n", md_table(["Configuration"] + cols, rows), ""]
        blocks.append((f"{title} against the step before",
                       [[tex_escape(reg[n].label)] + [ab[n]["step"][key][c].tex() for c in cols] for n in ladder[1:]]))
    n_inst = {f: len(res[f][ladder[0]]) for f in fams}
    md.append(f"Instances per family: {', '.join(f'{f} {n_inst[f]}' for f in fams)}"
              + (f" (the first {first} eval instances of each family: the ladder's studies are evaluated on those)"
                 if first is not None else "") + "; macro = the mean over "
              "families. Q over successful rollouts only; S1 solves per family (macro: the mean count). "
              + CI_NOTE + f" Step effects: paired, family-stratified bootstrap ({N_BOOT} resamples, seed {SEED}); "
              "runtime ratio = this step's mean runtime / the step before's; Δ mean Q compares the means over "
              "each step's own successes.\n")
    rows = []
    for i, n in enumerate(ladder):
        for c in cols:
            rows.append({"step": i, "planner": n, "label": reg[n].label, "change": "; ".join(steps[n]), "family": c,
                         **cells_csv({k: ab[n]["cells"][k][c] for k, _ in METRICS}),
                         **(cells_csv({k: ab[n]["step"][k][c] for k, _ in STEP_METRICS}) if i else {})})
    tex = tex_table("Ablation from the paper's configuration to ours (95 % CI in brackets).", ["Configuration"] + cols,
                    blocks)
    return write_md_csv_tex(Path(out_dir), "ablation", "\n".join(md), pd.DataFrame(rows), tex)
