"""`dualmp ...`: one subcommand per pipeline step, so every Snakemake rule also runs by hand."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import config as cfgmod
from .scenario import InstanceFileError


SINGLE_SYSTEMS = ("NN", "CBF", "MPC")  # one system with the config's defaults, when not a registry name


class CLIError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- instances
def cmd_instances(a: argparse.Namespace) -> None:
    from .families import generate_split
    from .scenario import write_instances

    cfg = cfgmod.load(a.config)
    if a.family not in cfg["family_params"]:
        raise CLIError(f"family {a.family!r} has no entry under family_params")
    if a.split not in cfg["splits"]:
        raise CLIError(f"split {a.split!r} is not one of {sorted(cfg['splits'])}")
    t0 = time.perf_counter()
    scenarios = generate_split(a.family, a.split, cfg)
    write_instances(scenarios, a.out)
    rejected = sum(s.draws - 1 for s in scenarios)
    _log(f"{a.family}/{a.split}: {len(scenarios)} instances, {rejected} rejected draws, "
         f"{time.perf_counter() - t0:.1f} s -> {a.out}")


# ---------------------------------------------------------------- show
def cmd_show(a: argparse.Namespace) -> None:
    from .reports.figures import save_scenario_figure
    from .scenario import read_instances

    scenarios = read_instances(a.instances)
    if not 0 <= a.index < len(scenarios):
        raise CLIError(f"index {a.index} out of range: {a.instances} holds {len(scenarios)} instances")
    save_scenario_figure(scenarios[a.index], a.out)
    _log(f"wrote {a.out}")


# ---------------------------------------------------------------- solve
def _load_scenarios(path: str, index: int | None, shard_spec: str | None):
    from .scenario import read_instances
    from .solve import shard

    scenarios = read_instances(path)
    if index is not None:
        if not 0 <= index < len(scenarios):
            raise CLIError(f"index {index} out of range: {path} holds {len(scenarios)} instances")
        scenarios = [scenarios[index]]
    try:
        return shard(scenarios, shard_spec)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _write_parquet(df, path: str) -> None:
    """Write atomically: a killed job leaves no half-written file behind."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    df.to_parquet(tmp, index=False, engine="pyarrow", compression="zstd")
    os.replace(tmp, path)


def _build_planner(name: str, cfg: dict, model: str | None):
    """The planner named ``name``: a configuration of the config's registry, else one of the
    single systems (NN, CBF, MPC) with the config's default settings (the bootstrap
    teachers and the continual-learning probes).  Returns (planner, settings hash)."""
    from .configurations import ConfigurationError, registry
    from .solve import make_planner

    try:
        reg = registry(cfg) if cfg.get("configurations") else {}
        if name in reg:
            return reg[name].build(model), reg[name].settings_hash
        if name in SINGLE_SYSTEMS:
            return make_planner(name, cfg, model), ""
    except (ValueError, FileNotFoundError) as exc:  # ConfigurationError is a ValueError
        raise CLIError(str(exc)) from None
    known = ", ".join(list(reg) or SINGLE_SYSTEMS)
    raise CLIError(f"unknown planner {name!r}: not a configuration of the registry ({known}) "
                   f"nor one of {', '.join(SINGLE_SYSTEMS)}")


def cmd_solve(a: argparse.Namespace) -> None:
    from .solve import solve_batch
    from .torch_setup import single_thread

    single_thread()
    cfg = cfgmod.load(a.config) if a.config else {}
    timeout = a.timeout if a.timeout is not None else cfg.get("s2", {}).get("timeout_s", 60.0)
    planner, config_hash = _build_planner(a.planner, cfg, a.model)
    scenarios = _load_scenarios(a.instances, a.index, a.shard)
    if hasattr(planner, "prepare"):
        t = planner.prepare()
        _log(f"{a.planner}: one-off solver build {t:.2f} s (not charged to any instance)")
    results, trajs, _ = solve_batch(planner, scenarios, float(timeout), a.planner, log=_log, config_hash=config_hash)
    _write_parquet(results, a.out)
    if a.trajectories:
        _write_parquet(trajs, a.trajectories)
    _log(f"{a.planner}: {int(results['success'].sum())}/{len(results)} strict successes -> {a.out}")


