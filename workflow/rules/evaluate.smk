# Stage 4: every configuration of the registry on the eval split.  With
# evaluate.per_family (the default), one job per (family, shard) solves every
# configuration instance by instance, alternating which runs first, so each dual
# arm's time is paired with its S2's in one process; else one job per (family,
# configuration, shard).  With several shards, gather_family joins a family's shards
# (every configuration's, in one process), gather_eval one configuration's.


rule portfolio_model:
    # each S2's outcome, time and steps by difficulty: the train split's bootstrap
    # results of both teachers (no eval data); every dual configuration's step model
    # and the portfolio MC's choice of S2 (docs/dual.md)
    input:
        instances=paths.fill(paths.INSTANCES, split="train"),
        cbf=shards(paths.fill(paths.BOOT_RESULTS, teacher="cbf"), BOOT_SHARDS),
        mpc=shards(paths.fill(paths.BOOT_RESULTS, teacher="mpc"), BOOT_SHARDS),
    output:
        paths.PORTFOLIO,
    params:
        config=RUN_CONFIG,
        reads=reads("portfolio"),  # rerun triggers: what the command reads, and the table's columns
        columns=" ".join(PORTFOLIO_COLUMNS),
    resources:
        **SMALL_JOB,
    conda:
        DUALMP_ENV
    log:
        "logs/portfolio/{family}.log",
    shell:
        "dualmp portfolio --instances {input.instances} --cbf {input.cbf} --mpc {input.mpc} "
        "--config {params.config} --out {output} > {log} 2>&1"


if EVAL_PER_FAMILY:

    rule evaluate_family:
        # paired timing: every configuration on the same instances in one process
        # (solve.solve_paired); a changed configuration reruns the family's evaluation
        input:
            instances=paths.fill(paths.INSTANCES, split="eval"),
            models=family_models,
            portfolio=family_portfolio,
        output:
            results=expand(EVAL_OUT["results"], planner=PLANNERS, allow_missing=True),
            trajectories=expand(EVAL_OUT["trajectories"], planner=PLANNERS, allow_missing=True),
        params:
            planners=" ".join(PLANNERS),
            # the CLI fills {model}, {stage} and {planner} per configuration
            model=lambda w: paths.fill(paths.FAMILY_MODELS, family=w.family),
            portfolio=lambda w, input: f"--portfolio {input.portfolio[0]}" if input.portfolio else "",
            shard=eval_shard,
            out=lambda w: paths.fill(EVAL_OUT["results"], **dict(w.items())),
            trajectories=lambda w: paths.fill(EVAL_OUT["trajectories"], **dict(w.items())),
            config=RUN_CONFIG,
            # rerun triggers: the timeout, every configuration's resolved settings and eval_count
            reads=reads("solve", resolved=True),
            settings=canon({p: [REGISTRY[p].settings(), REGISTRY[p].eval_count] for p in PLANNERS}),
        resources:
            mem_mb=solve_mem(family_kind),
            runtime=family_solve_runtime("eval", EVAL_SHARDS),
        conda:
            DUALMP_ENV
        log:
            f"logs/eval/{{family}}/all/{EVAL_JOB}.log",
        benchmark:
            f"benchmarks/eval/{{family}}/all/{EVAL_JOB}.tsv"
        shell:
            "dualmp solve --instances {input.instances} --planner {params.planners} --model {params.model:q} "
            "{params.portfolio} {params.shard} --eval-counts --config {params.config} --threads {threads} "
            "--out {params.out:q} --trajectories {params.trajectories:q} > {log} 2>&1"

