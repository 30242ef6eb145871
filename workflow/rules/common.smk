# The names every stage file shares (included right after config.smk, so no
# stage file depends on the order of the others): the config-driven wildcard
# values, the file layout (dualmp/paths.py), and the rerun triggers.
#
# Every step reads the run's merged config (RUN_CONFIG, config.smk) through the
# `dualmp` CLI, which hands the subcommand only the keys it declares
# (dualmp/config_reads.py).  A rule's rerun trigger is that same selection
# (`reads`), so a changed value reruns exactly the jobs whose command reads it.
import json
import re
from pathlib import Path
from types import SimpleNamespace

from dualmp import paths
from dualmp.config_reads import REGISTRY as REGISTRY_KEYS, select
from dualmp.configurations import S2_PLANNERS, ConfigurationError, S1Spec, cold_partner, registry
from dualmp.cross_family import GENERALIST, arms as _gen_arms, settings as _gen_settings
from dualmp.learning.variants import variants as _variants
from dualmp.portfolio_model import PORTFOLIO_COLUMNS

DUALMP_ENV = "../envs/dualmp.yaml"  # every rule's software (`snakemake --sdm conda`), relative to this directory

FAMILIES = list(config["families"])
SPLITS = ["train", "eval", "probe"]
TEACHERS = dict(S2_PLANNERS)  # teacher wildcard -> the S2 planner that teaches (bootstrap, DAgger)
try:  # the configuration registry, resolved and checked at DAG build
    REGISTRY = registry(config)
    GEN = _gen_settings(config)  # the generalisation matrix (generalisation.smk)
    _gen_arms(config, "mpc")  # its arms resolve (the named configurations exist, the dual one has an S2 partner)
    VARIANTS = list(_variants(config))  # the S1 model variants (s1.variants)
except ValueError as exc:  # ConfigurationError is one
    raise ValueError(f"dualmp: {exc}") from None
# the (teacher, variant) pairs of the model variants the registry's configurations
# evaluate, each with the last DAgger round one of them evaluates (0: base): a variant's
# models are trained for these only, on every family, up to that round
VARIANT_MODELS = {}
for _c in REGISTRY.values():
    if isinstance(_c.s1, S1Spec) and _c.s1.variant:
        _key = (_c.s1.teacher, _c.s1.variant)
        VARIANT_MODELS[_key] = max(VARIANT_MODELS.get(_key, 0), paths.stage_round(_c.s1.stage))
PLANNERS = list(REGISTRY)  # every configuration is evaluated, in the registry's order (the tables' rows)
BOOT_SHARDS = int(config["s2"]["bootstrap_shards"])
# no more shards than eval instances (the SLURM profile's 8 meeting the tiny config's 3)
EVAL_SHARDS = max(1, min(int(config["evaluate"]["shards"]), int(config["splits"]["eval"]["count"])))
EVAL_PER_FAMILY = bool(config["evaluate"].get("per_family", False))
# one shard (the default on this machine): evaluate_shard writes the gathered files
# itself, and no gather job pays a process start per (family, configuration)
if EVAL_SHARDS == 1:
    EVAL_OUT = dict(results=paths.RESULTS, trajectories=paths.TRAJECTORIES)
    EVAL_JOB = "shard_0"
else:
    EVAL_OUT = dict(results=paths.EVAL_RESULTS, trajectories=paths.EVAL_TRAJECTORIES)
    EVAL_JOB = "shard_{shard}"


def eval_shard(w):
    """evaluate_shard's --shard option (none with one shard)."""
    return f"--shard {w.shard}/{EVAL_SHARDS}" if EVAL_SHARDS > 1 else ""

DAGGER_ROUNDS = int(config["s1"].get("dagger", {}).get("rounds", 0))
CL_BLOCKS = int(config["continual"]["blocks"])
CL_STAGES = ["Base"] + [f"B{k}" for k in range(CL_BLOCKS)]
GEN_FAMILIES = GEN["families"]
GEN_SOURCES = GEN_FAMILIES + [GENERALIST]


wildcard_constraints:
    family="|".join(FAMILIES),
    split="|".join(SPLITS),
    teacher="|".join(TEACHERS),
    planner="|".join(re.escape(p) for p in PLANNERS),
    source="|".join(GEN_SOURCES),
    variant="|".join(VARIANTS) or "(?!)",  # (?!): matches nothing, when no variant is configured
    shard=r"\d+",
    round=r"[1-9]\d*",
    block=r"\d+",
    stage=r"Base|B\d+",
    qidx=r"\d+",


