"""Solving and gathering: `solve`, `gather`, `portfolio` (the portfolio MC's model table),
`cross-family-solve` (the generalisation matrix's rows) and `continual-probe` (continual learning)."""
from __future__ import annotations

import argparse

from .common import (CONFIG_HELP, THREADS_HELP, TEACHER_PLANNERS, CLIError, _load_scenarios, _log, _positive_int,
                     _select, _write_parquet, load_config)


SINGLE_SYSTEMS = ("NN", "CBF", "MPC")  # one system with the config's defaults, when not a registry name


def _build_planner(name: str, cfg: dict, model: str | None, portfolio: str | None, reg: dict):
    """The planner named ``name`` (checked by _check_planner): a configuration of the
    config's registry ``reg``, else one of the single systems (NN, CBF, MPC) with the
    config's default settings (the bootstrap teachers and the continual-learning probes).
    Returns (planner, settings hash)."""
    from ..configurations import make_planner

    try:
        if name in reg:
            return reg[name].build(model, portfolio), reg[name].settings_hash
        return make_planner(name, cfg, model), ""
    except (ValueError, FileNotFoundError) as exc:  # ConfigurationError is a ValueError
        raise CLIError(str(exc)) from None


def _registry(cfg: dict) -> dict:
    """The config's configuration registry ({} without one), its errors one line each."""
    from ..configurations import registry

    try:
        return registry(cfg) if cfg.get("configurations") else {}
    except ValueError as exc:  # ConfigurationError is a ValueError
        raise CLIError(str(exc)) from None


def _check_planner(name: str, reg: dict) -> None:
    """A name `solve` can build: a configuration of the registry or a single system."""
    if name not in reg and name not in SINGLE_SYSTEMS:
        known = ", ".join(list(reg) or SINGLE_SYSTEMS)
        raise CLIError(f"unknown planner {name!r}: not a configuration of the registry ({known}) "
                       f"nor one of {', '.join(SINGLE_SYSTEMS)}")


def _check_step_families(planner, scenarios: list, table: str | None) -> None:
    """A dual planner's step table covers every family it is to solve (else each row would
    be an error row): the family's own portfolio table was passed."""
    models = getattr(planner, "step_models", None)
    if models is None:
        return
    missing = sorted({sc.family for sc in scenarios} - set(models))
    if missing:
        raise CLIError(f"--portfolio {table}: no train instances of family {missing[0]} "
                       f"(it has {', '.join(models) or 'none'}); pass that family's table")


def _fill(template: str | None, **fields: str) -> str | None:
    """A path template with {planner}, {model}, {teacher} or {stage} filled in (other braces kept)."""
    if template is None:
        return None
    for k, v in fields.items():
        template = template.replace("{" + k + "}", v)
    return template


def _lacking_planner(**paths) -> list[str]:
    """The options (``--name``) whose paths do not all hold {planner}: a run of several
    planners needs one file per planner.  Each value is a path, a list of them, or None."""
    out = []
    for name, v in paths.items():
        vs = [v] if isinstance(v, str) else list(v or [])
        if any("{planner}" not in p for p in vs):
            out.append("--" + name.replace("_", "-"))
    return out


def _first_n(conf, first: int | None, eval_counts: bool) -> int | None:
    """How many leading instances a configuration covers: ``--first``, and with
    ``--eval-counts`` at most a study's eval_count (None: all of them)."""
    if eval_counts and conf is not None and conf.eval_count is not None:
        return conf.eval_count if first is None else min(first, conf.eval_count)
    return first


def _model_file(template: str | None, conf) -> str | None:
    """The checkpoint of ``conf``'s S1 from a --model path or template.  {model} is the model's
    directory name (the teacher, or teacher-variant); a template of {teacher} alone names the
    default model's directory, so it cannot serve a configuration of another model variant."""
    from .. import paths

    s1 = conf.s1
    if template and s1.variant and "{teacher}" in template and "{model}" not in template:
        raise CLIError(f"--model {template}: configuration {conf.name} evaluates model variant {s1.variant}; "
                       f"use {{model}} for its directory (e.g. {paths.FAMILY_MODELS})")
    return _fill(template, model=paths.model_name(s1.teacher, s1.variant), teacher=s1.teacher, stage=s1.stage)


