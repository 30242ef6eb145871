"""`dualmp ...`: one subcommand per pipeline step, so every Snakemake rule also runs by hand."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from . import config as cfgmod
from .io import CorruptFileError

# Heavy libraries (pandas, torch, CasADi, matplotlib) are imported inside the
# subcommands that need them: each Snakemake job is one CLI call, so start-up
# time is paid once per job.


SINGLE_SYSTEMS = ("NN", "CBF", "MPC")  # one system with the config's defaults, when not a registry name


class CLIError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- instances
def cmd_instances(a: argparse.Namespace) -> None:
    from .families import generate_split
    from .scenario import write_instances

    if a.from_files:
        return instances_from_files(a)
    if not (a.family and a.split and a.config):
        raise CLIError("instances needs --family, --split and --config (or --from FILE ... for your own scenarios)")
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


def instances_from_files(a: argparse.Namespace) -> None:
    """Hand-written scenario files -> one instance set (dualmp/userscenario.py)."""
    from .scenario import write_instances
    from .userscenario import instances_from_files as convert

    robot = cfgmod.load(a.config).get("robot") if a.config else None
    scenarios = convert(a.from_files, robot, a.family or "custom", a.split or "eval")
    write_instances(scenarios, a.out)
    _log(f"{len(scenarios)} scenarios from {len(a.from_files)} file(s) -> {a.out}")


# ---------------------------------------------------------------- show
def cmd_show(a: argparse.Namespace) -> None:
    from .reports.trajectories import show_instance

    if a.planners and not a.results_dir:
        raise CLIError("--planners needs --results-dir (e.g. data/results)")
    try:
        show_instance(a.instances, a.index, a.out, a.results_dir, a.planners or (), a.trajectories_dir)
    except (IndexError, FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {a.out}")


# ---------------------------------------------------------------- solve
def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def _load_scenarios(path: str, index: int | None, shard_spec: str | None, robot: dict | None = None,
                    first: int | None = None):
    from .userscenario import load_instances

    # a Parquet instance set, or a YAML/JSON scenario file
    return _select(load_instances(path, robot), path, index, shard_spec, first)


def _select(scenarios: list, path: str, index: int | None, shard_spec: str | None, first: int | None = None):
    """The instances one solve covers: the first N (a study, before sharding: shards split
    those), then one index or every n-th from k."""
    from .solve import shard

    if first is not None:
        scenarios = scenarios[:first]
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
    from .io import write_parquet

    write_parquet(df, path)


def _build_planner(name: str, cfg: dict, model: str | None, portfolio: str | None, reg: dict):
    """The planner named ``name`` (checked by _check_planner): a configuration of the
    config's registry ``reg``, else one of the single systems (NN, CBF, MPC) with the
    config's default settings (the bootstrap teachers and the continual-learning probes).
    Returns (planner, settings hash)."""
    from .solve import make_planner

    try:
        if name in reg:
            return reg[name].build(model, portfolio), reg[name].settings_hash
        return make_planner(name, cfg, model), ""
    except (ValueError, FileNotFoundError) as exc:  # ConfigurationError is a ValueError
        raise CLIError(str(exc)) from None


def _check_planner(name: str, reg: dict) -> None:
    """A name `solve` can build: a configuration of the registry or a single system."""
    if name not in reg and name not in SINGLE_SYSTEMS:
        known = ", ".join(list(reg) or SINGLE_SYSTEMS)
        raise CLIError(f"unknown planner {name!r}: not a configuration of the registry ({known}) "
                       f"nor one of {', '.join(SINGLE_SYSTEMS)}")


def _fill(template: str | None, **fields: str) -> str | None:
    """A path template with {planner}, {teacher} or {stage} filled in (other braces kept)."""
    if template is None:
        return None
    for k, v in fields.items():
        template = template.replace("{" + k + "}", v)
    return template


def cmd_solve(a: argparse.Namespace) -> None:
    """Every instance with one planner, or with several in turn (one process: the imports,
    the config and the instances are loaded once; each planner's rows are what a call of
    its own gives)."""
    from .torch_setup import set_threads

    set_threads(a.threads, load_torch=False)  # before the imports: S2-only planners never load torch
    from .configurations import registry
    from .solve import solve_batch
    from .userscenario import load_instances

    many = len(a.planner) > 1
    if len(set(a.planner)) < len(a.planner):
        raise CLIError(f"--planner names a planner twice: {' '.join(a.planner)}")
    if many:
        bad = [f"--{k}" for k, v in (("out", a.out), ("trajectories", a.trajectories))
               if v is not None and "{planner}" not in v]
        if bad:
            raise CLIError(f"with several planners, {' and '.join(bad)} must hold {{planner}} "
                           f"(e.g. --out data/results/LS/{{planner}}.parquet)")
    cfg = cfgmod.load(a.config) if a.config else {}
    timeout = a.timeout if a.timeout is not None else cfg.get("s2", {}).get("timeout_s", 60.0)
    try:
        reg = registry(cfg) if cfg.get("configurations") else {}
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    for name in a.planner:  # every name is known before any work
        _check_planner(name, reg)
    every = load_instances(a.instances, cfg.get("robot"))
    for name in a.planner:
        conf = reg.get(name)
        model = a.model
        if conf is not None and conf.s1 is not None:
            model = _fill(a.model, teacher=conf.s1.teacher, stage=conf.s1.stage)
        planner, config_hash = _build_planner(name, cfg, model, a.portfolio, reg)
        first = a.first
        if a.eval_counts and conf is not None and conf.eval_count is not None:
            first = conf.eval_count if first is None else min(first, conf.eval_count)
        scenarios = _select(every, a.instances, a.index, a.shard, first)
        if hasattr(planner, "prepare"):
            t = planner.prepare()
            _log(f"{name}: one-off solver build {t:.2f} s (not charged to any instance)")
        results, trajs, _ = solve_batch(planner, scenarios, float(timeout), name, log=_log, config_hash=config_hash)
        out = _fill(a.out, planner=name)
        _write_parquet(results, out)
        if a.trajectories:
            _write_parquet(trajs, _fill(a.trajectories, planner=name))
        _log(f"{name}: {int(results['success'].sum())}/{len(results)} strict successes -> {out}")


def cmd_portfolio(a: argparse.Namespace) -> None:
    """The portfolio MC's model table: train-split features and each solver's outcome."""
    import pandas as pd

    from .portfolio import fit_table
    from .scenario import read_instances, read_table

    cfg = cfgmod.load(a.config) if a.config else {}
    scenarios = _load_scenarios(a.instances, None, None, cfg.get("robot"))
    if any(sc.split != "train" for sc in scenarios):
        raise CLIError(f"{a.instances}: the portfolio model is fitted on the train split only")
    results = {}
    for solver, paths in (("cbf", a.cbf), ("mpc", a.mpc)):
        if paths:
            results[solver] = pd.concat([read_table(p, ("instance_id", "success", "runtime_ms"), "result")
                                         for p in paths], ignore_index=True)
    if not results:
        raise CLIError("give the results of at least one solver (--cbf, --mpc)")
    try:
        table = fit_table(scenarios, results)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    _write_parquet(table, a.out)
    _log(f"portfolio table: {len(table)} train instances, solvers {', '.join(results)} -> {a.out}")


def cmd_gather(a: argparse.Namespace) -> None:
    """Concatenate shards in instance order; every instance exactly once."""
    import pandas as pd

    from .scenario import read_instances, read_table

    ids = [s.instance_id for s in read_instances(a.instances)][:a.first]  # [:None] is all of them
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


def cmd_portfolio_bound(a: argparse.Namespace) -> None:
    from .reports.portfolio_bound import portfolio_bound, write_portfolio_bound

    try:
        paths = write_portfolio_bound(portfolio_bound(a.results_dir, a.families), a.out)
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
    from .torch_setup import set_threads

    set_threads(a.threads)
    from .learning.train import save_checkpoint, train_model
    from .scenario import read_instances, read_table

    cfg = cfgmod.load(a.config)
    # several files: a generalist S1 on the pooled demonstrations of several families
    demos = pd.concat([read_table(p, DEMO_COLUMNS, "demonstration") for p in a.demos], ignore_index=True)
    if demos.empty:
        raise CLIError(f"demonstration file(s) {' '.join(a.demos)} have no rows: the teacher solved no training instance")
    scenarios = {s.instance_id: s for path in a.instances for s in read_instances(path)}
    unknown = sorted(set(demos["instance_id"]) - set(scenarios))
    if unknown:
        raise CLIError(f"{' '.join(a.demos)} refer to instances missing from {' '.join(a.instances)}: {', '.join(unknown[:5])}")
    train_cfg = dict(cfg["s1"]["train"])
    n_boot = len(demos)
    if a.init:
        # a DAgger round: fine-tune the previous model on bootstrap + every round's relabels
        from .learning.dagger import DAGGER_COLUMNS, fine_tune_inputs

        rounds = [read_table(path, DAGGER_COLUMNS, "DAgger relabel") for path in a.dagger or []]
        unknown = sorted(set().union(*(r["instance_id"] for r in rounds)) - set(scenarios))
        if unknown:
            raise CLIError(f"DAgger relabels refer to instances missing from {' '.join(a.instances)}: {', '.join(unknown[:5])}")
        try:
            demos, train_cfg = fine_tune_inputs(demos, rounds, _dagger_section(cfg, a.section), train_cfg)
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


# ---------------------------------------------------------------- generalisation (issue 13)
def cmd_generalise(a: argparse.Namespace) -> None:
    from .torch_setup import set_threads

    set_threads(a.threads)
    from .configurations import ConfigurationError
    from .generalise import settings, solve_matrix_row
    from .scenario import read_instances

    cfg = cfgmod.load(a.config)
    try:
        n = int(settings(cfg)["eval_count"])
    except ConfigurationError as exc:
        raise CLIError(str(exc)) from None
    scenarios = {}
    for path in a.instances:
        scs = read_instances(path)[:n]  # the first N of the eval split (instance streams depend only on the index)
        if scs:
            scenarios[scs[0].family] = scs
    timeout = float(cfg.get("s2", {}).get("timeout_s", 60.0))
    try:
        rows = solve_matrix_row(cfg, a.teacher, a.train_family, a.model, scenarios, timeout, log=_log)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(str(exc)) from None
    _write_parquet(rows, a.out)
    _log(f"generalise {a.teacher}/{a.train_family}: {len(rows)} rows over {', '.join(scenarios)} -> {a.out}")


def cmd_generalisation(a: argparse.Namespace) -> None:
    from .generalise import arms, settings
    from .reports.generalisation import build, load_rows

    cfg = cfgmod.load(a.config)
    g, conf = settings(cfg), arms(cfg, "mpc")
    labels = {"nn": conf["NN"].label, "dual": conf["DMP"].label, "dual_name": g["dual"], "ref": conf["S2"].label}
    try:
        paths = build(load_rows(a.results), labels, int(g["eval_count"]), a.out, a.figure)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(str(exc)) from None
    _log("wrote " + " ".join(str(p) for p in paths))


def _dagger_section(cfg: dict, name: str) -> dict:
    """The config section holding the DAgger settings: ``s1.dagger`` (train split) or ``continual``."""
    return dict((cfg.get("s1", {}).get("dagger") if name == "s1.dagger" else cfg.get(name)) or {})


def cmd_dagger(a: argparse.Namespace) -> None:
    """S1 on every instance; S2 relabels on the rejected ones (learning/dagger.py)."""
    from .torch_setup import set_threads

    set_threads(a.threads)
    from .learning.dagger import DaggerSettings, collect
    from .solve import make_planner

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
    from .reports.cl_bands import with_q_intervals

    paths = write_table4(t4, stages, a.out, macro_deltas(probes, stages), td) + plot_continual(
        with_q_intervals(t4, probes, stages), stages, a.figures)
    _log(f"wrote {len(paths)} files: {', '.join(str(p) for p in paths)}")


# ---------------------------------------------------------------- figures and report tables
def _instance_and_runs(a: argparse.Namespace):
    """The scenario at --index (modulo the set's size, with a note) and its planners' runs."""
    from .reports.trajectories import default_trajectories_dir, load_runs, resolve_index
    from .scenario import read_instances

    scenarios = read_instances(a.instances)
    try:
        idx, note = resolve_index(a.index, len(scenarios))
        sc = scenarios[idx]
        runs = load_runs(a.results_dir, a.trajectories_dir or default_trajectories_dir(a.results_dir), sc.family,
                         a.planners, sc.instance_id)
    except (FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    if note:
        _log(f"{a.instances}: {note}")
    return sc, runs, note


def cmd_family_figure(a: argparse.Namespace) -> None:
    from .reports.trajectories import family_figure

    sc, runs, _ = _instance_and_runs(a)
    _log(f"wrote {', '.join(str(p) for p in family_figure(sc, runs, a.out))}")


def cmd_families_figure(a: argparse.Namespace) -> None:
    from .reports.trajectories import families_grid

    panels = []
    for path in a.instances:
        b = argparse.Namespace(**{**vars(a), "instances": path})
        sc, runs, _ = _instance_and_runs(b)
        panels.append((sc, runs))
    _log(f"wrote {', '.join(str(p) for p in families_grid(panels, a.out))}")


def cmd_quality_figure(a: argparse.Namespace) -> None:
    from .reports.trajectories import quality_figure

    sc, runs, note = _instance_and_runs(a)
    note = f"{sc.family} scenario {a.index}: {note}" if note else ""
    _log(f"wrote {', '.join(str(p) for p in quality_figure(sc, runs, a.out, note))}")


def _registry_planners(a: argparse.Namespace, whole_split: bool = False) -> list[str]:
    """The registry's configurations in its order (the tables' row order), or the named subset;
    ``whole_split``: only those evaluated on the whole eval split (no study's ``eval_count``)."""
    from .configurations import registry

    try:
        reg = registry(cfgmod.load(a.config))
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    unknown = sorted(set(a.planners or ()) - set(reg))
    if unknown:
        raise CLIError(f"not in the configuration registry: {', '.join(unknown)}")
    return [n for n in reg if (not a.planners or n in set(a.planners))
            and not (whole_split and reg[n].eval_count is not None)]


def _registry_report(build, a: argparse.Namespace) -> None:
    """A report over the registry's result files (charts, Q components) of the configurations
    evaluated on the whole eval split: one-line errors."""
    planners = _registry_planners(a, whole_split=True)
    try:
        paths = build(a.results_dir, a.out, a.families, planners)
    except (FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {', '.join(str(p) for p in paths)}")


def cmd_charts(a: argparse.Namespace) -> None:
    from .reports.charts import build_charts

    _registry_report(build_charts, a)


def cmd_qcomponents(a: argparse.Namespace) -> None:
    from .reports.qcomponents import build_qcomponents

    _registry_report(build_qcomponents, a)


def cmd_compute(a: argparse.Namespace) -> None:
    from .reports.compute import build_compute

    cfg = cfgmod.load(a.config)
    try:
        paths = build_compute(a.benchmarks, a.out, cfg, a.planners)
    except (FileNotFoundError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {', '.join(str(p) for p in paths)}")


def cmd_hyper(a: argparse.Namespace) -> None:
    from .reports.hyper import build_hyper

    cfg = cfgmod.load(a.config)
    for p in (a.base, a.dagger, a.continual):
        if p and not Path(p).is_file():
            raise CLIError(f"checkpoint {p} does not exist")
    try:
        paths = build_hyper(cfg, a.base, a.out, a.dagger, a.continual)
    except (KeyError, ValueError) as exc:
        raise CLIError(f"{exc}") from None
    _log(f"wrote {', '.join(str(p) for p in paths)}")


def cmd_html_table(a: argparse.Namespace) -> None:
    from .reports.html import md_file_to_html

    try:
        md_file_to_html(a.md, a.out)
    except FileNotFoundError as exc:
        raise CLIError(str(exc)) from None
    _log(f"wrote {a.out}")


# ---------------------------------------------------------------- bench
def cmd_bench(a: argparse.Namespace) -> None:
    from .torch_setup import single_thread

    single_thread()  # benchmarks: one thread, timings comparable across runs
    cfg = cfgmod.load(a.config)
    a.out = a.out or f"reports/bench/{a.what}.md"
    if a.what == "s2":
        from .bench import run_s2

        try:
            run_s2(a, cfg, log=_log)
        except (ValueError, FileNotFoundError) as exc:
            raise CLIError(str(exc)) from None
    elif a.what == "s1":
        from .bench import run_s1

        run_s1(a, cfg, log=_log)
    elif a.what == "robust":
        from .bench_robust import run_robust

        if a.model and not Path(a.model).exists():
            raise CLIError(f"S1 checkpoint {a.model} does not exist")
        run_robust(a, cfg, log=_log)
    elif a.what == "handover":
        from .bench import run_handover

        if a.variants == BENCH_S2_VARIANTS:
            a.variants = None  # the hand-over defaults, not the S2 solver list
        run_handover(a, cfg, log=_log)
    elif a.what == "ood":
        from .bench_ood import run_ood

        try:
            run_ood(a, cfg, log=_log)
        except (ValueError, FileNotFoundError) as exc:
            raise CLIError(str(exc)) from None
    elif a.what == "quality":
        from .bench_quality import DEFAULT_VARIANTS, run_quality

        if a.variants == BENCH_S2_VARIANTS:
            a.variants = list(DEFAULT_VARIANTS)
        run_quality(a, cfg, log=_log)


TEACHER_PLANNERS = {"cbf": "CBF", "mpc": "MPC"}
BENCH_S2_VARIANTS = ["CBF", "MPC-fatrop", "MPC-ipopt", "MPC-sqp_rti"]


CONFIG_HELP = "config file(s) (YAML or JSON), later ones overlay earlier ones"
THREADS_HELP = "torch and BLAS threads (default: $OMP_NUM_THREADS, which Snakemake sets to the job's threads, else 1)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dualmp", description=__doc__)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("instances", help="generate one (family, split) instance set as Parquet, or convert your own scenario files")
    s.add_argument("--family", help="benchmark family: LS, DC, SW, MB, LSM or BT; required unless --from "
                                    "(then the family column, default 'custom')")
    s.add_argument("--split", help="train, eval or probe (its count and seed come from the config); required "
                                   "unless --from (then the split column, default 'eval')")
    s.add_argument("--config", nargs="+", help=CONFIG_HELP + " (with --from: the robot defaults)")
    s.add_argument("--from", dest="from_files", nargs="+", metavar="FILE",
                   help="hand-written scenario files (YAML/JSON, README 'Your own scenarios') to convert")
    s.add_argument("--out", required=True, help="instance set Parquet to write")
    s.set_defaults(func=cmd_instances)

    s = sub.add_parser("show", help="draw one instance (workspace, obstacles, drift, reference route), "
                                    "optionally with the evaluated trajectories of some planners")
    s.add_argument("--instances", required=True, help="instance set Parquet or a YAML/JSON scenario file")
    s.add_argument("--index", type=int, default=0, help="row of the instance to draw (default 0)")
    s.add_argument("--out", required=True, help="PNG to write, 1050 x 750 pixels")
    s.add_argument("--results-dir", help="evaluation results, e.g. data/results (needed with --planners)")
    s.add_argument("--trajectories-dir", help="default: the results dir's sibling 'trajectories'")
    s.add_argument("--planners", nargs="+", help="overlay these planners' trajectories, e.g. MPC DMP-MPC")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("solve", help="plan every instance of a file with one planner, or with several in turn "
                                     "(one result row per instance and planner)")
    s.add_argument("--instances", required=True, help="a Parquet instance set or a YAML/JSON scenario file")
    s.add_argument("--planner", required=True, nargs="+",
                   help="a configuration of the config's registry (NN, DMP-MPC, DMP-MPC-paper, ...), or one of "
                        "NN / CBF / MPC alone with the config's default settings; several: each in turn, in "
                        "one process (then --out and --trajectories hold {planner})")
    s.add_argument("--model", help="the configuration's S1 checkpoint (NN and DMP-*); may hold {teacher} and "
                                   "{stage}, filled from each configuration (data/models/LS/{teacher}/{stage}.pt)")
    s.add_argument("--portfolio", help="the portfolio model table of a configuration with a portfolio of S2s "
                                       "(dualmp portfolio; data/portfolio/FAMILY.parquet)")
    s.add_argument("--index", type=int, help="solve only this instance")
    s.add_argument("--shard", help="k/n: solve every n-th instance from k (k from 0)")
    s.add_argument("--first", type=_positive_int, help="only the first N instances of the file (a study's "
                   "eval_count; applied before --shard)")
    s.add_argument("--eval-counts", action="store_true",
                   help="each configuration with an eval_count N in the registry (a study) solves only the "
                        "first N instances, as the workflow evaluates it")
    s.add_argument("--config", nargs="+", help="config file(s) for solver settings and the timeout")
    s.add_argument("--timeout", type=float, help="wall-clock seconds per instance (default: config s2.timeout_s or 60)")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.add_argument("--out", required=True, help="results Parquet (with several planners: a path holding {planner})")
    s.add_argument("--trajectories", help="trajectories Parquet (with several planners: a path holding {planner})")
    s.set_defaults(func=cmd_solve)

    s = sub.add_parser("portfolio", help="the portfolio MC's model table: each S2's train-split outcomes by difficulty")
    s.add_argument("--instances", required=True, help="the family's train instances (the bootstrap's)")
    s.add_argument("--cbf", nargs="+", help="CBF result shards on them (data/bootstrap/FAMILY/cbf/results_K.parquet)")
    s.add_argument("--mpc", nargs="+", help="MPC result shards on them (data/bootstrap/FAMILY/mpc/results_K.parquet)")
    s.add_argument("--config", nargs="+", help=CONFIG_HELP + ": the robot of YAML/JSON instance files")
    s.add_argument("--out", required=True, help="the model table Parquet (docs/data.md)")
    s.set_defaults(func=cmd_portfolio)

    s = sub.add_parser("gather", help="join evaluation shards into one file per (family, planner)")
    s.add_argument("--instances", required=True, help="the instance file the shards cover")
    s.add_argument("--results", nargs="+", required=True, help="result shards (dualmp solve --out)")
    s.add_argument("--out", required=True, help="gathered results Parquet, in instance order")
    s.add_argument("--trajectories", nargs="+", help="trajectory shards (dualmp solve --trajectories)")
    s.add_argument("--trajectories-out", help="gathered trajectories Parquet")
    s.add_argument("--first", type=_positive_int, help="the shards cover only the first N instances (dualmp solve --first)")
    s.set_defaults(func=cmd_gather)

    s = sub.add_parser("tables", help="Tables 1, 2, 3, 5, the ablation (Markdown, CSV, LaTeX) and the comparison "
                                      "with the paper")
    s.add_argument("--results-dir", default="data/results", help="holds {family}/{planner}.parquet (default data/results)")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the configuration registry")
    s.add_argument("--families", nargs="+", required=True, help="families to tabulate, in order")
    s.add_argument("--planners", nargs="+", help="a subset of the registry's configurations (default: all)")
    s.add_argument("--out", default="reports/tables", help="directory of the table files (default reports/tables)")
    s.set_defaults(func=cmd_tables)

    s = sub.add_parser("pareto", help="mean runtime against mean Q per configuration (figure and CSV)")
    s.add_argument("--results-dir", default="data/results", help="holds {family}/{planner}.parquet (default data/results)")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the configuration registry")
    s.add_argument("--families", nargs="+", required=True, help="families to average over")
    s.add_argument("--planners", nargs="+", help="a subset of the registry's configurations (default: all)")
    s.add_argument("--csv", default="reports/tables/pareto.csv", help="the plotted numbers (default reports/tables/pareto.csv)")
    s.add_argument("--figure", default="reports/figures/pareto", help="path stem: writes .png and .pdf")
    s.set_defaults(func=cmd_pareto)

    s = sub.add_parser("portfolio-bound", help="the portfolio MC against an oracle over DMP-CBF's S1 and both S2s")
    s.add_argument("--results-dir", default="data/results", help="holds {family}/{planner}.parquet (default data/results)")
    s.add_argument("--families", nargs="+", required=True, help="families, in table order")
    s.add_argument("--out", required=True, help="directory of portfolio_bound.{md,csv}")
    s.set_defaults(func=cmd_portfolio_bound)

    s = sub.add_parser("demos", help="bootstrap demonstrations from a teacher's results and trajectories")
    s.add_argument("--family", required=True, help="the family the results belong to")
    s.add_argument("--teacher", required=True, choices=["cbf", "mpc"], help="the S2 teacher that solved them")
    s.add_argument("--results", nargs="+", required=True, help="result shards of the teacher on the train split")
    s.add_argument("--trajectories", nargs="+", required=True, help="the matching trajectory shards")
    s.add_argument("--out", required=True, help="demonstrations Parquet (one row per state-control pair)")
    s.set_defaults(func=cmd_demos)

    s = sub.add_parser("train", help="train an S1 base model from bootstrap demonstrations (or fine-tune one: a DAgger round)")
    s.add_argument("--demos", required=True, nargs="+",
                   help="demonstrations Parquet (dualmp demos); several files are pooled (the generalist S1)")
    s.add_argument("--instances", required=True, nargs="+",
                   help="the instance file(s) the demonstrations and relabels were solved on")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP)
    s.add_argument("--out", required=True, help="checkpoint (.pt)")
    s.add_argument("--log-csv", help="per-epoch loss terms")
    s.add_argument("--init", help="fine-tune this checkpoint (a DAgger round; epochs and lr from s1.dagger)")
    s.add_argument("--dagger", nargs="+", help="DAgger relabel files (dualmp dagger) mixed with the demonstrations")
    s.add_argument("--section", default="s1.dagger", choices=["s1.dagger", "continual"],
                   help="with --init: the config section of the epochs, lr and replay share")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("generalise", help="the generalisation matrix: one S1 on the first "
                       "generalisation.eval_count eval instances of each family, arms NN, DMP, DMP-guard, S2")
    s.add_argument("--model", required=True, help="the S1 checkpoint (a family's base model or the generalist)")
    s.add_argument("--teacher", required=True, choices=["cbf", "mpc"], help="the teacher that trained it")
    s.add_argument("--train-family", required=True, help="what it was trained on: a family, or ALL (the generalist)")
    s.add_argument("--instances", required=True, nargs="+", help="eval instance sets, one per family evaluated")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the registry and generalisation")
    s.add_argument("--out", required=True, help="matrix rows Parquet (one row per arm and instance)")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.set_defaults(func=cmd_generalise)

    s = sub.add_parser("generalisation", help="reports/tables/generalisation.{md,csv} and its heat map")
    s.add_argument("--results", nargs="+", required=True, help="matrix rows (dualmp generalise), one file per S1")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the registry and generalisation")
    s.add_argument("--out", default="reports/tables", help="directory of generalisation.{md,csv}")
    s.add_argument("--figure", default="reports/figures/generalisation", help="path stem: writes .png and .pdf")
    s.set_defaults(func=cmd_generalisation)

    s = sub.add_parser("dagger", help="roll S1 out and relabel its rejected rollouts with the S2 teacher")
    s.add_argument("--model", required=True, help="the S1 checkpoint to roll out")
    s.add_argument("--teacher", required=True, choices=list(TEACHER_PLANNERS), help="the S2 teacher that relabels")
    s.add_argument("--instances", required=True, help="instance set Parquet")
    s.add_argument("--shard", help="k/n: every n-th instance from k")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP)
    s.add_argument("--out", required=True, help="relabel rows Parquet (demonstration columns + traj_id)")
    s.add_argument("--summary", help="one row per instance: S1 outcome and relabel counts")
    s.add_argument("--section", default="s1.dagger", choices=["s1.dagger", "continual"],
                   help="the config section of the relabel settings (and, with --block, of blocks and seed)")
    s.add_argument("--block", type=int, help="continual learning: relabel only this block (0-based) of the instances")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.set_defaults(func=cmd_dagger)

    s = sub.add_parser("probe-gather", help="continual learning: one (family, teacher)'s probe results per stage")
    s.add_argument("--family", required=True, help="the family of the probe results")
    s.add_argument("--teacher", required=True, choices=list(TEACHER_PLANNERS), help="the teacher of the S1 stages")
    s.add_argument("--stage", nargs="+", required=True, help="STAGE=FILE, e.g. Base=probe_Base.parquet, in order")
    s.add_argument("--out", required=True, help="probe Parquet (one row per stage x probe instance)")
    s.set_defaults(func=cmd_probe_gather)

    s = sub.add_parser("table4", help="Table 4 (continual learning) and its figures from probe.parquet files")
    s.add_argument("--probes", nargs="+", required=True, help="probe files (dualmp probe-gather), one per (family, teacher)")
    s.add_argument("--blocks", type=int, required=True, help="continual-learning blocks (stages Base, B0 ... B{blocks-1})")
    s.add_argument("--out", default="reports/tables", help="directory of table4.{md,csv,tex} (default reports/tables)")
    s.add_argument("--figures", default="reports/figures", help="directory of the CL figures (default reports/figures)")
    s.set_defaults(func=cmd_table4)

    s = sub.add_parser("bench", help="benchmarks (not tests): S2 solvers, S1, MC hand-over, side by side")
    s.add_argument("what", choices=["s2", "s1", "handover", "robust", "quality", "ood"], help="which benchmark")
    s.add_argument("--config", nargs="+", default=["config/config.yaml"], help=CONFIG_HELP + " (default config/config.yaml)")
    s.add_argument("--instances-dir", default="data/instances", help="holds {family}/{split}.parquet (default data/instances)")
    s.add_argument("--families", nargs="+", help="families to run (default: the config's)")
    s.add_argument("--n", type=int, default=20, help="instances per family (the split's first n)")
    s.add_argument("--scenarios", type=int, default=300, help="robust: how many tight scenarios (dualmp.tight.robust_set)")
    s.add_argument("--model", help="robust: the S1 checkpoint of NN and the DMP arms (without it: CBF and MPC only)")
    s.add_argument("--variants", nargs="+", default=BENCH_S2_VARIANTS,
                   help="s2: CBF[-barrier] and MPC[-solver] variants, e.g. CBF-superellipse MPC-ipopt; handover: JSON `dual` overrides, e.g. '{\"progress_window\": 40}'; "
                        "quality: registry names, optionally NAME+{json} with MC settings and an \"s1\" object")
    s.add_argument("--split", help="s1, s2: the split (default eval); handover, quality, ood: the split to tune on (default probe)")
    s.add_argument("--capture-radii", type=float, nargs="+", help="s1: terminal-capture radii (m) to compare")
    s.add_argument("--teachers", nargs="+", choices=["cbf", "mpc"], help="s1, ood: the teachers' models to run (default both)")
    s.add_argument("--stages", nargs="+", help="s1: model stages to compare (base, dagger1, ...; default base)")
    s.add_argument("--stage", help="handover: the S1 model stage (base, dagger1, ...; default base)")
    s.add_argument("--arm", default="DMP-MPC", help="handover: the DMP configuration")
    s.add_argument("--timeout", type=float, default=60.0, help="wall-clock seconds per instance (default 60)")
    s.add_argument("--models-dir", default="data/models", help="s1, quality, ood: the S1 models")
    s.add_argument("--demos-dir", default="data/demos", help="s1: bootstrap demonstrations")
    s.add_argument("--out", help="report (default reports/bench/{what}.md)")
    s.set_defaults(func=cmd_bench)

    def runs_args(s, many: bool = False) -> None:
        s.add_argument("--instances", required=True, nargs="+" if many else None,
                       help="eval instance set(s) Parquet" if many else "eval instance set Parquet")
        s.add_argument("--index", type=int, default=0, help="taken modulo the number of instances")
        s.add_argument("--results-dir", default="data/results", help="holds {family}/{planner}.parquet (default data/results)")
        s.add_argument("--trajectories-dir", help="default: the results dir's sibling 'trajectories'")
        s.add_argument("--planners", nargs="+", required=True, help="configurations whose trajectories are drawn")
        s.add_argument("--out", required=True, help="PNG (a PDF is written beside it)")

    s = sub.add_parser("family-figure", help="one family's instance with its planners' trajectories")
    runs_args(s)
    s.set_defaults(func=cmd_family_figure)
    s = sub.add_parser("families-figure", help="the families' instances in one grid (paper appendix figure)")
    runs_args(s, many=True)
    s.set_defaults(func=cmd_families_figure)
    s = sub.add_parser("quality-figure", help="NN, CBF, MPC on one scenario with Q and its terms (paper appendix)")
    runs_args(s)
    s.set_defaults(func=cmd_quality_figure)

    for name, func, hlp in (("charts", cmd_charts, "charts of Tables 2 and 3 (success, runtime) with CIs"),
                            ("qcomponents", cmd_qcomponents, "mean eta_path, eta_smooth, eta_clear and Q with CIs")):
        s = sub.add_parser(name, help=hlp)
        s.add_argument("--results-dir", default="data/results", help="holds {family}/{planner}.parquet (default data/results)")
        s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the configuration registry")
        s.add_argument("--families", nargs="+", required=True, help="families to tabulate, in order")
        s.add_argument("--planners", nargs="+", help="a subset of the registry's configurations (default: all)")
        s.add_argument("--out", required=True, help="charts: the PNG; qcomponents: the table directory")
        s.set_defaults(func=func)

    s = sub.add_parser("compute", help="compute table from the rules' benchmark files, with the machine")
    s.add_argument("--benchmarks", default="benchmarks", help="the rules' benchmark: directory (default benchmarks)")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP)
    s.add_argument("--planners", nargs="+", required=True, help="configurations to list, in row order")
    s.add_argument("--out", default="reports/tables", help="directory of the table files (default reports/tables)")
    s.set_defaults(func=cmd_compute)

    s = sub.add_parser("hyper", help="hyperparameter tables from the config and the S1 checkpoints")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP)
    s.add_argument("--base", required=True, help="a base S1 checkpoint")
    s.add_argument("--dagger", help="a DAgger-round checkpoint")
    s.add_argument("--continual", help="a continual-learning block checkpoint")
    s.add_argument("--out", default="reports/tables", help="directory of the table files (default reports/tables)")
    s.set_defaults(func=cmd_hyper)

    s = sub.add_parser("html-table", help="a table's Markdown file as an HTML page (for the Snakemake report)")
    s.add_argument("--md", required=True, help="a table's Markdown file")
    s.add_argument("--out", required=True, help="HTML page to write")
    s.set_defaults(func=cmd_html_table)
    return p


def _configure_logging() -> None:
    """INFO records (progress lines) to stderr, which every rule sends to its log file."""
    import logging

    root = logging.getLogger("dualmp")
    if not root.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
        root.addHandler(h)
        root.setLevel(logging.INFO)


def _user_errors() -> tuple[type[Exception], ...]:
    """The failures reported as one line (bad input, not a bug); InstanceFileError only
    if its module was loaded (importing it would pull in pandas for every command)."""
    errs: tuple[type[Exception], ...] = (CLIError, cfgmod.ConfigError, CorruptFileError)
    scenario = sys.modules.get(f"{__package__}.scenario")
    return errs + ((scenario.InstanceFileError,) if scenario else ())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging()
    try:
        args.func(args)
    except Exception as exc:
        if not isinstance(exc, _user_errors()):
            raise
        print(f"dualmp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
