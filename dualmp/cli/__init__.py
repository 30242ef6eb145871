"""`dualmp ...`: one subcommand per pipeline step, so every Snakemake rule also runs by hand."""
from __future__ import annotations

import argparse
import sys

from .. import __version__
from .. import config as cfgmod
from ..io import CorruptFileError
from . import bench, figures, instances, reports, solve, train
from ..config_reads import select
from .common import CLIError, load_config

# Heavy libraries (pandas, torch, CasADi, matplotlib) are imported inside the
# subcommands that need them: each Snakemake job is one CLI call, so start-up
# time is paid once per job.

SUBCOMMANDS = (instances, solve, train, reports, figures, bench)  # the modules, in the order of `dualmp --help`


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dualmp", description=__doc__)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.add_parsers(sub)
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
    scenario = sys.modules.get("dualmp.scenario")
    return errs + ((scenario.InstanceFileError,) if scenario else ())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging()
    try:
        if getattr(args, "config", None):  # the subcommand sees only what it declares (dualmp/config_reads.py)
            args.config = select(load_config(args.config), args.command, vars(args))
        args.func(args)
    except Exception as exc:
        if not isinstance(exc, _user_errors()):
            raise
        print(f"dualmp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0
