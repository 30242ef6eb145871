# The generalisation matrix (ours): each teacher's base S1 of every matrix
# family, and one generalist S1 trained on their pooled train splits, run on the first
# generalisation.eval_count eval instances of every matrix family (arms NN, DMP,
# DMP-guard and the runtime reference S2 alone, interleaved per instance in one job:
# dualmp/cross_family.py); the table and heat map (docs/results.md).


wildcard_constraints:
    source="|".join(GEN_SOURCES),


rule train_generalist:
    input:
        demos=expand("data/demos/{family}/{{teacher}}.parquet", family=GEN_FAMILIES),
        instances=expand("data/instances/{family}/train.parquet", family=GEN_FAMILIES),
    output:
        model="data/generalisation/models/{teacher}/base.pt",
        log_csv="data/generalisation/models/{teacher}/base_training.csv",
    params:
        train_cfg=canon(config["s1"]["train"]),  # rerun triggers
        families=GEN_FAMILIES,
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_TRAIN,
        runtime=generalist_runtime(config["s1"]["train"].get("epochs", 35), GEN_FAMILIES),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/generalisation/train_{teacher}.log",
    benchmark:
        "benchmarks/generalisation/train_{teacher}.tsv"
    shell:
        "dualmp train --demos {input.demos} --instances {input.instances} --config {params.config} "
        "--threads {threads} --out {output.model} --log-csv {output.log_csv} > {log} 2>&1"


rule generalise:
    input:
        model=gen_model,
        instances=expand("data/instances/{family}/eval.parquet", family=GEN_FAMILIES),
    output:
        "data/generalisation/{teacher}/{source}.parquet",
    params:
        settings=gen_settings,  # rerun triggers: the arms' resolved settings, the count, the timeout
        timeout=config["s2"]["timeout_s"],
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=solve_mem("DMP"),
        runtime=generalise_runtime(GEN_FAMILIES, int(GEN["eval_count"])),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/generalisation/{teacher}/{source}.log",
    benchmark:
        "benchmarks/generalisation/{teacher}/{source}.tsv"
    shell:
        "dualmp cross-family-solve --model {input.model} --teacher {wildcards.teacher} --train-family {wildcards.source} "
        "--instances {input.instances} --config {params.config} --threads {threads} --out {output} > {log} 2>&1"


rule generalisation:
    input:
        expand("data/generalisation/{teacher}/{source}.parquet", teacher=TEACHERS, source=GEN_SOURCES),
    output:
        "reports/tables/generalisation.md",
        "reports/tables/generalisation.csv",
        report("reports/figures/generalisation.png", caption="../report/generalisation_figure.rst",
               category="1 Main results", labels={"paper label": "(ours) generalisation matrix",
                                                  "artefact": "generalisation heat map"}),
        "reports/figures/generalisation.pdf",
    params:
        config=RUN_CONFIG,
        settings=canon(GEN),  # rerun trigger
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/generalisation.log",
    shell:
        "dualmp generalisation-table --results {input} --config {params.config} "
        "--out reports/tables --figure reports/figures/generalisation > {log} 2>&1"