def cmd_solve(a: argparse.Namespace) -> None:
    """Every instance with one planner, or with several instance by instance, alternating
    which runs first (one process: the imports, the config and the instances are loaded
    once, and the planners' times are paired; each planner's rows are what a call of its
    own gives, timings aside)."""
    from ..torch_setup import set_threads

    set_threads(a.threads, load_torch=False)  # before the imports: S2-only planners never load torch
    from ..configurations import S1Spec
    from ..solve import solve_paired
    from ..userscenario import load_instances

    many = len(a.planner) > 1
    if len(set(a.planner)) < len(a.planner):
        raise CLIError(f"--planner names a planner twice: {' '.join(a.planner)}")
    if many:
        bad = _lacking_planner(out=a.out, trajectories=a.trajectories)
        if bad:
            raise CLIError(f"with several planners, {' and '.join(bad)} must hold {{planner}} "
                           f"(e.g. --out data/results/LS/{{planner}}.parquet)")
    cfg = load_config(a.config)
    timeout = a.timeout if a.timeout is not None else cfg.get("s2", {}).get("timeout_s", 60.0)
    reg = _registry(cfg)
    for name in a.planner:  # every name is known before any work
        _check_planner(name, reg)
    every = load_instances(a.instances, cfg.get("robot"))
    arms = {}
    for name in a.planner:
        conf = reg.get(name)
        model = a.model
        if conf is not None and isinstance(conf.s1, S1Spec):  # an S1 network (not the route follower)
            model = _model_file(a.model, conf)
        planner, config_hash = _build_planner(name, cfg, model, a.portfolio, reg)
        first = _first_n(conf, a.first, a.eval_counts)
        if hasattr(planner, "prepare"):
            t = planner.prepare()
            _log(f"{name}: one-off solver build {t:.2f} s (not charged to any instance)")
        scs = _select(every, a.instances, a.index, a.shard, first)
        _check_step_families(planner, scs, a.portfolio)
        arms[name] = (planner, scs, config_hash)
    # instance by instance, alternating which planner runs first (solve.solve_paired)
    for name, (results, trajs, _) in solve_paired(arms, float(timeout), log=_log).items():
        out = _fill(a.out, planner=name)
        _write_parquet(results, out)
        if a.trajectories:
            _write_parquet(trajs, _fill(a.trajectories, planner=name))
        _log(f"{name}: {int(results['success'].sum())}/{len(results)} strict successes -> {out}")