def cmd_gather(a: argparse.Namespace) -> None:
    """Concatenate shards in instance order; every instance exactly once."""
    import pandas as pd

    from .scenario import read_instances, read_table

    ids = [s.instance_id for s in read_instances(a.instances)]
    for inputs, out, what in ((a.results, a.out, "result"), (a.trajectories, a.trajectories_out, "trajectory")):
        if not inputs:
            continue
        df = pd.concat([read_table(p, ("instance_id", "planner"), what) for p in inputs], ignore_index=True)
        dup = df["instance_id"][df["instance_id"].duplicated()].tolist()
        missing = sorted(set(ids) - set(df["instance_id"]))
        extra = sorted(set(df["instance_id"]) - set(ids))
        if dup or missing or extra:
            raise CLIError(f"{what} shards do not cover {a.instances} exactly once: "
                           f"{len(missing)} missing {missing[:3]}, {len(dup)} duplicated {dup[:3]}, "
                           f"{len(extra)} unknown {extra[:3]}")
        df = df.set_index("instance_id").loc[ids].reset_index()
        _write_parquet(df, out)
        _log(f"gathered {len(df)} {what} rows -> {out}")


def cmd_tables(a: argparse.Namespace) -> None:
    from .configurations import registry
    from .reports.ablation import write_ablation
    from .reports.table1 import write_table1
    from .reports.tables import build_tables

    cfg = cfgmod.load(a.config)
    try:
        reg = registry(cfg)
        paths = build_tables(Path(a.results_dir), Path(a.out), a.families, reg, a.planners)
        paths += write_table1(reg, Path(a.out))
        if cfg.get("ablation"):
            paths += write_ablation(Path(a.results_dir), Path(a.out), a.families, reg, list(cfg["ablation"]))
    except (FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {len(paths)} table files under {a.out}")


def cmd_pareto(a: argparse.Namespace) -> None:
    from .configurations import registry
    from .reports.pareto import write_pareto

    cfg = cfgmod.load(a.config)
    try:
        paths = write_pareto(Path(a.results_dir), a.families, registry(cfg), Path(a.csv), Path(a.figure), a.planners)
    except (FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {', '.join(str(p) for p in paths)}")


def cmd_demos(a: argparse.Namespace) -> None:
    """Successful teacher rollouts -> one row per state-control pair."""
    import numpy as np
    import pandas as pd

    from .learning.demos import DEMO_COLUMNS, demo_rows
    from .scenario import read_table

    res = pd.concat([read_table(p, ("instance_id", "success"), "result") for p in a.results], ignore_index=True)
    trj = pd.concat([read_table(p, ("instance_id", "x", "y", "ux", "uy"), "trajectory") for p in a.trajectories],
                    ignore_index=True)
    ok = set(res.loc[res["success"].astype(bool), "instance_id"])
    frames = [
        demo_rows(r.instance_id, a.family, a.teacher, np.stack([r.x, r.y], axis=1), np.stack([r.ux, r.uy], axis=1).reshape(-1, 2))
        for r in trj[trj["instance_id"].isin(ok)].sort_values("instance_id").itertuples(index=False)
    ]
    out = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(DEMO_COLUMNS))
    out["step"] = out["step"].astype("int64")
    _write_parquet(out, a.out)
    _log(f"demos {a.family}/{a.teacher}: {len(ok)}/{len(res)} successful teacher rollouts, {len(out)} rows -> {a.out}")


# ---------------------------------------------------------------- train
def cmd_train(a: argparse.Namespace) -> None:
    import pandas as pd

    from .learning.demos import DEMO_COLUMNS
    from .learning.train import save_checkpoint, train_model
    from .scenario import read_instances, read_table
    from .torch_setup import single_thread

    single_thread()
    cfg = cfgmod.load(a.config)
    demos = read_table(a.demos, DEMO_COLUMNS, "demonstration")
    if demos.empty:
        raise CLIError(f"demonstration file {a.demos} has no rows: the teacher solved no training instance")
    scenarios = {s.instance_id: s for path in a.instances for s in read_instances(path)}
    unknown = sorted(set(demos["instance_id"]) - set(scenarios))
    if unknown:
        raise CLIError(f"{a.demos} refers to instances missing from {' '.join(a.instances)}: {', '.join(unknown[:5])}")
    train_cfg = dict(cfg["s1"]["train"])
    n_boot = len(demos)
    if a.init:
        # a DAgger round: fine-tune the previous model on bootstrap + every round's relabels
        from .learning.dagger import DAGGER_COLUMNS, DaggerSettings, mixture

        dag_cfg = _dagger_section(cfg, a.section)
        train_cfg.update({k: dag_cfg[k] for k in ("epochs", "lr") if k in dag_cfg})
        parts = []
        for i, path in enumerate(a.dagger or []):
            d = read_table(path, DAGGER_COLUMNS, "DAgger relabel")
            d["traj_id"] = f"{i}:" + d["traj_id"].astype(str)  # keep the rounds' trajectories apart
            parts.append(d)
        dagger = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(DAGGER_COLUMNS))
        unknown = sorted(set(dagger["instance_id"]) - set(scenarios))
        if unknown:
            raise CLIError(f"DAgger relabels refer to instances missing from {' '.join(a.instances)}: {', '.join(unknown[:5])}")
        try:
            demos = mixture(demos, dagger, DaggerSettings.from_config(dag_cfg).replay)
        except ValueError as exc:
            raise CLIError(f"config key '{a.section}': {exc}") from None
    elif a.dagger:
        raise CLIError("--dagger needs --init (the model the relabels were collected with)")
    t0 = time.perf_counter()
    try:
        ckpt = train_model(demos, scenarios, train_cfg, log_csv=a.log_csv, init=a.init)
    except KeyError as exc:
        raise CLIError(f"config key 's1.train': {exc.args[0]}") from None
    save_checkpoint(ckpt, a.out)
    what = f"fine-tuned {a.init} on {n_boot} bootstrap + {len(demos) - n_boot} DAgger rows" if a.init else \
        f"trained S1 on {len(demos)} rows of {demos['instance_id'].nunique()} demonstrations"
    _log(f"{what} in {time.perf_counter() - t0:.1f} s -> {a.out}")


