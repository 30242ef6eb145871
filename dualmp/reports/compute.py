"""The compute table (paper appendix, "Computational resources"): what each stage cost, and on what.

Input: the ``benchmark:`` files Snakemake writes for every heavy rule
(``benchmarks/{stage}/.../*.tsv``, one row per run: ``s`` wall seconds,
``cpu_time`` CPU seconds, ``max_rss`` MB).  Output: per stage the jobs, the
summed wall and CPU time and the largest peak RSS of any one job (peak memory
does not add up over jobs that ran apart), the paper's per-family breakdown
(baseline S1 training, DAgger collection, continual-learning training: mean
per job with the range), the machine (CPU model, cores, memory) and the
library versions.

Only the benchmark files of the configured run are counted (its families,
planners, shard and block counts), so files left behind by an earlier run
with another config do not inflate the sums.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
import os
from pathlib import Path
import platform
import re
from typing import Iterable, Sequence

import pandas as pd

from .render import md_table, tex_escape, tex_table, write_md_csv_tex

LIBRARIES = ("dualmp", "numpy", "pandas", "pyarrow", "torch", "casadi", "qpsolvers", "piqp", "matplotlib",
             "snakemake")
STAGE_ORDER = ("instances", "bootstrap", "S1 base training", "DAgger relabel", "DAgger fine-tuning",
               "evaluation", "continual relabel", "continual fine-tuning", "continual probes")

EVERY_CONFIGURATION = "every configuration (one job per family and shard)"  # evaluate.per_family


@dataclass(frozen=True)
class Job:
    stage: str
    family: str
    detail: str  # planner, teacher, split ...
    path: Path


_PATTERNS = (  # benchmarks/<pattern> -> stage, with the groups family and detail
    (r"instances/(?P<family>[^/]+)/(?P<detail>[^/]+)\.tsv", "instances"),
    (r"bootstrap/(?P<family>[^/]+)/(?P<detail>[^/]+)/shard_(?P<shard>\d+)\.tsv", "bootstrap"),
    (r"models/(?P<family>[^/]+)/(?P<detail>[^/]+)/base\.tsv", "S1 base training"),
    (r"models/(?P<family>[^/]+)/(?P<detail>[^/]+)/dagger(?P<round>\d+)\.tsv", "DAgger fine-tuning"),
    (r"dagger/(?P<family>[^/]+)/(?P<detail>[^/]+)/round(?P<round>\d+)\.tsv", "DAgger relabel"),
    # a configuration's shard, or (detail "all", evaluate.per_family) every configuration's
    (r"eval/(?P<family>[^/]+)/(?P<detail>[^/]+)/shard_(?P<shard>\d+)\.tsv", "evaluation"),
    (r"continual/(?P<family>[^/]+)/(?P<detail>[^/]+)/relabel_block(?P<block>\d+)\.tsv", "continual relabel"),
    (r"continual/(?P<family>[^/]+)/(?P<detail>[^/]+)/train_block(?P<block>\d+)\.tsv", "continual fine-tuning"),
    # one job probes every stage of a (family, teacher)
    (r"continual/(?P<family>[^/]+)/(?P<detail>[^/]+)/probe\.tsv", "continual probes"),
)


def classify(rel: str, cfg: dict, planners: Sequence[str]) -> Job | None:
    """The stage of one benchmark file (path relative to the benchmarks dir), or
    None when it belongs to no job of the configured run."""
    fams = set(cfg["families"])
    boot = int(cfg["s2"]["bootstrap_shards"])
    shards = int(cfg["evaluate"]["shards"])
    rounds = int((cfg["s1"].get("dagger") or {}).get("rounds", 0))
    blocks = int(cfg["continual"]["blocks"])
    for pat, stage in _PATTERNS:
        m = re.fullmatch(pat, rel)
        if not m:
            continue
        g = m.groupdict()
        if g["family"] not in fams:
            return None
        if stage == "evaluation":
            per_family = bool(cfg["evaluate"].get("per_family"))
            if int(g["shard"]) >= shards or per_family != (g["detail"] == "all"):
                return None
            if not per_family and g["detail"] not in planners:
                return None
            stage = f"evaluation: {EVERY_CONFIGURATION if per_family else g['detail']}"
        elif stage == "bootstrap" and int(g["shard"]) >= boot:
            return None
        elif stage.startswith("DAgger") and not 1 <= int(g["round"]) <= rounds:
            return None
        elif stage in ("continual relabel", "continual fine-tuning") and int(g["block"]) >= blocks:
            return None
        return Job(stage, g["family"], g["detail"], Path(rel))
    return None


def read_benchmark(path: str | Path) -> dict[str, float]:
    """Wall s, CPU s (summed over repeats) and peak RSS (MB) of one benchmark file."""
    df = pd.read_csv(path, sep="\t")
    miss = [c for c in ("s", "cpu_time", "max_rss") if c not in df.columns]
    if miss or df.empty:
        raise ValueError(f"{path}: not a Snakemake benchmark file (missing {miss or 'rows'})")
    num = lambda c: pd.to_numeric(df[c], errors="coerce")  # noqa: E731  ('-' when not measured)
    return {"wall_s": float(num("s").sum()), "cpu_s": float(num("cpu_time").fillna(0).sum()),
            "peak_rss_mb": float(num("max_rss").max())}


def collect(bench_dir: str | Path, cfg: dict, planners: Sequence[str]) -> pd.DataFrame:
    """One row per counted benchmark file: stage, family, detail, wall_s, cpu_s, peak_rss_mb."""
    root = Path(bench_dir)
    rows = []
    for p in sorted(root.rglob("*.tsv")):
        job = classify(p.relative_to(root).as_posix(), cfg, planners)
        if job is not None:
            rows.append({"stage": job.stage, "family": job.family, "detail": job.detail, "file": job.path.as_posix(),
                         **read_benchmark(p)})
    return pd.DataFrame(rows, columns=["stage", "family", "detail", "file", "wall_s", "cpu_s", "peak_rss_mb"])


def _stage_key(stage: str, planners: Sequence[str]) -> tuple:
    base = "evaluation" if stage.startswith("evaluation") else stage
    sub = stage.split(": ", 1)[1] if ": " in stage else ""
    return (STAGE_ORDER.index(base) if base in STAGE_ORDER else len(STAGE_ORDER),
            list(planners).index(sub) if sub in planners else -1)


def stage_table(jobs: pd.DataFrame, planners: Sequence[str]) -> pd.DataFrame:
    """Per stage: jobs, wall and CPU time summed (s), largest peak RSS (MB); and a total row."""
    g = jobs.groupby("stage").agg(jobs=("file", "size"), wall_s=("wall_s", "sum"), cpu_s=("cpu_s", "sum"),
                                  peak_rss_mb=("peak_rss_mb", "max")).reset_index()
    g = g.iloc[sorted(range(len(g)), key=lambda i: _stage_key(g["stage"].iloc[i], planners))]
    total = pd.DataFrame([{"stage": "total", "jobs": int(g["jobs"].sum()), "wall_s": g["wall_s"].sum(),
                           "cpu_s": g["cpu_s"].sum(), "peak_rss_mb": g["peak_rss_mb"].max()}])
    out = pd.concat([g, total], ignore_index=True)
    # CPU time over wall time: about 1 for a one-thread job that had its core to itself; well
    # below 1, the jobs waited for a CPU, and their wall-clock runtimes (the tables' RT) are
    # inflated by however much other work shared the machine at that moment
    out["cpu_share"] = out["cpu_s"] / out["wall_s"].where(out["wall_s"] > 0)
    return out


def family_table(jobs: pd.DataFrame, families: Sequence[str]) -> pd.DataFrame:
    """The paper's breakdown: per family the wall time per job (mean, min, max) of
    baseline S1 training, DAgger collection (train-split relabels plus continual
    relabels) and continual-learning S1 training."""
    cols = {"baseline S1 training": ("S1 base training",), "DAgger collection": ("DAgger relabel", "continual relabel"),
            "CL S1 training": ("continual fine-tuning",)}
    rows = []
    for fam in families:
        row = {"family": fam}
        for name, stages in cols.items():
            w = jobs.loc[(jobs["family"] == fam) & jobs["stage"].isin(stages), "wall_s"]
            row[f"{name} jobs"] = len(w)
            row[f"{name} mean_s"] = float(w.mean()) if len(w) else float("nan")
            row[f"{name} min_s"] = float(w.min()) if len(w) else float("nan")
            row[f"{name} max_s"] = float(w.max()) if len(w) else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)


def machine() -> dict[str, str]:
    """CPU model, logical cores (and those this process may use), memory, OS, Python."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = f"{int(line.split()[1]) / 1024 ** 2:.1f} GiB"
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"CPU": cpu, "cores": f"{os.cpu_count()} logical ({usable} usable)", "memory": mem,
            "OS": platform.platform(), "Python": platform.python_version()}


