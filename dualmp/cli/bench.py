"""`dualmp bench TARGET`: the benchmarks of dualmp/bench/ (not tests), one thread."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import CONFIG_HELP, CLIError, _log, load_config


BENCH_S2_VARIANTS = ["CBF", "MPC-fatrop", "MPC-ipopt", "MPC-sqp_rti"]


# target -> (module of dualmp/bench, its run function, whether --variants' default (the S2
# solver list) stands for the target's own default, whether a ValueError or a missing
# file is the user's error, reported in one line)
TARGETS = {
    "s2": ("s2_solvers", "run_s2", False, True),
    "s1": ("s1_models", "run_s1", False, False),
    "s1-step": ("s1_step_cost", "run_s1_step", True, True),
    "handover": ("handover_sweep", "run_handover", True, False),
    "robust": ("robustness", "run_robust", False, False),
    "quality": ("quality_runtime", "run_quality", True, False),
    "ood": ("ood_threshold", "run_ood", False, True),
    "paired": ("paired_timing", "run_paired", True, True),
    "mpc-tail": ("mpc_tail", "run_mpc_tail", True, True),
    "skip": ("skip_predictor", "run_skip", True, True),
}


def cmd_bench(a: argparse.Namespace) -> None:
    import importlib

    from ..torch_setup import single_thread

    single_thread()  # benchmarks: one thread, timings comparable across runs
    cfg = load_config(a.config)
    a.out = a.out or f"reports/bench/{a.what}.md"
    module, func, own_default, user_errors = TARGETS[a.what]
    mod = importlib.import_module(f"..bench.{module}", __package__)
    if own_default and a.variants == BENCH_S2_VARIANTS:
        # the target's own default: the hand-over variants, the quality arms, every dual arm, RF
        a.variants = list(mod.DEFAULT_VARIANTS) if hasattr(mod, "DEFAULT_VARIANTS") else None
    if a.what == "robust" and a.model and not Path(a.model).exists():
        raise CLIError(f"S1 checkpoint {a.model} does not exist")
    try:
        getattr(mod, func)(a, cfg, log=_log)
    except (ValueError, FileNotFoundError) as exc:
        if not user_errors:
            raise
        raise CLIError(str(exc)) from None


def add_parsers(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("bench", help="benchmarks (not tests): S2 solvers, S1, MC hand-over, side by side")
    s.add_argument("what", choices=list(TARGETS), help="which benchmark")
    s.add_argument("--config", nargs="+", default=["config/config.yaml"], help=CONFIG_HELP + " (default config/config.yaml)")
    s.add_argument("--instances-dir", default="data/instances", help="holds {family}/{split}.parquet (default data/instances)")
    s.add_argument("--families", nargs="+", help="families to run (default: the config's)")
    s.add_argument("--n", type=int, default=20, help="instances per family (the split's first n)")
    s.add_argument("--scenarios", type=int, default=300, help="robust: how many tight scenarios (dualmp.bench.tight_scenarios.robust_set)")
    s.add_argument("--model", help="robust: the S1 checkpoint of NN and the DMP arms (without it: CBF and MPC only)")
    s.add_argument("--variants", nargs="+", default=BENCH_S2_VARIANTS,
                   help="s2: CBF[-barrier] and MPC[-solver] variants, e.g. CBF-superellipse MPC-ipopt; handover: JSON `dual` overrides, e.g. '{\"progress_window\": 40}'; "
                        "quality: registry names, optionally NAME+{json} with MC settings and an \"s1\" object; "
                        "paired: dual configurations, each timed against its S2 alone (default: every dual arm); "
                        "s1-step: S1 configurations (default RF); "
                        "mpc-tail: JSON s2.mpc overrides, each run against the config's MPC, e.g. '{\"max_iter\": 20}'")
    s.add_argument("--split", help="s1, s2: the split (default eval); handover, quality, ood, paired: the split to tune on (default probe)")
    s.add_argument("--capture-radii", type=float, nargs="+", help="s1: terminal-capture radii (m) to compare")
    s.add_argument("--teachers", nargs="+", choices=["cbf", "mpc"], help="s1, ood: the teachers' models to run (default both)")
    s.add_argument("--stages", nargs="+", help="s1: model stages to compare (base, dagger1, ...; default base)")
    s.add_argument("--stage", help="handover: the S1 model stage (base, dagger1, ...; default base)")
    s.add_argument("--arm", default="DMP-MPC", help="handover: the DMP configuration")
    s.add_argument("--timeout", type=float, default=60.0, help="wall-clock seconds per instance (default 60)")
    s.add_argument("--models-dir", default="data/models", help="s1, quality, ood: the S1 models")
    s.add_argument("--portfolio-dir", default="data/portfolio", help="handover, quality, paired, s1-step: the "
                   "portfolio model tables (a dual configuration's step model, docs/dual.md)")
    s.add_argument("--demos-dir", default="data/demos", help="s1: bootstrap demonstrations")
    s.add_argument("--fit-rows", help="skip: `bench paired` rows on the probe split, the predictor's fit")
    s.add_argument("--rows", help="skip: `bench paired` rows on the eval split, reported")
    s.add_argument("--out", help="report (default reports/bench/{what}.md)")
    s.set_defaults(func=cmd_bench)