def _dagger_section(cfg: dict, name: str) -> dict:
    """The config section holding the DAgger settings: ``s1.dagger`` (train split) or ``continual``."""
    return dict((cfg.get("s1", {}).get("dagger") if name == "s1.dagger" else cfg.get(name)) or {})


def cmd_dagger(a: argparse.Namespace) -> None:
    """S1 on every instance; S2 relabels on the rejected ones (learning/dagger.py)."""
    from .learning.dagger import DaggerSettings, collect
    from .solve import make_planner
    from .torch_setup import single_thread

    single_thread()
    cfg = cfgmod.load(a.config)
    timeout = float(cfg.get("s2", {}).get("timeout_s", 60.0))
    scenarios = _load_scenarios(a.instances, None, a.shard)
    section = _dagger_section(cfg, a.section)
    if a.block is not None:  # a continual-learning block of the (eval) instances
        from .learning.dagger import block_of

        try:
            keep = set(block_of([s.instance_id for s in scenarios], a.block, int(section["blocks"]),
                                int(section["seed"])))
        except (KeyError, ValueError) as exc:
            raise CLIError(f"config section '{a.section}': {exc}") from None
        scenarios = [s for s in scenarios if s.instance_id in keep]
    try:
        settings = DaggerSettings.from_config(section)
        s1 = make_planner("NN", cfg, a.model)
        teacher = make_planner(TEACHER_PLANNERS[a.teacher], cfg)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(str(exc)) from None
    if hasattr(teacher, "prepare"):
        teacher.prepare()
    rows, summary = collect(s1, teacher, scenarios, settings, timeout, a.teacher, log=_log)
    _write_parquet(rows, a.out)
    if a.summary:
        _write_parquet(summary, a.summary)
    rej = int((~summary["s1_success"]).sum())
    _log(f"dagger {a.teacher}: S1 rejected on {rej}/{len(summary)}; {int(summary['labels_ok'].sum())}/"
         f"{int(summary['relabelled'].sum())} relabels solved, {len(rows)} rows -> {a.out}")


def cmd_probe_gather(a: argparse.Namespace) -> None:
    """One (family, teacher)'s probe results per stage -> probe.parquet (docs/data.md)."""
    from .reports.continual import probe_frame

    files = {}
    for spec in a.stage:
        stage, sep, path = spec.partition("=")
        if not sep or not stage or not path:
            raise CLIError(f"--stage wants STAGE=FILE, got {spec!r}")
        files[stage] = path
    try:
        df = probe_frame(files, a.family, a.teacher)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    _write_parquet(df, a.out)
    _log(f"probe {a.family}/{a.teacher}: {len(files)} stages x {len(df) // max(len(files), 1)} instances -> {a.out}")


def cmd_table4(a: argparse.Namespace) -> None:
    """Table 4 and the continual-learning figures from the probe.parquet files."""
    from .reports.continual import (PROBE_COLUMNS, macro_deltas, plot_continual, stage_names, table4,
                                    teacher_difference, write_table4)
    from .scenario import read_table

    stages = stage_names(a.blocks)
    probes = {}
    for path in a.probes:
        df = read_table(path, PROBE_COLUMNS, "probe")
        missing = sorted(set(stages) - set(df["stage"]))
        if missing:
            raise CLIError(f"{path} lacks the stages {', '.join(missing)}")
        probes[(str(df["family"].iloc[0]), str(df["teacher"].iloc[0]))] = df
    t4 = table4(probes, stages)
    try:
        td = teacher_difference(probes, stages)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    paths = write_table4(t4, stages, a.out, macro_deltas(probes, stages), td) + plot_continual(t4, stages, a.figures)
    _log(f"wrote {len(paths)} files: {', '.join(str(p) for p in paths)}")


