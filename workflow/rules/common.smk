# Shared helpers: config-driven wildcards.  The steps read the run's merged
# config from RUN_CONFIG (config.smk): `--config {params.config}` in each rule;
# the config *values* a rule depends on are its other params (canon(...)), the
# rerun triggers, so exactly the affected jobs rerun.
import json
import re
from pathlib import Path
from types import SimpleNamespace

from dualmp.configurations import S2_PLANNERS, ConfigurationError, cold_partner, registry

FAMILIES = list(config["families"])
SPLITS = ["train", "eval", "probe"]
TEACHERS = dict(S2_PLANNERS)  # teacher wildcard -> the S2 planner that teaches (bootstrap, DAgger)
try:  # the configuration registry, resolved and checked at DAG build
    REGISTRY = registry(config)
except ConfigurationError as exc:
    raise ValueError(f"dualmp: {exc}") from None


wildcard_constraints:
    family="|".join(FAMILIES),
    split="|".join(SPLITS),


def canon(obj):
    """Canonical JSON of a config section, used as a params rerun trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def model_path(family, teacher, round_):
    """The S1 checkpoint after DAgger round `round_` (0: the bootstrap base model)."""
    stage = "base" if round_ == 0 else f"dagger{round_}"
    return f"data/models/{family}/{teacher}/{stage}.pt"


def s1_model(w):
    """The S1 checkpoint a configuration evaluates (its registry entry's teacher and stage)."""
    path = REGISTRY[w.planner].model_path(w.family)
    return [] if path is None else [path]


def portfolio_table(w):
    """The portfolio model table a configuration with a portfolio of S2s evaluates with."""
    path = REGISTRY[w.planner].portfolio_path(w.family)
    return [] if path is None else [path]


def family_models(w):
    """Every S1 checkpoint a family's configurations evaluate (evaluate.per_family)."""
    return sorted({m for p in REGISTRY for m in s1_model(SimpleNamespace(family=w.family, planner=p))})


def family_portfolio(w):
    """The family's portfolio model table, when a configuration has a portfolio (evaluate.per_family)."""
    return sorted({m for p in REGISTRY for m in portfolio_table(SimpleNamespace(family=w.family, planner=p))})


# Helpers of the stage files (kept here: `snakemake --lint` wants rules and
# functions in separate files).
def _dagger_cfg():
    """The relabel and fine-tuning settings (not `rounds`: adding a round must not redo the earlier ones)."""
    return canon({k: v for k, v in config["s1"].get("dagger", {}).items() if k != "rounds"})


def _cl_cfg():
    return canon(config["continual"])


def cl_model(family, teacher, stage):
    """The checkpoint of a continual-learning stage (Base: the bootstrap model)."""
    if stage == "Base":
        return f"data/models/{family}/{teacher}/base.pt"
    return f"data/continual/{family}/{teacher}/block{int(stage[1:])}.pt"


def family_files(fam):
    """Everything one family needs up to its results (the family_{fam} targets)."""
    return [
        *expand("data/instances/{family}/{split}.parquet", family=[fam], split=SPLITS),
        *expand("data/demos/{family}/{teacher}.parquet", family=[fam], teacher=TEACHERS),
        *expand("data/models/{family}/{teacher}/base.pt", family=[fam], teacher=TEACHERS),
        *expand("data/results/{family}/{planner}.parquet", family=[fam], planner=PLANNERS),
    ]


def index_note(index):
    """How a configured eval index maps onto this run's eval set (for the captions)."""
    n = int(config["splits"]["eval"]["count"])
    if index < n:
        return f"eval index {index}"
    return f"eval index {index} was configured, but this run has {n} eval instances: index {index} mod {n} = {index % n} is shown"


# The generalisation matrix (generalisation.smk): its families, its S1 sources
# (each family's base model and the generalist) and its instance count.
from dualmp.cross_family import GENERALIST, arms as _gen_arms, settings as _gen_settings

try:
    GEN = _gen_settings(config)
    _gen_arms(config, "mpc")  # the arms resolve (the named configurations exist, the dual one has an S2 partner)
except ConfigurationError as exc:
    raise ValueError(f"dualmp: {exc}") from None
GEN_FAMILIES = GEN["families"]
GEN_SOURCES = GEN_FAMILIES + [GENERALIST]


def gen_model(w):
    """The S1 of a matrix row: a family's base model, or the generalist."""
    if w.source == GENERALIST:
        return f"data/generalisation/models/{w.teacher}/base.pt"
    return model_path(w.source, w.teacher, 0)


def gen_settings(w):
    """Rerun trigger of a matrix row: its instance count, families and every arm's resolved settings."""
    return canon({"eval_count": GEN["eval_count"], "families": GEN_FAMILIES,
                  "arms": {a: c.settings() for a, c in _gen_arms(config, w.teacher).items()}})


def eval_first(wildcards) -> str:
    """`--first N` for a configuration evaluated on the first N eval instances (a study)."""
    n = REGISTRY[wildcards.planner].eval_count
    return f"--first {n}" if n is not None else ""