def cmd_portfolio(a: argparse.Namespace) -> None:
    """The portfolio MC's model table: train-split features and each solver's outcome."""
    import pandas as pd

    from ..portfolio_model import fit_table
    from ..scenario import read_instances, read_table

    cfg = load_config(a.config)
    scenarios = _load_scenarios(a.instances, None, None, cfg.get("robot"))
    if any(sc.split != "train" for sc in scenarios):
        raise CLIError(f"{a.instances}: the portfolio model is fitted on the train split only")
    results = {}
    for solver, paths in (("cbf", a.cbf), ("mpc", a.mpc)):
        if paths:
            results[solver] = pd.concat([read_table(p, ("instance_id", "success", "runtime_ms", "steps"), "result")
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
    """Concatenate shards in instance order; every instance exactly once.  With several
    planners (one paired evaluation's shards) each planner's, its paths holding {planner}."""
    import pandas as pd

    from ..scenario import read_instances, read_table
    from ..solve import unshard

    if a.planner:
        bad = _lacking_planner(results=a.results, out=a.out, trajectories=a.trajectories,
                               trajectories_out=a.trajectories_out)
        if bad:
            raise CLIError(f"with --planner, {' and '.join(bad)} must hold {{planner}}")
    reg = _registry(load_config(a.config)) if a.eval_counts else {}
    every = [s.instance_id for s in read_instances(a.instances)]
    for name in a.planner or [None]:
        fill = (lambda p: p) if name is None else (lambda p, name=name: _fill(p, planner=name))
        ids = every[:_first_n(reg.get(name), a.first, a.eval_counts)]  # [:None] is all of them
        for inputs, out, what in ((a.results, a.out, "result"), (a.trajectories, a.trajectories_out, "trajectory")):
            if not inputs:
                continue
            df = pd.concat([read_table(fill(p), ("instance_id", "planner"), what) for p in inputs], ignore_index=True)
            try:
                df = unshard(df, ids, what, a.instances)
            except ValueError as exc:
                raise CLIError(str(exc)) from None
            _write_parquet(df, fill(out))
            _log(f"gathered {len(df)} {what} rows -> {fill(out)}")


def cmd_cross_family_solve(a: argparse.Namespace) -> None:
    from ..torch_setup import set_threads

    set_threads(a.threads, load_torch=False)  # S1 runs on the numpy forward pass: no torch import
    from ..configurations import ConfigurationError
    from ..cross_family import settings, solve_matrix_row
    from ..scenario import read_instances

    cfg = load_config(a.config)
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
        rows = solve_matrix_row(cfg, a.teacher, a.train_family, a.model, a.portfolio, scenarios, timeout, log=_log)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(str(exc)) from None
    _write_parquet(rows, a.out)
    _log(f"cross-family-solve {a.teacher}/{a.train_family}: {len(rows)} rows over {', '.join(scenarios)} -> {a.out}")


def _stage_specs(specs: list[str]) -> dict[str, str]:
    """STAGE=FILE arguments, in order."""
    files = {}
    for spec in specs:
        stage, sep, path = spec.partition("=")
        if not sep or not stage or not path:
            raise CLIError(f"--stage wants STAGE=FILE, got {spec!r}")
        if stage in files:
            raise CLIError(f"--stage names stage {stage} twice")
        files[stage] = path
    return files


def cmd_continual_probe(a: argparse.Namespace) -> None:
    """Every continual-learning stage's S1 on the probe split, in one process: each stage
    as NN of the registry with that stage's checkpoint (the rows `dualmp solve --planner NN
    --model` gives), its results to --results with {stage} filled, and all stages stacked
    into probe.parquet (docs/data.md)."""
    from ..torch_setup import set_threads

    set_threads(a.threads, load_torch=False)
    from ..reports.continual import probe_frame
    from ..solve import solve_batch
    from ..userscenario import load_instances

    models = _stage_specs(a.stage)
    if "{stage}" not in a.results:
        raise CLIError(f"--results {a.results} must hold {{stage}} (one file per stage)")
    cfg = load_config(a.config)
    timeout = float(cfg.get("s2", {}).get("timeout_s", 60.0))
    reg = _registry(cfg)
    scenarios = load_instances(a.instances, cfg.get("robot"))
    # every checkpoint loads before any solving
    planners = {stage: _build_planner("NN", cfg, model, None, reg) for stage, model in models.items()}
    files = {}
    for stage, (planner, config_hash) in planners.items():
        results, _, _ = solve_batch(planner, scenarios, timeout, "NN", log=_log, config_hash=config_hash)
        files[stage] = _fill(a.results, stage=stage)
        _write_parquet(results, files[stage])
        _log(f"{stage}: {int(results['success'].sum())}/{len(results)} strict successes -> {files[stage]}")
    try:
        df = probe_frame(files, a.family, a.teacher)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    _write_parquet(df, a.out)
    _log(f"probe {a.family}/{a.teacher}: {len(files)} stages x {len(scenarios)} instances -> {a.out}")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("solve", help="plan every instance of a file with one planner, or with several in turn "
                                     "(one result row per instance and planner)")
    s.add_argument("--instances", required=True, help="a Parquet instance set or a YAML/JSON scenario file")
    s.add_argument("--planner", required=True, nargs="+",
                   help="a configuration of the config's registry (NN, DMP-MPC, DMP-MPC-paper, ...), or one of "
                        "NN / CBF / MPC alone with the config's default settings; several: each in turn, in "
                        "one process (then --out and --trajectories hold {planner})")
    s.add_argument("--model", help="the configuration's S1 checkpoint (NN and DMP-*); may hold {model} (the "
                                   "teacher, or teacher-variant for a model variant), {teacher} and {stage}, "
                                   "filled from each configuration (data/models/LS/{model}/{stage}.pt)")
    s.add_argument("--portfolio", help="the portfolio model table of the instances' family (dualmp portfolio; "
                                       "data/portfolio/FAMILY.parquet): every dual configuration's step model, "
                                       "fitted on the train split, and a portfolio's choice between its S2s")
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
    s.add_argument("--planner", nargs="+", help="several planners' shards of one paired evaluation (dualmp solve "
                                                "--planner A B ...): every path holds {planner}")
    s.add_argument("--eval-counts", action="store_true",
                   help="a configuration with an eval_count N in the registry (a study) covers only the first N "
                        "instances, as dualmp solve --eval-counts solved it")
    s.add_argument("--config", nargs="+", help=CONFIG_HELP + ": the registry, for --eval-counts")
    s.set_defaults(func=cmd_gather)

    s = sub.add_parser("cross-family-solve", help="the generalisation matrix: one S1 on the first "
                       "generalisation.eval_count eval instances of each family, arms NN, DMP, DMP-guard, S2")
    s.add_argument("--model", required=True, help="the S1 checkpoint (a family's base model or the generalist)")
    s.add_argument("--teacher", required=True, choices=["cbf", "mpc"], help="the teacher that trained it")
    s.add_argument("--train-family", required=True, help="what it was trained on: a family, or ALL (the generalist)")
    s.add_argument("--instances", required=True, nargs="+", help="eval instance sets, one per family evaluated")
    s.add_argument("--portfolio", required=True, nargs="+", help="the portfolio model tables of those families "
                                                                "(the dual arms' step models, docs/dual.md)")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the registry and generalisation")
    s.add_argument("--out", required=True, help="matrix rows Parquet (one row per arm and instance)")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.set_defaults(func=cmd_cross_family_solve)

    s = sub.add_parser("continual-probe", help="continual learning: every stage's S1 of one (family, teacher) "
                                               "on the probe split, and the stages stacked")
    s.add_argument("--instances", required=True, help="the probe split's instances")
    s.add_argument("--family", required=True, help="the family of the probe instances")
    s.add_argument("--teacher", required=True, choices=list(TEACHER_PLANNERS), help="the teacher of the S1 stages")
    s.add_argument("--stage", nargs="+", required=True, help="STAGE=CHECKPOINT, e.g. Base=base.pt B0=block0.pt, in order")
    s.add_argument("--config", nargs="+", required=True, help=CONFIG_HELP + ": the timeout and NN of the registry")
    s.add_argument("--results", required=True, help="each stage's results Parquet, with {stage} (probe_{stage}.parquet)")
    s.add_argument("--out", required=True, help="probe Parquet (one row per stage x probe instance)")
    s.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    s.set_defaults(func=cmd_continual_probe)