# ---------------------------------------------------------------- bench
def cmd_bench(a: argparse.Namespace) -> None:
    from .torch_setup import single_thread

    single_thread()
    cfg = cfgmod.load(a.config)
    a.out = a.out or f"reports/bench/{a.what}.md"
    if a.what == "s2":
        from .bench import run_s2

        run_s2(a, cfg, log=_log)
    elif a.what == "s1":
        from .bench import run_s1

        run_s1(a, cfg, log=_log)
    elif a.what == "handover":
        from .bench import run_handover

        if a.variants == BENCH_S2_VARIANTS:
            a.variants = None  # the hand-over defaults, not the S2 solver list
        run_handover(a, cfg, log=_log)
    elif a.what == "quality":
        from .bench_quality import DEFAULT_VARIANTS, run_quality

        if a.variants == BENCH_S2_VARIANTS:
            a.variants = list(DEFAULT_VARIANTS)
        run_quality(a, cfg, log=_log)


TEACHER_PLANNERS = {"cbf": "CBF", "mpc": "MPC"}
BENCH_S2_VARIANTS = ["CBF", "MPC-fatrop", "MPC-ipopt", "MPC-sqp_rti"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dualmp", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("instances", help="generate one (family, split) instance set as Parquet")
    s.add_argument("--family", required=True)
    s.add_argument("--split", required=True)
    s.add_argument("--config", nargs="+", required=True, help="config file(s), later ones overlay earlier")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_instances)

    s = sub.add_parser("show", help="draw one instance (workspace, obstacles, drift, reference route)")
    s.add_argument("--instances", required=True)
    s.add_argument("--index", type=int, default=0)
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("solve", help="plan every instance of a file with one planner (one result row each)")
    s.add_argument("--instances", required=True)
    s.add_argument("--planner", required=True,
                   help="a configuration of the config's registry (NN, DMP-MPC, DMP-MPC-paper, ...), or one of "
                        "NN / CBF / MPC alone with the config's default settings")
    s.add_argument("--model", help="the configuration's S1 checkpoint (NN and DMP-*)")
    s.add_argument("--index", type=int, help="solve only this instance")
    s.add_argument("--shard", help="k/n: solve every n-th instance from k (k from 0)")
    s.add_argument("--config", nargs="+", help="config file(s) for solver settings and the timeout")
    s.add_argument("--timeout", type=float, help="wall-clock seconds per instance (default: config s2.timeout_s or 60)")
    s.add_argument("--out", required=True, help="results Parquet")
    s.add_argument("--trajectories", help="trajectories Parquet")
    s.set_defaults(func=cmd_solve)

    s = sub.add_parser("gather", help="join evaluation shards into one file per (family, planner)")
    s.add_argument("--instances", required=True, help="the instance file the shards cover")
    s.add_argument("--results", nargs="+", required=True)
    s.add_argument("--out", required=True)
    s.add_argument("--trajectories", nargs="+")
    s.add_argument("--trajectories-out")
    s.set_defaults(func=cmd_gather)

    s = sub.add_parser("tables", help="Tables 1, 2, 3, 5, the ablation (Markdown, CSV, LaTeX) and the comparison "
                                      "with the paper")
    s.add_argument("--results-dir", default="data/results")
    s.add_argument("--config", nargs="+", required=True, help="config file(s): the configuration registry")
    s.add_argument("--families", nargs="+", required=True)
    s.add_argument("--planners", nargs="+", help="a subset of the registry's configurations (default: all)")
    s.add_argument("--out", default="reports/tables")
    s.set_defaults(func=cmd_tables)

    s = sub.add_parser("pareto", help="mean runtime against mean Q per configuration (figure and CSV)")
    s.add_argument("--results-dir", default="data/results")
    s.add_argument("--config", nargs="+", required=True, help="config file(s): the configuration registry")
    s.add_argument("--families", nargs="+", required=True)
    s.add_argument("--planners", nargs="+", help="a subset of the registry's configurations (default: all)")
    s.add_argument("--csv", default="reports/tables/pareto.csv")
    s.add_argument("--figure", default="reports/figures/pareto", help="path stem: writes .png and .pdf")
    s.set_defaults(func=cmd_pareto)

    s = sub.add_parser("demos", help="bootstrap demonstrations from a teacher's results and trajectories")
    s.add_argument("--family", required=True)
    s.add_argument("--teacher", required=True, choices=["cbf", "mpc"])
    s.add_argument("--results", nargs="+", required=True)
    s.add_argument("--trajectories", nargs="+", required=True)
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_demos)

    s = sub.add_parser("train", help="train an S1 base model from bootstrap demonstrations (or fine-tune one: a DAgger round)")
    s.add_argument("--demos", required=True)
    s.add_argument("--instances", required=True, nargs="+",
                   help="the instance file(s) the demonstrations and relabels were solved on")
    s.add_argument("--config", nargs="+", required=True)
    s.add_argument("--out", required=True, help="checkpoint (.pt)")
    s.add_argument("--log-csv", help="per-epoch loss terms")
    s.add_argument("--init", help="fine-tune this checkpoint (a DAgger round; epochs and lr from s1.dagger)")
    s.add_argument("--dagger", nargs="+", help="DAgger relabel files (dualmp dagger) mixed with the demonstrations")
    s.add_argument("--section", default="s1.dagger", choices=["s1.dagger", "continual"],
                   help="with --init: the config section of the epochs, lr and replay share")
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("dagger", help="roll S1 out and relabel its rejected rollouts with the S2 teacher")
    s.add_argument("--model", required=True, help="the S1 checkpoint to roll out")
    s.add_argument("--teacher", required=True, choices=list(TEACHER_PLANNERS))
    s.add_argument("--instances", required=True)
    s.add_argument("--shard", help="k/n: every n-th instance from k")
    s.add_argument("--config", nargs="+", required=True)
    s.add_argument("--out", required=True, help="relabel rows Parquet (demonstration columns + traj_id)")
    s.add_argument("--summary", help="one row per instance: S1 outcome and relabel counts")
    s.add_argument("--section", default="s1.dagger", choices=["s1.dagger", "continual"],
                   help="the config section of the relabel settings (and, with --block, of blocks and seed)")
    s.add_argument("--block", type=int, help="continual learning: relabel only this block (0-based) of the instances")
    s.set_defaults(func=cmd_dagger)

    s = sub.add_parser("probe-gather", help="continual learning: one (family, teacher)'s probe results per stage")
    s.add_argument("--family", required=True)
    s.add_argument("--teacher", required=True, choices=list(TEACHER_PLANNERS))
    s.add_argument("--stage", nargs="+", required=True, help="STAGE=FILE, e.g. Base=probe_Base.parquet, in order")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_probe_gather)

    s = sub.add_parser("table4", help="Table 4 (continual learning) and its figures from probe.parquet files")
    s.add_argument("--probes", nargs="+", required=True)
    s.add_argument("--blocks", type=int, required=True)
    s.add_argument("--out", default="reports/tables")
    s.add_argument("--figures", default="reports/figures")
    s.set_defaults(func=cmd_table4)

    s = sub.add_parser("bench", help="benchmarks (not tests): S2 solvers, S1, MC hand-over, side by side")
    s.add_argument("what", choices=["s2", "s1", "handover", "quality"])
    s.add_argument("--config", nargs="+", default=["config/config.yaml"])
    s.add_argument("--instances-dir", default="data/instances")
    s.add_argument("--families", nargs="+")
    s.add_argument("--n", type=int, default=20, help="eval instances per family")
    s.add_argument("--variants", nargs="+", default=BENCH_S2_VARIANTS,
                   help="s2: solver variants; handover: JSON `dual` overrides, e.g. '{\"progress_window\": 40}'; "
                        "quality: registry names, optionally NAME+{json} with MC settings and an \"s1\" object")
    s.add_argument("--split", help="s1: the split (default eval); handover, quality: the split to tune on (default probe)")
    s.add_argument("--capture-radii", type=float, nargs="+", help="s1: terminal-capture radii (m) to compare")
    s.add_argument("--stages", nargs="+", help="s1: model stages to compare (base, dagger1, ...; default base)")
    s.add_argument("--stage", help="handover: the S1 model stage (base, dagger1, ...; default base)")
    s.add_argument("--arm", default="DMP-MPC", help="handover: the DMP configuration")
    s.add_argument("--timeout", type=float, default=60.0)
    s.add_argument("--models-dir", default="data/models", help="s1, quality: the S1 models")
    s.add_argument("--demos-dir", default="data/demos", help="s1: bootstrap demonstrations")
    s.add_argument("--out", help="report (default reports/bench/{what}.md)")
    s.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (CLIError, cfgmod.ConfigError, InstanceFileError) as exc:
        print(f"dualmp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
