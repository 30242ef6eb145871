"""Benchmarks (not tests): measured side by side in one run, medians and p90s.

`dualmp bench s2` runs each CBF barrier and each MPC solver option over the
first N instances of a split (eval, or probe to choose between them without
the eval split) of every family and writes `reports/bench/s2.md` with the
config used and the paper's numbers beside ours.
"""
from __future__ import annotations

import math
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .scenario import read_instances
from .rollout import solve_one
from .solve import make_planner
from .metrics import verify

# Paper Table 3 (success %, mean planning ms) for the S2 rows.
PAPER_S2 = {
    "CBF": {"success": dict(LS=96.0, DC=94.0, SW=59.7, MB=65.0, LSM=98.2, BT=78.8),
            "ms": dict(LS=121, DC=234, SW=934, MB=961, LSM=1258, BT=437)},
    "MPC": {"success": dict(LS=98.2, DC=94.0, SW=77.5, MB=69.5, LSM=76.2, BT=93.2),
            "ms": dict(LS=3439, DC=3688, SW=4886, MB=6140, LSM=12316, BT=3781)},
}


# Where each planner's stats keep its per-step solver time (median, p90), in ms.
_STEP_KEYS = (("solve_ms_median", "solve_ms_p90"), ("qp_median_ms", "qp_p90_ms"))


def _step_times(stats: dict) -> tuple[float, float]:
    """Median and p90 per-step solver time (ms) of one rollout, whatever the planner."""
    for med, p90 in _STEP_KEYS:
        if med in stats:
            return float(stats[med]), float(stats[p90])
    return math.nan, math.nan


def _bench_rows(planner, scs: list, family: str, variant: str, budget_s: float, **extra) -> list[dict]:
    """Plan each instance once; strict success, wall and CPU time, per-step solver times.

    CPU time is the process's, so it stays comparable when other jobs share the cores."""
    rows = []
    for sc in scs:
        c0 = time.process_time()
        ro = solve_one(planner, sc, budget_s)
        cpu_ms = 1e3 * (time.process_time() - c0)
        med, p90 = _step_times(ro.stats)
        rows.append({
            "family": family, "variant": variant, "instance_id": sc.instance_id,
            "success": bool(verify(sc, ro.states).success), "status": ro.status,
            "runtime_ms": 1e3 * ro.wall_time_s, "cpu_ms": cpu_ms, "steps": ro.steps,
            "step_median_ms": med, "step_p90_ms": p90, **extra,
        })
    return rows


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
            rows += _bench_rows(planner, scs, fam, var, budget_s, build_s=build)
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


def _write_report(lines: list[str], df: pd.DataFrame, out: Path, cfg_title: str, cfg_section: dict) -> None:
    """Append failures by status and the config used; write the Markdown and the per-instance CSV."""
    import yaml

    fails = df[~df.success].groupby(["variant", "family", "status"]).size()
    lines = lines + ["", "## Failures by status", "", "| variant | family | status | count |", "| --- | --- | --- | --- |"]
    lines += [f"| {v} | {f} | {st} | {c} |" for (v, f, st), c in fails.items()]
    lines += ["", f"## {cfg_title}", "", "```yaml", yaml.safe_dump(cfg_section, sort_keys=True).strip(), "```", ""]
    out.write_text("\n".join(lines))
    df.to_csv(out.with_suffix(".csv"), index=False)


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
    _write_report(lines, df, out, "Config used (`s2` section)", cfg.get("s2", {}))


