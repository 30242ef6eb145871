# Stage 3b (ours, docs/deviations.md): DAgger rounds on the train split. Round r
# rolls out the model of round r-1 (round 0: base.pt), relabels the rejected
# rollouts with the teacher, and fine-tunes on the bootstrap demonstrations
# plus every round's relabels. s1.dagger.rounds = 0 keeps the paper's
# bootstrap-only S1.

DAGGER_ROUNDS = int(config["s1"].get("dagger", {}).get("rounds", 0))


wildcard_constraints:
    round=r"[1-9]\d*",


rule dagger_relabel:
    input:
        model=lambda w: model_path(w.family, w.teacher, int(w.round) - 1),
        instances="data/instances/{family}/train.parquet",
    output:
        rows="data/dagger/{family}/{teacher}/round{round}.parquet",
        summary="data/dagger/{family}/{teacher}/round{round}_summary.parquet",
    params:
        # rerun triggers: the relabel settings, the teacher's, the S1 run-time options
        dagger_cfg=_dagger_cfg(),
        solver_cfg=lambda w: canon(config["s2"][w.teacher]),
        s1_cfg=canon(config["s1"].get("planner", {})),
        timeout=config["s2"]["timeout_s"],
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=solve_mem(teacher_kind),
        runtime=relabel_runtime(_count("train")),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/dagger/{family}/{teacher}/round{round}.log",
    benchmark:
        "benchmarks/dagger/{family}/{teacher}/round{round}.tsv"
    shell:
        "dualmp dagger --model {input.model} --teacher {wildcards.teacher} --instances {input.instances} "
        "--config {params.config} --threads {threads} --out {output.rows} --summary {output.summary} > {log} 2>&1"


rule dagger_train:
    input:
        init=lambda w: model_path(w.family, w.teacher, int(w.round) - 1),
        demos="data/demos/{family}/{teacher}.parquet",
        instances="data/instances/{family}/train.parquet",
        dagger=lambda w: [f"data/dagger/{w.family}/{w.teacher}/round{k}.parquet" for k in range(1, int(w.round) + 1)],
    output:
        model="data/models/{family}/{teacher}/dagger{round}.pt",
        log_csv="data/models/{family}/{teacher}/dagger{round}_training.csv",
    params:
        train_cfg=canon(config["s1"]["train"]),  # rerun triggers
        dagger_cfg=_dagger_cfg(),
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_TRAIN,
        # bootstrap rows plus every round's relabels: up to (1 + rounds) x the train set
        runtime=train_runtime(config["s1"].get("dagger", {}).get("epochs", 12), (1 + DAGGER_ROUNDS) * _count("train")),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/models/{family}/{teacher}/dagger{round}.log",
    benchmark:
        "benchmarks/models/{family}/{teacher}/dagger{round}.tsv"
    shell:
        "dualmp train --demos {input.demos} --instances {input.instances} --config {params.config} "
        "--threads {threads} --init {input.init} --dagger {input.dagger} --out {output.model} --log-csv {output.log_csv} > {log} 2>&1"


rule s1_models:
    input:
        expand("data/models/{family}/{teacher}/{stage}.pt", family=FAMILIES, teacher=TEACHERS,
               stage=["base"] + [f"dagger{k}" for k in range(1, DAGGER_ROUNDS + 1)]),
