"""`dualmp ...`: one subcommand per pipeline step, so every Snakemake rule also runs by hand."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import config as cfgmod
from .scenario import InstanceFileError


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
