# Stage 3: S1 base models, one per (family, teacher).


rule train_base:
    input:
        demos="data/demos/{family}/{teacher}.parquet",
        instances="data/instances/{family}/train.parquet",
    output:
        model="data/models/{family}/{teacher}/base.pt",
        log_csv="data/models/{family}/{teacher}/base_training.csv",
    params:
        train_cfg=canon(config["s1"]["train"]),  # rerun trigger
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_TRAIN,
        runtime=train_runtime(config["s1"]["train"].get("epochs", 35), _count("train")),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/models/{family}/{teacher}/base.log",
    benchmark:
        "benchmarks/models/{family}/{teacher}/base.tsv"
    shell:
        "dualmp train --demos {input.demos} --instances {input.instances} --config {params.config} "
        "--threads {threads} --out {output.model} --log-csv {output.log_csv} > {log} 2>&1"


rule base_models:
    input:
        expand("data/models/{family}/{teacher}/base.pt", family=FAMILIES, teacher=TEACHERS),
