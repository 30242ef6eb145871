"""What each `dualmp` subcommand reads of the config, declared once.

The CLI hands a subcommand only ``select(cfg, command, args)``: a read the
declaration lacks fails (a KeyError, or a section's defaults silently, so keep
this list exhaustive when a handler or the library under it reads more).  The
workflow's rules take the same selection, as canonical JSON, for their rerun
trigger (workflow/rules/common.smk, ``reads``): a changed value reruns the jobs
whose command reads it, and no others.

A key is a dotted path into the config.  ``{name}`` in a key is the value of the
command's option ``--name`` (a rule: the wildcard of that name), so a job reads
only its own family or split; a key whose option is not given is left out.  A
key starting with ``-`` is taken out again: ``-s1.dagger.rounds`` (adding a
DAgger round must not redo the earlier ones, and no round reads how many there
are).  ``"train --init"`` adds the keys ``train`` reads when ``--init`` is given.

No heavy imports: the CLI loads this before every subcommand, the workflow at
DAG build.
"""
from __future__ import annotations

import copy
import re
from typing import Any, Mapping

# The keys the configuration registry resolves its entries from
# (dualmp.configurations.registry: every entry over the s1 / s2 / dual defaults,
# the DAgger stages built, the S1 model variants, the ablation's names).
REGISTRY: tuple[str, ...] = ("configurations", "ablation", "s1.planner", "s1.follower", "s1.dagger.rounds",
                             "s1.variants", "s2.cbf", "s2.mpc", "dual")

# the relabel and fine-tuning settings of --section (s1.dagger or continual), not
# how many rounds there are
_SECTION = ("{section}", "-{section}.rounds")

READS: dict[str, tuple[str, ...]] = {
    # dualmp.families.generate_split; with --from: the robot only (its family and split
    # name no entry of the config)
    "instances": ("robot", "drift", "max_draws", "family_params.{family}", "splits.{split}"),
    # the registry (a registry name, or a single system NN / CBF / MPC from its section),
    # the timeout, the robot of YAML/JSON instance files
    "solve": ("robot", "s2.timeout_s", *REGISTRY),
    # every stage as NN of the registry (solve's reads)
    "continual-probe": ("robot", "s2.timeout_s", *REGISTRY),
    "portfolio": ("robot",),
    # with --eval-counts: the studies' eval_count (the registry)
    "gather": REGISTRY,
    # with --variant: that model variant's architecture overrides (dualmp.learning.variants)
    "train": ("s1.train", "s1.variants.{variant}"),
    "train --init": _SECTION,  # epochs, lr and the replay share of a fine-tuning
    # dualmp.learning.dagger: the S1 rollout's options, the teacher's settings, the
    # relabel settings (and a continual block's blocks and seed)
    "dagger": ("s2.timeout_s", "s2.{teacher}", "s1.planner", *_SECTION),
    # dualmp.cross_family: the matrix's settings (its families default to the run's) and arms
    "cross-family-solve": ("families", "generalisation", "s2.timeout_s", *REGISTRY),
    "generalisation-table": ("families", "generalisation", *REGISTRY),
    "tables": REGISTRY,
    "pareto": REGISTRY,
    "charts": REGISTRY,
    "qcomponents": REGISTRY,
    # dualmp.reports.compute.classify: which benchmark files are this run's jobs
    "compute": ("families", "s2.bootstrap_shards", "evaluate", "s1.dagger.rounds", "continual.blocks"),
    # dualmp.reports.hyper.settings_rows
    "hyper": ("splits", "robot", "s1.planner", "s1.dagger", "s2.timeout_s", "s2.bootstrap_shards", "s2.mpc.solver",
              "continual", "evaluate", "dual"),
    # dualmp.bench*: reports print the s1 and s2 sections whole
    "bench": ("families", "s1", "s2", *REGISTRY),
}

_FIELD = re.compile(r"\{(\w+)\}")


def keys(command: str, args: Mapping[str, Any] | None = None) -> tuple[list[str], list[str]]:
    """The dotted keys ``command`` reads with these option values, and those it leaves out."""
    args = dict(args or {})
    declared = list(READS[command])
    for name, extra in READS.items():
        head, _, option = name.partition(" --")
        if option and head == command and args.get(option.replace("-", "_")):
            declared += extra
    read, skip = [], []
    for key in declared:
        values = [args.get(f) for f in _FIELD.findall(key)]
        if any(v is None for v in values):
            continue
        filled = _FIELD.sub(lambda m: str(args[m.group(1)]), key)
        (skip if filled.startswith("-") else read).append(filled.lstrip("-"))
    return read, skip


def _pick(node: Any, paths: list[list[str]]) -> Any:
    """The parts of ``node`` under ``paths`` (lists of keys), in ``node``'s own order."""
    if any(not p for p in paths) or not isinstance(node, Mapping):
        return copy.deepcopy(node)
    out = {}
    for name, value in node.items():
        below = [p[1:] for p in paths if p[0] == name]
        if below:
            out[name] = _pick(value, below)
    return out


def _drop(node: dict, path: list[str]) -> None:
    """Remove ``path`` from ``node``, and the sections on it that this leaves empty."""
    head, rest = path[0], path[1:]
    if rest and isinstance(node.get(head), dict):
        _drop(node[head], rest)
        if not node[head]:
            del node[head]
    elif not rest:
        node.pop(head, None)


def select(cfg: Mapping, command: str, args: Mapping[str, Any] | None = None, without: tuple[str, ...] = ()) -> dict:
    """The merged config restricted to what ``command`` reads (``args``: its option
    values, filling the keys' ``{name}``), minus the keys ``without``."""
    read, skip = keys(command, args)
    out = _pick(cfg, [k.split(".") for k in read])
    for key in (*skip, *without):
        _drop(out, key.split("."))
    return out
