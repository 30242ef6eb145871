# Shared helpers: config-driven wildcards.  The steps read the run's merged
# config from RUN_CONFIG (config.smk): `--config {params.config}` in each rule;
# the config *values* a rule depends on are its other params (canon(...)), the
# rerun triggers, so exactly the affected jobs rerun.
import json
import re
from pathlib import Path

FAMILIES = list(config["families"])
SPLITS = ["train", "eval", "probe"]
TEACHERS = {"cbf": "CBF", "mpc": "MPC"}  # teacher wildcard -> S2 planner name


wildcard_constraints:
    family="|".join(FAMILIES),
    split="|".join(SPLITS),


def canon(obj):
    """Canonical JSON of a config section, used as a params rerun trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def s1_teacher(planner):
    """The teacher of the configuration's S1 policy (None for the S2-only planners)."""
    base = planner.removesuffix("-Gate")
    if base == "NN":
        return config["evaluate"]["nn_teacher"]
    return {"DMP-CBF": "cbf", "DMP-MPC": "mpc", "DMP-Warm": "mpc"}.get(base)


def model_path(family, teacher, round_):
    """The S1 checkpoint after DAgger round `round_` (0: the bootstrap base model)."""
    stage = "base" if round_ == 0 else f"dagger{round_}"
    return f"data/models/{family}/{teacher}/{stage}.pt"


def s1_model(w):
    """The S1 a configuration evaluates: the last configured DAgger round's."""
    t = s1_teacher(w.planner)
    rounds = int(config["s1"].get("dagger", {}).get("rounds", 0))
    return [] if t is None else [model_path(w.family, t, rounds)]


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