def versions(names: Iterable[str] = LIBRARIES) -> dict[str, str]:
    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = "not installed"
    return out


def _hms(s: float) -> str:
    if s != s:
        return "—"
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


def write_compute(stages: pd.DataFrame, fams: pd.DataFrame, mach: dict, libs: dict, out_dir: str | Path) -> list[Path]:
    head = ["Stage", "Jobs", "Wall time", "CPU time", "CPU / wall", "Peak RSS (MB)"]
    rows = [[str(r.stage), str(int(r.jobs)), _hms(r.wall_s), _hms(r.cpu_s), f"{r.cpu_share:.2f}",
             f"{r.peak_rss_mb:.0f}"] for r in stages.itertuples(index=False)]
    fhead = ["Family", "Baseline S1 training", "DAgger collection", "CL S1 training"]

    def cell(r, name):
        n = int(r[f"{name} jobs"])
        if not n:
            return "—"
        return f"{_hms(r[f'{name} mean_s'])} ({_hms(r[f'{name} min_s'])}–{_hms(r[f'{name} max_s'])}), {n} jobs"

    frows = [[r["family"]] + [cell(r, n) for n in ("baseline S1 training", "DAgger collection", "CL S1 training")]
             for _, r in fams.iterrows()]
    mline = "; ".join(f"{k}: {v}" for k, v in mach.items())
    lline = ", ".join(f"{k} {v}" for k, v in libs.items())
    note = ("Summed from the rules' Snakemake `benchmark:` files of this run (wall and CPU seconds of every job; "
            "peak RSS: the largest of any single job, not a sum). CPU / wall near 1: one-thread jobs that had a core "
            "each; well below 1: the jobs waited for a CPU and their wall-clock runtimes are inflated. Per family: wall time per job, mean (min–max); "
            "DAgger collection counts the train-split relabel rounds and the continual-learning blocks.")
    md = ("# Compute: jobs, wall time, CPU time and peak memory per stage\n\n" + md_table(head, rows)
          + "\n\n## Per family (the paper's breakdown)\n\n" + md_table(fhead, frows)
          + f"\n\n{note}\n\nMachine: {mline}.\n\nLibraries: {lline}.\n")
    tex = tex_table(f"Compute per stage. {note} Machine: {mline}. Libraries: {lline}.", head,
                    [(None, [[tex_escape(c) for c in r] for r in rows])])
    fmd = ("# Compute per family (the paper's breakdown)\n\n" + md_table(fhead, frows)
           + "\n\nWall time per job, mean (min–max). " + note.split(". ", 1)[1] + f"\n\nMachine: {mline}.\n")
    ftex = tex_table("Approximate S1 training and DAgger collection time per family (wall time per job, "
                     f"mean (min–max)). Machine: {mline}.", fhead, [(None, [[tex_escape(c) for c in r] for r in frows])])
    out_dir = Path(out_dir)
    return (write_md_csv_tex(out_dir, "compute", md, stages, tex)
            + write_md_csv_tex(out_dir, "compute_families", fmd, fams, ftex))


def build_compute(bench_dir: str | Path, out_dir: str | Path, cfg: dict, planners: Sequence[str]) -> list[Path]:
    jobs = collect(bench_dir, cfg, planners)
    if jobs.empty:
        raise FileNotFoundError(f"no benchmark files of this run under {bench_dir}")
    return write_compute(stage_table(jobs, planners), family_table(jobs, cfg["families"]), machine(), versions(),
                         out_dir)