def run_s2(args, cfg: dict, log=print) -> None:
    t0 = time.perf_counter()
    fams = args.families or list(cfg["families"])
    split = args.split or "eval"
    df = bench_s2(Path(args.instances_dir), fams, args.n, cfg, args.variants, args.timeout, log, split=split)
    write_s2_report(df, Path(args.out), cfg, args.n, time.perf_counter() - t0, split=split)
    log(f"wrote {args.out}")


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
            r = _bench_rows(planner, scs, fam, label, args.timeout, train_s=train_s,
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
    _write_report(lines, df, out, "Training config used (`s1`)", cfg.get("s1", {}))
    log(f"wrote {out}")


# ---------------------------------------------------------------- MC hand-over
DEFAULT_HANDOVER_VARIANTS = (
    {"handover": "restart"},
    {"handover": "interleave", "progress_window": 40},
    {"handover": "interleave", "progress_window": 80},
    {"handover": "interleave", "progress_window": 160},
)


def _variant_label(v: dict) -> str:
    return ", ".join(f"{k}={val}" for k, val in v.items()) or "config"


def run_handover(args, cfg: dict, log=print) -> pd.DataFrame:
    """MPC and DMP-MPC under each `dual` override, side by side per instance
    (every variant plans the same instance before the next instance), on the
    first N instances of a split (the probe split by default: tuning must not
    look at the eval split the tables report)."""
    import json

    from .configurations import registry

    t0 = time.perf_counter()
    reg = registry(cfg)
    if args.arm not in reg or reg[args.arm].mc is None:
        raise ValueError(f"--arm {args.arm!r} is not a dual configuration of the registry")
    variants = [json.loads(v) if isinstance(v, str) else dict(v) for v in (args.variants or DEFAULT_HANDOVER_VARIANTS)]
    fams = args.families or list(cfg["families"])
    stage = getattr(args, "stage", None) or "base"
    rows = []
    for fam in fams:
        scs = read_instances(Path(args.instances_dir) / fam / f"{args.split or 'probe'}.parquet")[: args.n]
        paths = {t: str(Path(args.models_dir) / fam / t / f"{stage}.pt") for t in ("cbf", "mpc")}
        planners = {"MPC": make_planner("MPC", cfg)}
        for v in variants:  # the arm's registry entry with the variant's MC settings
            planners[_variant_label(v)] = reg[args.arm].with_mc(**v).build(paths)
        planners["MPC"].prepare(scs[0].dt if scs else 0.075)
        for sc in scs:
            for label, p in planners.items():
                if label == "MPC":
                    ro = solve_one(p, sc, args.timeout)
                    ok = bool(verify(sc, ro.states).success)
                    rows.append({"family": fam, "variant": label, "instance_id": sc.instance_id, "success": ok,
                                 "runtime_ms": 1e3 * ro.wall_time_s, "s1_ms": 0.0, "s2_ms": 1e3 * ro.wall_time_s,
                                 "solved_by": "S2" if ok else "none", "repairs": 0})
                    continue
                ro, out = p.plan_with_outcome(sc, args.timeout)
                rows.append({"family": fam, "variant": label, "instance_id": sc.instance_id,
                             "success": bool(verify(sc, ro.states).success), "runtime_ms": out.runtime_ms,
                             "s1_ms": out.s1_ms, "s2_ms": out.s2_ms, "solved_by": out.solved_by,
                             "repairs": out.repairs})
        d = pd.DataFrame([r for r in rows if r["family"] == fam])
        log(f"{fam}: " + "; ".join(f"{k} {g.runtime_ms.mean():.0f} ms" for k, g in d.groupby("variant", sort=False)))
    df = pd.DataFrame(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out.with_suffix(".csv"), index=False)
    g = df.groupby(["variant", "family"], sort=False).agg(
        n=("success", "size"), success=("success", "mean"), mean_ms=("runtime_ms", "mean"),
        median_ms=("runtime_ms", "median"), s1_ms=("s1_ms", "mean"), s2_ms=("s2_ms", "mean"),
        s1_solves=("solved_by", lambda s: int((s == "S1").sum())), repairs=("repairs", "mean")).reset_index()
    base = g[g.variant == "MPC"].set_index("family")["mean_ms"]
    g["ratio"] = g["mean_ms"] / g["family"].map(base)
    lines = [
        f"# MC hand-over benchmark (`dualmp bench handover`)", "",
        f"{args.arm} (S1 models `{stage}.pt`) under each `dual` override beside "
        f"MPC alone, on the first {args.n} instances of the "
        f"**{args.split or 'probe'}** split per family; each instance is planned by every variant before the next one, "
        f"one thread, {platform.machine()}, Python {platform.python_version()}. Wall time "
        f"{(time.perf_counter() - t0) / 60:.1f} min. Ratio = mean runtime / MPC mean runtime on the same "
        "instances; macro ratio = the ratio of the family-averaged means (Table 2's averaging).", "",
        "| variant | macro ratio | macro success % | " + " | ".join(f"{f} ratio" for f in fams) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in fams) + " |",
    ]
    for v, gv in g.groupby("variant", sort=False):
        gv = gv.set_index("family")
        macro = gv["mean_ms"].mean() / base.reindex(gv.index).mean()
        lines.append(f"| {v} | {macro:.2f} | {100 * gv['success'].mean():.1f} | "
                     + " | ".join(f"{gv.loc[f, 'ratio']:.2f}" for f in fams) + " |")
    lines += ["", "| variant | family | n | success % | mean ms | median ms | S1 ms | S2 ms | S1 solves | repairs | ratio |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in g.itertuples(index=False):
        lines.append(f"| {r.variant} | {r.family} | {r.n} | {100 * r.success:.1f} | {r.mean_ms:.0f} | {r.median_ms:.0f} | "
                     f"{r.s1_ms:.0f} | {r.s2_ms:.0f} | {r.s1_solves} | {r.repairs:.2f} | {r.ratio:.2f} |")
    out.write_text("\n".join(lines) + "\n")
    log(f"wrote {out} and {out.with_suffix('.csv')}")
    return df
