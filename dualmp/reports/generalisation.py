"""The generalisation matrix: table and heat maps.

Input: the matrix rows (``dualmp cross-family-solve``: one row per arm, instance and
S1 source; the ``S2`` arm, S2 alone, ran beside the others on each instance).
One table row per (teacher, train family, eval family): NN success, the dual
arm's and the guarded dual arm's success and mean runtime, the reference's,
and each dual arm's runtime over the reference's on the same instances.

Intervals (95 %, ``reports.stats``): Wilson for a success rate; percentile
bootstrap for a mean runtime; a paired bootstrap over instances for a
runtime ratio (both arms resampled with one set of instance indices), and for
the summary rows (macro over eval families) the same, stratified by family.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ..cross_family import ARMS, GENERALIST  # noqa: E402
from ..io import write_csv, write_text  # noqa: E402
from .cells import CI_NOTE, Cell, boot_cell, rate_cell  # noqa: E402
from .load import as_bool  # noqa: E402
from .render import md_table  # noqa: E402
from .stats import paired_bootstrap, ratio_of_means  # noqa: E402

TARGET = 1.1  # the target bound on the dual arm's mean runtime over S2 alone's


def _arm(rows: pd.DataFrame, arm: str, ids: list[str]) -> pd.DataFrame:
    a = rows[rows["arm"] == arm].set_index("instance_id")
    if sorted(a.index) != sorted(ids) or a.index.duplicated().any():
        raise ValueError(f"arm {arm}: need one row per instance of {len(ids)}, got {len(a)}")
    return a.loc[ids].reset_index()


def matrix(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (teacher, train family, eval family), every cell with its interval."""
    out = []
    for (teacher, src, fam), g in rows.groupby(["teacher", "train_family", "family"], sort=False):
        ids = list(dict.fromkeys(g["instance_id"]))
        arm = {a: _arm(g, a, ids) for a in ARMS}
        ref = arm["S2"]
        n = len(ids)
        rec: dict = {"teacher": teacher, "train_family": src, "eval_family": fam, "n": n,
                     "ood_skip_pct": 100.0 * float(np.mean(arm["DMP-guard"]["error"].fillna("").str.contains(
                         "S1 skipped: OOD", regex=False)))}
        cells = {"nn_success_pct": rate_cell(int(as_bool(arm["NN"]["success"]).sum()), n, 100.0, 1)}
        for key, df in (("dmp", arm["DMP"]), ("guard", arm["DMP-guard"]), ("ref", ref)):
            cells[f"{key}_success_pct"] = rate_cell(int(as_bool(df["success"]).sum()), n, 100.0, 1)
            cells[f"{key}_runtime_ms"] = boot_cell(df["runtime_ms"].to_numpy(float), "mean", None)
        for key in ("dmp", "guard"):
            a, b = arm["DMP" if key == "dmp" else "DMP-guard"]["runtime_ms"].to_numpy(float), ref["runtime_ms"].to_numpy(float)
            cells[f"{key}_ratio"] = Cell(*paired_bootstrap([[a, b]], ratio_of_means), 2)
        for k, c in cells.items():
            rec[k], rec[f"{k}_lo"], rec[f"{k}_hi"], rec[f"_{k}"] = c.value, c.lo, c.hi, c
        out.append(rec)
    return pd.DataFrame(out)


def summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Per (teacher, train family): the guarded and unguarded ratios macro over eval families
    (family-stratified paired bootstrap) and whether every pair meets the target."""
    out = []
    for (teacher, src), g in rows.groupby(["teacher", "train_family"], sort=False):
        groups = {"DMP": [], "DMP-guard": []}
        for fam, gf in g.groupby("family", sort=False):
            ids = list(dict.fromkeys(gf["instance_id"]))
            ref = _arm(gf, "S2", ids)["runtime_ms"].to_numpy(float)
            for a in groups:
                groups[a].append([_arm(gf, a, ids)["runtime_ms"].to_numpy(float), ref])
        rec = {"teacher": teacher, "train_family": src}
        for a, key in (("DMP", "dmp"), ("DMP-guard", "guard")):
            c = Cell(*paired_bootstrap(groups[a], ratio_of_means), 2)
            rec[f"{key}_ratio"], rec[f"{key}_ratio_lo"], rec[f"{key}_ratio_hi"], rec[f"_{key}_ratio"] = c.value, c.lo, c.hi, c
        out.append(rec)
    return pd.DataFrame(out)


def _md(m: pd.DataFrame, s: pd.DataFrame, labels: dict[str, str], eval_count: int) -> str:
    head = ["teacher", "S1 trained on", "eval family", "n", f"{labels['nn']} success %",
            f"{labels['dual']} success %", f"{labels['dual']} mean ms", f"{labels['dual']} / {labels['ref']}",
            "guarded success %", "guarded mean ms", f"guarded / {labels['ref']}", "S1 skipped %",
            f"{labels['ref']} success %", f"{labels['ref']} mean ms"]
    keys = ["nn_success_pct", "dmp_success_pct", "dmp_runtime_ms", "dmp_ratio", "guard_success_pct",
            "guard_runtime_ms", "guard_ratio"]
    rows = [[d["teacher"], d["train_family"], d["eval_family"], str(d["n"]), *[d[f"_{k}"].md() for k in keys],
             f"{d['ood_skip_pct']:.0f}", d["_ref_success_pct"].md(), d["_ref_runtime_ms"].md()]
            for d in m.to_dict("records")]
    per_s1 = []
    for d in s.to_dict("records"):
        sub = m[(m["teacher"] == d["teacher"]) & (m["train_family"] == d["train_family"])]
        ok = int((sub["guard_ratio"] <= TARGET).sum())
        per_s1.append([d["teacher"], d["train_family"], d["_dmp_ratio"].md(), d["_guard_ratio"].md(),
                       f"{ok} / {len(sub)}"])
    s1_head = ["teacher", "S1 trained on", f"{labels['dual']} / {labels['ref']} (macro)",
               f"guarded / {labels['ref']} (macro)", f"pairs with guarded ratio <= {TARGET}"]
    return "\n".join([
        f"# Generalisation matrix: S1 trained on one family, run on another (first {eval_count} eval "
        "instances per family)", "",
        f"S1 = the teacher's base model of the family named (`{GENERALIST}`: the generalist, trained on the pooled "
        f"train splits). '{labels['dual']}' is `{labels['dual_name']}` with that S1 (S2 unchanged); 'guarded' is the "
        f"same with the MC's out-of-distribution guard (docs/dual.md); '{labels['ref']}' is S2 alone on the same "
        f"instances, run beside the others instance by instance. Ratios: mean runtime over {labels['ref']}'s, "
        "paired bootstrap over instances "
        f"(macro rows: stratified by family). Target: <= {TARGET}.", "",
        md_table(head, rows), "", "## Per S1", "", md_table(s1_head, per_s1), "", CI_NOTE, ""])


def heatmap(m: pd.DataFrame, path: str | Path, labels: dict[str, str]) -> list[Path]:
    """NN success and the two runtime ratios, train family x eval family, one row of panels per teacher."""
    teachers = list(dict.fromkeys(m["teacher"]))
    srcs = list(dict.fromkeys(m["train_family"]))
    fams = list(dict.fromkeys(m["eval_family"]))
    panels = [("nn_success_pct", f"{labels['nn']} success %", "viridis", (0, 100)),
              ("dmp_ratio", f"{labels['dual']} / {labels['ref']} runtime", "RdYlGn_r", (0.0, 2.0)),
              ("guard_ratio", f"guarded / {labels['ref']} runtime", "RdYlGn_r", (0.0, 2.0))]
    fig, axes = plt.subplots(len(teachers), 3, figsize=(13, 1.2 + 0.55 * len(srcs) * len(teachers) + 1.5),
                             squeeze=False)
    for i, t in enumerate(teachers):
        for j, (key, title, cmap, (vmin, vmax)) in enumerate(panels):
            ax = axes[i][j]
            sub = m[m["teacher"] == t].pivot(index="train_family", columns="eval_family", values=key)
            sub = sub.reindex(index=srcs, columns=fams)
            im = ax.imshow(sub.to_numpy(float), cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
            for (yi, xi), v in np.ndenumerate(sub.to_numpy(float)):
                ax.text(xi, yi, "—" if not np.isfinite(v) else (f"{v:.0f}" if key.endswith("pct") else f"{v:.2f}"),
                        ha="center", va="center", fontsize=8)
            ax.set_xticks(range(len(fams)), fams)
            ax.set_yticks(range(len(srcs)), srcs)
            ax.set_xlabel("eval family")
            ax.set_ylabel(f"S1 trained on ({t})")
            ax.set_title(title, fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    stem = Path(path).with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for p in out:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    return out


def build(rows: pd.DataFrame, labels: dict[str, str], eval_count: int, out_dir: str | Path,
          figure: str | Path) -> list[Path]:
    """generalisation.{md,csv} and the heat map from the matrix rows."""
    m, s = matrix(rows), summary(rows)
    out = Path(out_dir)
    write_text(out / "generalisation.md", _md(m, s, labels, eval_count))
    write_csv(m[[c for c in m.columns if not c.startswith("_")]], out / "generalisation.csv")
    return [out / "generalisation.md", out / "generalisation.csv", *heatmap(m, figure, labels)]


def load_rows(paths: Sequence[str | Path]) -> pd.DataFrame:
    """The matrix rows of every S1 source, each file one source (dualmp cross-family-solve)."""
    frames = [pd.read_parquet(p) for p in paths]
    if not frames:
        raise ValueError("no matrix files given")
    return pd.concat(frames, ignore_index=True)
