"""`dualmp bench s2`: each CBF barrier and each MPC solver option side by side.

Every variant runs over the first N instances of a split (eval, or probe to
choose between them without the eval split) of every family; the report
`reports/bench/s2.md` gives medians and p90s, the config used and the paper's
numbers beside ours.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..scenario import read_instances
from ..configurations import make_planner
from .measure import bench_rows, write_report

# Paper Table 3 (success %, mean planning ms) for the S2 rows.
PAPER_S2 = {
    "CBF": {"success": dict(LS=96.0, DC=94.0, SW=59.7, MB=65.0, LSM=98.2, BT=78.8),
            "ms": dict(LS=121, DC=234, SW=934, MB=961, LSM=1258, BT=437)},
    "MPC": {"success": dict(LS=98.2, DC=94.0, SW=77.5, MB=69.5, LSM=76.2, BT=93.2),
            "ms": dict(LS=3439, DC=3688, SW=4886, MB=6140, LSM=12316, BT=3781)},
}


S2_OPTION = {"CBF": "barrier", "MPC": "solver"}  # what the part after the dash of a variant sets


def variant_config(variant: str, cfg: dict) -> tuple[str, dict]:
    """The planner name and the config of a variant: ``CBF``, ``CBF-superellipse``
    (the CBF's ``barrier``), ``MPC``, ``MPC-ipopt`` (the MPC's ``solver``)."""
    name, _, option = variant.partition("-")
    if name not in S2_OPTION:
        raise ValueError(f"unknown S2 variant {variant!r}: CBF[-barrier] or MPC[-solver]")
    vcfg = {**cfg, "s2": {**cfg.get("s2", {})}}
    if option:
        key = name.lower()
        vcfg["s2"][key] = {**(cfg.get("s2", {}).get(key) or {}), S2_OPTION[name]: option}
    return name, vcfg


def bench_s2(instances_dir: Path, families: list[str], n: int, cfg: dict, variants: list[str],
             budget_s: float, log=print, split: str = "eval") -> pd.DataFrame:
    """One row per (variant, instance): strict success, planning ms, per-step solve ms."""
    rows = []
    # every name and every instance file checked before any work
    configs = {var: variant_config(var, cfg) for var in variants}
    sets = {fam: read_instances(instances_dir / fam / f"{split}.parquet")[:n] for fam in families}
    for fam, scs in sets.items():
        for var, (name, vcfg) in configs.items():
            planner = make_planner(name, vcfg)
            build = planner.prepare() if hasattr(planner, "prepare") else 0.0
            rows += bench_rows(planner, scs, fam, var, budget_s, build_s=build)
            d = pd.DataFrame([r for r in rows if r["family"] == fam and r["variant"] == var])
            log(f"{fam} {var}: success {100 * d.success.mean():.1f} %, mean {d.runtime_ms.mean():.0f} ms")
    return pd.DataFrame(rows)


def summarise_s2(df: pd.DataFrame) -> pd.DataFrame:
    g = df.groupby(["variant", "family"], sort=False)
    out = g.agg(n=("success", "size"), success=("success", "mean"),
                mean_ms=("runtime_ms", "mean"), p90_ms=("runtime_ms", lambda v: np.percentile(v, 90)),
                cpu_ms=("cpu_ms", "mean"), step_median_ms=("step_median_ms", "median"), step_p90_ms=("step_p90_ms", "median"),
                build_s=("build_s", "max")).reset_index()
    out["success"] *= 100
    paper = out.apply(lambda r: PAPER_S2[r.variant.split("-")[0]], axis=1)
    out["paper_success"] = [p["success"][f] for p, f in zip(paper, out.family)]
    out["paper_ms"] = [p["ms"][f] for p, f in zip(paper, out.family)]
    out["target_ms"] = [p["ms"][f] / (10 if v.startswith("MPC") else 1) for p, f, v in zip(paper, out.family, out.variant)]
    return out


def write_s2_report(df: pd.DataFrame, out: Path, cfg: dict, n: int, wall_s: float, split: str = "eval") -> None:
    s = summarise_s2(df)
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        "# System-2 benchmark (`dualmp bench s2`)",
        "",
        f"{n} {split} instances per family (the first {n} of `data/instances/{{family}}/{split}.parquet`), "
        f"every variant on the same instances in one run, one thread, on {platform.machine()} "
        f"({platform.processor() or 'cpu'}), Python {platform.python_version()}. Wall time {wall_s / 60:.1f} min.",
        "Success is the strict check (`metrics.verify`: swept disc on every segment, workspace, goal "
        "tolerance, horizon). Planning time is the closed-loop wall time per instance; the one-off NLP build "
        "(`build_s`) is excluded; CPU ms is the process time of the same call. Per-step times: median over instances of each instance's median / p90 "
        "solver time per step.",
        "",
        "Targets: CBF success ≥ paper, mean time ≤ paper; MPC success ≥ paper at a mean time ≤ paper/10.",
        "",
        "| variant | family | n | success % | paper % | mean ms | p90 ms | CPU ms | target ms | paper ms | step median ms | step p90 ms | build s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in s.itertuples(index=False):
        ok_s = "✓" if r.success >= r.paper_success else "✗"
        ok_t = "✓" if r.mean_ms <= r.target_ms else "✗"
        lines.append(
            f"| {r.variant} | {r.family} | {r.n} | {r.success:.1f} {ok_s} | {r.paper_success:.1f} | "
            f"{r.mean_ms:.0f} {ok_t} | {r.p90_ms:.0f} | {r.cpu_ms:.0f} | {r.target_ms:.0f} | {r.paper_ms:.0f} | "
            f"{r.step_median_ms:.2f} | {r.step_p90_ms:.2f} | {r.build_s:.2f} |")
    write_report(lines, df, out, "Config used (`s2` section)", cfg.get("s2", {}))


def run_s2(args, cfg: dict, log=print) -> None:
    t0 = time.perf_counter()
    fams = args.families or list(cfg["families"])
    split = args.split or "eval"
    df = bench_s2(Path(args.instances_dir), fams, args.n, cfg, args.variants, args.timeout, log, split=split)
    write_s2_report(df, Path(args.out), cfg, args.n, time.perf_counter() - t0, split=split)
    log(f"wrote {args.out}")
