# Threads, memory and runtime of every rule, sized from the `benchmark:` files
# (benchmarks/**.tsv) of the medium run (config/medium.yaml: 100 train and 100
# eval instances per family) and of the tiny config, on a 2-core machine with
# one thread per job, and scaled by the size of each job (instances per shard,
# epochs x rows).  A cluster queues on these; locally `--cores` and
# `--resources mem_mb=...` cap them.  Retries (profiles/slurm) double the
# runtime per attempt, for a node that was slower than ours.
#
# threads: every step is one thread, Snakemake's default (no rule sets any).
# The S2 solvers are single-threaded, the S1 network is small (a second thread
# gains little), and one thread keeps training bit-reproducible.  `--set-threads train_base=4` (or a profile's
# set-threads) gives a rule more; the CLI follows {threads} (torch and BLAS).
import math
from types import SimpleNamespace

# Measured seconds per instance of one step, one thread, timings from the
# benchmark files (max over families except LSM, whose slalom runs are ~6x
# longer: LSM_FACTOR), rounded up.
SOLVE_S = {"CBF": 0.12, "MPC": 0.35, "NN": 0.06, "DMP": 0.35}
RELABEL_S = 0.6          # S1 rollout + S2 relabels from `states` states (dagger, continual)
INSTANCE_S = 0.03        # drawing one layout (rejections included)
TRAIN_S = 0.02           # one epoch over one train instance's demonstration rows
LSM_FACTOR = 6.0
STARTUP_S = 8.0          # Python + pandas/torch/CasADi imports, the MPC build (no JIT)
JIT_S = 40.0             # MPC with jit: gcc compiles the NLP once per job (cached afterwards)
MARGIN = 3.0             # measured time x MARGIN: a loaded or slower node still fits
MIN_RUNTIME = 5          # minutes; below this a cluster's queueing dominates anyway

# Peak RSS (benchmarks' max_rss, MB) rounded up with headroom.
MEM_SOLVE = 1000         # solve / dagger: ~350 MB, 855 MB while gcc compiles the MPC NLP
MEM_JIT = 1500
MEM_TRAIN = 2000         # ~460 MB at 100 train instances; LSM's 40k-row sets more
MEM_SMALL = 500          # gather, demos, tables, figures: < 300 MB
SMALL_JOB = {"mem_mb": MEM_SMALL, "runtime": MIN_RUNTIME}  # the resources of every small rule


def _factor(family):
    return LSM_FACTOR if family == "LSM" else 1.0


def _count(split):
    return int(config["splits"][split]["count"])


def _per_shard(split, shards):
    return math.ceil(_count(split) / max(int(shards), 1))


def _jit():
    return bool(config["s2"]["mpc"].get("jit", True))


def _startup(uses_mpc):
    return STARTUP_S + (JIT_S if uses_mpc and _jit() else 0.0)


def runtime_min(seconds, attempt):
    """Minutes to request: measured seconds x MARGIN, doubled per retry."""
    return max(MIN_RUNTIME, math.ceil(MARGIN * seconds * 2 ** (attempt - 1) / 60))


def timeouts_s(n):
    """Room for a few instances to hit the S2 wall-clock limit (plus its 5 s backstop)."""
    return min(n, 3) * (float(config["s2"]["timeout_s"]) + 5.0)


def solve_runtime(kind, split, shards):
    """Runtime of a solve job on a shard of `split`: `kind` a key of SOLVE_S or a
    function of the wildcards giving one."""
    n = _per_shard(split, shards)

    def runtime(wildcards, attempt):
        k = kind(wildcards) if callable(kind) else kind
        uses_mpc = k in ("MPC", "DMP")
        s = _startup(uses_mpc) + n * SOLVE_S[k] * _factor(wildcards.family)
        if k != "NN":
            s += timeouts_s(n)
        return runtime_min(s, attempt)

    return runtime


def _registry_kinds():
    """SOLVE_S's key of every configuration of the registry, in its order."""
    return [planner_kind(SimpleNamespace(planner=p)) for p in REGISTRY]


def family_solve_runtime(split, shards):
    """One job solving every configuration of the registry on a shard of a family's
    split (evaluate.per_family): one start-up, then each configuration's solves (a
    study's on its first eval_count instances only)."""

    def runtime(wildcards, attempt):
        n, kinds = _per_shard(split, shards), _registry_kinds()
        s = _startup(any(k in ("MPC", "DMP") for k in kinds))
        for k, conf in zip(kinds, REGISTRY.values()):
            first = conf.eval_count
            m = n if first is None else min(n, math.ceil(first / max(int(shards), 1)))
            s += m * SOLVE_S[k] * _factor(wildcards.family) + (timeouts_s(m) if k != "NN" else 0)
        return runtime_min(s, attempt)

    return runtime


def family_kind(wildcards):
    """solve_mem's kind of a family's evaluation job: MPC's memory when any configuration builds one."""
    return "MPC" if set(_registry_kinds()) & {"MPC", "DMP"} else "CBF"


def relabel_runtime(n):
    """DAgger / continual relabelling of n instances."""

    def runtime(wildcards, attempt):
        s = _startup(wildcards.teacher == "mpc") + n * RELABEL_S * _factor(wildcards.family) + timeouts_s(n)
        return runtime_min(s, attempt)

    return runtime


def train_runtime(epochs, instances):
    """Training: epochs x instances whose demonstrations (and relabels) are in the set."""

    def runtime(wildcards, attempt):
        s = STARTUP_S + int(epochs) * instances * TRAIN_S * _factor(wildcards.family)
        return runtime_min(s, attempt)

    return runtime


def solve_mem(kind):
    """Memory of a solve job; `kind` as in solve_runtime."""

    def mem(wildcards):
        k = kind(wildcards) if callable(kind) else kind
        return MEM_JIT if k in ("MPC", "DMP") and _jit() else MEM_SOLVE

    return mem


def teacher_kind(wildcards):
    return {"cbf": "CBF", "mpc": "MPC"}[wildcards.teacher]


def planner_kind(wildcards):
    """SOLVE_S's key of a configuration: DMP for a dual process, else its one system."""
    c = REGISTRY[wildcards.planner]
    if c.kind == "dual":
        return "DMP"
    return "NN" if c.kind == "S1" else c.s2.name


def generalist_runtime(epochs, families):
    """The generalist S1: epochs x the train instances of every family it pools."""

    def runtime(wildcards, attempt):
        n = sum(_count("train") * _factor(f) for f in families)
        return runtime_min(STARTUP_S + int(epochs) * n * TRAIN_S, attempt)

    return runtime


def generalise_runtime(families, n):
    """A matrix row: four arms (NN, DMP, DMP-guard, S2 alone) on n eval instances of every family."""

    def runtime(wildcards, attempt):
        per = sum((SOLVE_S["NN"] + 2 * SOLVE_S["DMP"] + SOLVE_S["MPC"]) * _factor(f) for f in families)
        s = _startup(True) + n * per + timeouts_s(n * len(families))
        return runtime_min(s, attempt)

    return runtime


# The small jobs (seconds each: joining shards, tables, pictures) run in the
# main Snakemake process's machine; a cluster never queues them (gather_family and
# gather_eval: evaluate.smk, which defines them only for sharded evaluation).
localrules:
    demos,
    portfolio_model,
    table4,
    tables,
    families_figure,
    quality_visuals,
    charts,
    qcomponents,
    hyper_tables,
    compute_table,
    pareto,
    generalisation,
