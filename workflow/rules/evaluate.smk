# Stage 4: every configuration of the registry on the eval split: one job per
# (family, configuration, shard), then gathered; or, with evaluate.per_family, one
# job per family that solves every configuration in turn (the tiny config: a
# process start per configuration costs more than its solves).

PLANNERS = list(REGISTRY)
EVAL_SHARDS = int(config["evaluate"]["shards"])
EVAL_PER_FAMILY = bool(config["evaluate"].get("per_family", False))
if EVAL_PER_FAMILY and EVAL_SHARDS != 1:
    raise ValueError(f"dualmp: evaluate.per_family runs one job per family: it needs evaluate.shards: 1, "
                     f"got {EVAL_SHARDS}")


wildcard_constraints:
    planner="|".join(re.escape(p) for p in PLANNERS),


rule portfolio_model:
    # the portfolio MC's model of each S2 by difficulty: the train split's bootstrap
    # results of both teachers (no eval data), docs/dual.md
    input:
        instances="data/instances/{family}/train.parquet",
        cbf=expand("data/bootstrap/{{family}}/cbf/results_{k}.parquet", k=range(BOOT_SHARDS)),
        mpc=expand("data/bootstrap/{{family}}/mpc/results_{k}.parquet", k=range(BOOT_SHARDS)),
    output:
        "data/portfolio/{family}.parquet",
    params:
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/portfolio/{family}.log",
    shell:
        "dualmp portfolio --instances {input.instances} --cbf {input.cbf} --mpc {input.mpc} "
        "--config {params.config} --out {output} > {log} 2>&1"


if EVAL_PER_FAMILY:

    rule evaluate_family:
        input:
            instances="data/instances/{family}/eval.parquet",
            models=family_models,
            portfolio=family_portfolio,
        output:
            results=expand("data/results/{{family}}/{planner}.parquet", planner=PLANNERS),
            trajectories=expand("data/trajectories/{{family}}/{planner}.parquet", planner=PLANNERS),
        params:
            planners=" ".join(PLANNERS),
            portfolio=lambda w, input: f"--portfolio {input.portfolio[0]}" if input.portfolio else "",
            # rerun triggers: every configuration's resolved settings and eval_count, the timeout
            settings=canon({p: [REGISTRY[p].settings(), REGISTRY[p].eval_count] for p in PLANNERS}),
            timeout=config["s2"]["timeout_s"],
            config=RUN_CONFIG,
        threads: 1
        resources:
            mem_mb=solve_mem(family_kind),
            runtime=family_solve_runtime("eval"),
        conda:
            "../envs/dualmp.yaml"
        log:
            "logs/eval/{family}/all.log",
        benchmark:
            "benchmarks/eval/{family}/all.tsv"
        shell:
            "dualmp solve --instances {input.instances} --planner {params.planners} "
            "--model data/models/{wildcards.family}/{{teacher}}/{{stage}}.pt {params.portfolio} --eval-counts "
            "--config {params.config} --threads {threads} --out data/results/{wildcards.family}/{{planner}}.parquet "
            "--trajectories data/trajectories/{wildcards.family}/{{planner}}.parquet > {log} 2>&1"

else:

    localrules:
        gather_eval,

    rule evaluate_shard:
        input:
            instances="data/instances/{family}/eval.parquet",
            model=s1_model,
            portfolio=portfolio_table,
        output:
            results="data/eval/{family}/{planner}/results_{shard}.parquet",
            trajectories="data/eval/{family}/{planner}/trajectories_{shard}.parquet",
        params:
            model=lambda w, input: f"--model {input.model[0]}" if input.model else "",
            portfolio=lambda w, input: f"--portfolio {input.portfolio[0]}" if input.portfolio else "",
            nshards=EVAL_SHARDS,
            first=eval_first,  # a study's eval_count: the first N eval instances only
            # rerun triggers: this configuration's resolved settings (its registry entry
            # over the config's defaults) and the timeout
            settings=lambda w: REGISTRY[w.planner].canonical(),
            timeout=config["s2"]["timeout_s"],
            config=RUN_CONFIG,
        threads: 1
        resources:
            mem_mb=solve_mem(planner_kind),
            runtime=solve_runtime(planner_kind, "eval", EVAL_SHARDS),
        conda:
            "../envs/dualmp.yaml"
        log:
            "logs/eval/{family}/{planner}/shard_{shard}.log",
        benchmark:
            "benchmarks/eval/{family}/{planner}/shard_{shard}.tsv"
        shell:
            "dualmp solve --instances {input.instances} --planner {wildcards.planner} {params.model} {params.portfolio} "
            "--shard {wildcards.shard}/{params.nshards} {params.first} --config {params.config} --threads {threads} "
            "--out {output.results} --trajectories {output.trajectories} > {log} 2>&1"


    rule gather_eval:
        input:
            instances="data/instances/{family}/eval.parquet",
            results=expand("data/eval/{{family}}/{{planner}}/results_{k}.parquet", k=range(EVAL_SHARDS)),
            trajectories=expand("data/eval/{{family}}/{{planner}}/trajectories_{k}.parquet", k=range(EVAL_SHARDS)),
        output:
            results="data/results/{family}/{planner}.parquet",
            trajectories="data/trajectories/{family}/{planner}.parquet",
        params:
            first=eval_first,
        threads: 1
        resources:
            mem_mb=MEM_SMALL,
            runtime=MIN_RUNTIME,
        conda:
            "../envs/dualmp.yaml"
        log:
            "logs/gather/{family}/{planner}.log",
        shell:
            "dualmp gather --instances {input.instances} {params.first} --results {input.results} --out {output.results} "
            "--trajectories {input.trajectories} --trajectories-out {output.trajectories} > {log} 2>&1"


rule results:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
