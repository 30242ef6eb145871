"""`dualmp bench s1`: NN alone with each teacher's models, beside the paper's NN row."""
from __future__ import annotations

import math
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..scenario import read_instances
from ..configurations import make_planner
from .measure import bench_rows, write_report


# Paper Table 3 NN row (success %, mean planning ms) and appendix training times (s).
PAPER_NN = {"success": dict(LS=82.8, DC=74.4, SW=12.0, MB=19.2, LSM=13.0, BT=17.0),
            "ms": dict(LS=112, DC=135, SW=230, MB=255, LSM=460, BT=185),
            "train_s": dict(LS=6, DC=84, SW=18, MB=27, LSM=90, BT=2)}


def _training_seconds(log_csv: Path) -> float:
    """Total training time recorded in a model's per-epoch log."""
    try:
        return float(pd.read_csv(log_csv)["seconds"].sum())
    except (FileNotFoundError, KeyError):
        return math.nan


def run_s1(args, cfg: dict, log=print) -> None:
    """NN alone (each teacher's base model) on the first N instances per family of
    a split (eval by default), for each terminal-capture radius asked for (the
    config's when none is)."""
    t0 = time.perf_counter()
    fams = args.families or list(cfg["families"])
    split = getattr(args, "split", None) or "eval"
    radii = getattr(args, "capture_radii", None)
    stages = getattr(args, "stages", None) or ["base"]
    rows = []
    for fam in fams:
        scs = read_instances(Path(args.instances_dir) / fam / f"{split}.parquet")[: args.n]
        teachers = getattr(args, "teachers", None) or ("cbf", "mpc")
        for teacher, stage, radius in ((t, st, r) for t in teachers for st in stages for r in (radii or [None])):
            mdir = Path(args.models_dir) / fam / teacher
            train_s = _training_seconds(mdir / f"{stage}_training.csv")
            demos = pd.read_parquet(Path(args.demos_dir) / fam / f"{teacher}.parquet", columns=["instance_id"])
            c = cfg
            label = f"NN-{teacher}" + (f" {stage}" if len(stages) > 1 or stage != "base" else "")
            if radius is not None:
                s1 = dict(cfg.get("s1", {}))
                s1["planner"] = {**(s1.get("planner") or {}), "capture_radius": float(radius)}
                c = {**cfg, "s1": s1}
                label += f" capture {radius:g} m"
            planner = make_planner("NN", c, str(mdir / f"{stage}.pt"))
            r = bench_rows(planner, scs, fam, label, args.timeout, train_s=train_s,
                            demo_rows=len(demos), demo_trajectories=demos["instance_id"].nunique())
            rows += r
            d = pd.DataFrame(r)
            log(f"{fam} {label}: success {100 * d.success.mean():.1f} %, mean {d.runtime_ms.mean():.1f} ms, "
                f"trained in {train_s:.0f} s")
    df = pd.DataFrame(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    g = df.groupby(["variant", "family"], sort=False).agg(
        n=("success", "size"), success=("success", "mean"), mean_ms=("runtime_ms", "mean"),
        median_ms=("runtime_ms", "median"), p90_ms=("runtime_ms", lambda v: np.percentile(v, 90)),
        train_s=("train_s", "first"), demo_rows=("demo_rows", "first"),
        demo_trajectories=("demo_trajectories", "first")).reset_index()
    lines = [
        "# System-1 benchmark (`dualmp bench s1`)", "",
        f"NN alone (each teacher's models `data/models/{{family}}/{{teacher}}/{{stage}}.pt`, stages {', '.join(stages)}) on the first "
        f"{args.n} **{split}** instances per family, one thread, {platform.machine()}, Python {platform.python_version()}. "
        f"Wall time {(time.perf_counter() - t0) / 60:.1f} min. Success is the strict check. Training time is the "
        "sum of the per-epoch times in the model's training log (one thread; data preparation excluded; for a "
        "DAgger stage, the fine-tuning only).", "",
        "Targets: NN mean planning time ≤ 25 ms; success ≥ the paper's NN row; training ≤ 120 s per model.", "",
        "| model | family | n | success % | paper % | mean ms | median ms | p90 ms | paper ms | train s | paper train s | demos (traj / rows) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in g.itertuples(index=False):
        ps, pm, pt = PAPER_NN["success"][r.family], PAPER_NN["ms"][r.family], PAPER_NN["train_s"][r.family]
        lines.append(
            f"| {r.variant} | {r.family} | {r.n} | {100 * r.success:.1f} {'✓' if 100 * r.success >= ps else '✗'} | {ps} | "
            f"{r.mean_ms:.1f} {'✓' if r.mean_ms <= 25 else '✗'} | {r.median_ms:.1f} | {r.p90_ms:.1f} | {pm} | "
            f"{r.train_s:.0f} {'✓' if r.train_s <= 120 else '✗'} | {pt} | {r.demo_trajectories} / {r.demo_rows} |")
    write_report(lines, df, out, "Training config used (`s1`)", cfg.get("s1", {}))
    log(f"wrote {out}")