else:

    rule evaluate_shard:
        input:
            instances=paths.fill(paths.INSTANCES, split="eval"),
            model=s1_model,
            portfolio=portfolio_table,
        output:
            **EVAL_OUT,
        params:
            model=lambda w, input: f"--model {input.model[0]}" if input.model else "",
            portfolio=lambda w, input: f"--portfolio {input.portfolio[0]}" if input.portfolio else "",
            shard=eval_shard,
            first=eval_first,  # a study's eval_count: the first N eval instances only
            config=RUN_CONFIG,
            # rerun triggers: the timeout, and this configuration's resolved settings
            # (its registry entry over the config's defaults)
            reads=reads("solve", resolved=True),
            settings=lambda w: configuration_settings(w.planner),
        resources:
            mem_mb=solve_mem(planner_kind),
            runtime=solve_runtime(planner_kind, "eval", EVAL_SHARDS),
        conda:
            DUALMP_ENV
        log:
            f"logs/eval/{{family}}/{{planner}}/{EVAL_JOB}.log",
        benchmark:
            f"benchmarks/eval/{{family}}/{{planner}}/{EVAL_JOB}.tsv"
        shell:
            "dualmp solve --instances {input.instances} --planner {wildcards.planner} {params.model} {params.portfolio} "
            "{params.shard} {params.first} --config {params.config} --threads {threads} "
            "--out {output.results} --trajectories {output.trajectories} > {log} 2>&1"

if EVAL_SHARDS > 1 and EVAL_PER_FAMILY:

    localrules:
        gather_family,

    rule gather_family:
        # every configuration's shards of a family's paired evaluation, joined in one process
        input:
            instances=paths.fill(paths.INSTANCES, split="eval"),
            results=expand(paths.EVAL_RESULTS, planner=PLANNERS, shard=range(EVAL_SHARDS), allow_missing=True),
            trajectories=expand(paths.EVAL_TRAJECTORIES, planner=PLANNERS, shard=range(EVAL_SHARDS), allow_missing=True),
        output:
            results=expand(paths.RESULTS, planner=PLANNERS, allow_missing=True),
            trajectories=expand(paths.TRAJECTORIES, planner=PLANNERS, allow_missing=True),
        params:
            planners=" ".join(PLANNERS),
            # the CLI fills {planner} per configuration
            results=lambda w: " ".join(f"'{p}'" for p in shards(paths.fill(paths.EVAL_RESULTS, family=w.family), EVAL_SHARDS)),
            trajectories=lambda w: " ".join(
                f"'{p}'" for p in shards(paths.fill(paths.EVAL_TRAJECTORIES, family=w.family), EVAL_SHARDS)),
            out=lambda w: paths.fill(paths.RESULTS, family=w.family),
            trajectories_out=lambda w: paths.fill(paths.TRAJECTORIES, family=w.family),
            config=RUN_CONFIG,
            # rerun triggers: what the command reads besides the registry, and the studies' eval_count
            reads=reads("gather", resolved=True),
            counts=canon({p: REGISTRY[p].eval_count for p in PLANNERS}),
        resources:
            **SMALL_JOB,
        conda:
            DUALMP_ENV
        log:
            "logs/gather/{family}/all.log",
        shell:
            "dualmp gather --instances {input.instances} --planner {params.planners} --eval-counts "
            "--config {params.config} --results {params.results} --out {params.out:q} "
            "--trajectories {params.trajectories} --trajectories-out {params.trajectories_out:q} > {log} 2>&1"

elif EVAL_SHARDS > 1:

    localrules:
        gather_eval,

    rule gather_eval:
        input:
            instances=paths.fill(paths.INSTANCES, split="eval"),
            results=shards(paths.EVAL_RESULTS, EVAL_SHARDS),
            trajectories=shards(paths.EVAL_TRAJECTORIES, EVAL_SHARDS),
        output:
            results=paths.RESULTS,
            trajectories=paths.TRAJECTORIES,
        params:
            first=eval_first,
        resources:
            **SMALL_JOB,
        conda:
            DUALMP_ENV
        log:
            "logs/gather/{family}/{planner}.log",
        shell:
            "dualmp gather --instances {input.instances} {params.first} --results {input.results} --out {output.results} "
            "--trajectories {input.trajectories} --trajectories-out {output.trajectories} > {log} 2>&1"


rule results:
    input:
        expand(paths.RESULTS, family=FAMILIES, planner=PLANNERS),
