"""`dualmp instances`: one (family, split) instance set, or the user's own scenario files."""
from __future__ import annotations

import argparse
import time

from .common import CONFIG_HELP, CLIError, _log, load_config


def cmd_instances(a: argparse.Namespace) -> None:
    from ..families import generate_split
    from ..scenario import write_instances

    if a.from_files:
        return instances_from_files(a)
    if not (a.family and a.split and a.config):
        raise CLIError("instances needs --family, --split and --config (or --from FILE ... for your own scenarios)")
    cfg = load_config(a.config)
    if a.family not in cfg["family_params"]:
        raise CLIError(f"family {a.family!r} has no entry under family_params")
    if a.split not in cfg["splits"]:
        raise CLIError(f"split {a.split!r} has no entry under splits")
    t0 = time.perf_counter()
    scenarios = generate_split(a.family, a.split, cfg)
    write_instances(scenarios, a.out)
    rejected = sum(s.draws - 1 for s in scenarios)
    _log(f"{a.family}/{a.split}: {len(scenarios)} instances, {rejected} rejected draws, "
         f"{time.perf_counter() - t0:.1f} s -> {a.out}")


def instances_from_files(a: argparse.Namespace) -> None:
    """Hand-written scenario files -> one instance set (dualmp/userscenario.py)."""
    from ..scenario import write_instances
    from ..userscenario import instances_from_files as convert

    robot = load_config(a.config).get("robot")
    scenarios = convert(a.from_files, robot, a.family or "custom", a.split or "eval")
    write_instances(scenarios, a.out)
    _log(f"{len(scenarios)} scenarios from {len(a.from_files)} file(s) -> {a.out}")


def add_parsers(sub: argparse._SubParsersAction) -> None:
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
