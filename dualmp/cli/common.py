"""What every subcommand shares: the one-line user error, the log line, config loading
(``load_config``, the one place a subcommand reads its config files), instance selection and
the atomic Parquet write."""
from __future__ import annotations

import argparse
import sys

from .. import config as cfgmod

CONFIG_HELP = "config file(s) (YAML or JSON), later ones overlay earlier ones"
THREADS_HELP = "torch and BLAS threads (default: $OMP_NUM_THREADS, which Snakemake sets to the job's threads, else 1)"
TEACHER_PLANNERS = {"cbf": "CBF", "mpc": "MPC"}


class CLIError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def load_config(paths: list[str] | dict | None) -> dict:
    """The merged config of ``paths`` (later files overlay earlier ones), {} when none is given:
    every subcommand reads its config through here.  A dict is the selection ``main`` made
    already (what the subcommand declares in dualmp/config_reads.py) and is returned as it is."""
    if isinstance(paths, dict):
        return paths
    return cfgmod.load(paths) if paths else {}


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
    from ..userscenario import load_instances

    # a Parquet instance set, or a YAML/JSON scenario file
    return _select(load_instances(path, robot), path, index, shard_spec, first)


def _select(scenarios: list, path: str, index: int | None, shard_spec: str | None, first: int | None = None):
    """The instances one solve covers: the first N (a study, before sharding: shards split
    those), then one index or every n-th from k."""
    from ..solve import shard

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
    from ..io import write_parquet

    write_parquet(df, path)