def canon(obj):
    """Canonical JSON of a config section, used as a params rerun trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def reads(command, resolved=False, **args):
    """Rerun trigger of a job running `dualmp <command>`: what that command reads of
    the config (dualmp/config_reads.py), its {name} keys filled from the job's
    wildcards and from `args`, the options its shell command gives.  resolved:
    without the keys the registry resolves its configurations from; the job's
    trigger then holds the resolved settings of the configurations it builds
    (configuration_settings), so a change to one configuration reruns its jobs only."""
    without = REGISTRY_KEYS if resolved else ()
    return lambda w: canon(select(config, command, {**dict(w.items()), **args}, without))


def configuration_settings(name):
    """What `dualmp solve --planner name` builds: the registry entry's resolved settings,
    or, for a single system the registry lacks, everything `solve` reads."""
    return REGISTRY[name].canonical() if name in REGISTRY else canon(select(config, "solve"))


def model_path(family, teacher, round_, variant=None):
    """The S1 checkpoint after DAgger round `round_` (0: the bootstrap base model), of
    model variant `variant` (None: the default model)."""
    return paths.model_path(family, teacher, paths.stage(round_), variant=variant)


def variant_models(rounds):
    """The model variants' checkpoints the registry evaluates, after each DAgger round of
    `rounds` up to the last one a configuration of that variant evaluates."""
    return [model_path(f, t, r, v) for f in FAMILIES for (t, v), last in sorted(VARIANT_MODELS.items())
            for r in rounds if r <= last]


def cl_model(family, teacher, stage):
    """The checkpoint of a continual-learning stage (Base: the bootstrap model)."""
    if stage == "Base":
        return model_path(family, teacher, 0)
    return paths.fill(paths.CL_MODEL, family=family, teacher=teacher, block=int(stage[1:]))


def cl_previous(w):
    """The model continual block `w.block` starts from: the previous block's, or the bootstrap model."""
    return cl_model(w.family, w.teacher, "Base" if int(w.block) == 0 else f"B{int(w.block) - 1}")


def shards(template, n):
    """`template`'s files of shards 0 .. n-1, its other wildcards kept."""
    return expand(template, shard=range(n), allow_missing=True)


def s1_model(w):
    """The S1 checkpoint a configuration evaluates (its registry entry's teacher and stage)."""
    path = REGISTRY[w.planner].model_path(w.family)
    return [] if path is None else [path]


def portfolio_table(w):
    """The portfolio model table a dual configuration evaluates with (its step model, a
    portfolio's choice of S2 too): the train split's bootstrap solves of both S2s."""
    path = REGISTRY[w.planner].portfolio_path(w.family)
    return [] if path is None else [path]


def family_models(w):
    """Every S1 checkpoint a family's configurations evaluate (evaluate.per_family)."""
    return sorted({m for p in REGISTRY for m in s1_model(SimpleNamespace(family=w.family, planner=p))})


def family_portfolio(w):
    """The family's portfolio model table, when a configuration is dual (evaluate.per_family)."""
    return sorted({m for p in REGISTRY for m in portfolio_table(SimpleNamespace(family=w.family, planner=p))})


def results_dir(w, input):
    """The directory of the input result files ({dir}/{family}/{planner}.parquet): `--results-dir`."""
    return str(Path(input.results[0]).parents[1])


def eval_first(wildcards) -> str:
    """`--first N` for a configuration evaluated on the first N eval instances (a study)."""
    n = REGISTRY[wildcards.planner].eval_count
    return f"--first {n}" if n is not None else ""


def family_files(fam):
    """Everything one family needs up to its results (the family_{fam} targets)."""
    return [
        *expand(paths.INSTANCES, family=[fam], split=SPLITS),
        *expand(paths.DEMOS, family=[fam], teacher=TEACHERS),
        *expand(paths.MODEL, family=[fam], teacher=TEACHERS, stage=["base"]),
        *expand(paths.RESULTS, family=[fam], planner=PLANNERS),
    ]


def index_note(index):
    """How a configured eval index maps onto this run's eval set (for the captions)."""
    n = int(config["splits"]["eval"]["count"])
    if index < n:
        return f"eval index {index}"
    return f"eval index {index} was configured, but this run has {n} eval instances: index {index} mod {n} = {index % n} is shown"


def gen_model(w):
    """The S1 of a generalisation matrix row: a family's base model, or the generalist."""
    if w.source == GENERALIST:
        return paths.fill(paths.GEN_MODEL, teacher=w.teacher)
    return model_path(w.source, w.teacher, 0)


def gen_arms(w):
    """Rerun trigger of a matrix row besides reads("cross-family-solve"): every arm's resolved settings."""
    return canon({a: c.settings() for a, c in _gen_arms(config, w.teacher).items()})
