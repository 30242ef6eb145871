# Stage 3: S1 base models, one per (family, teacher).


rule train_base:
    input:
        demos=paths.DEMOS,
        instances=paths.fill(paths.INSTANCES, split="train"),
    output:
        model=paths.fill(paths.MODEL, stage="base"),
        log_csv=paths.fill(paths.TRAINING_LOG, stage="base"),
    params:
        config=RUN_CONFIG,
        reads=reads("train"),  # rerun trigger
    resources:
        mem_mb=MEM_TRAIN,
        runtime=train_runtime(config["s1"]["train"].get("epochs", 35), _count("train")),
    conda:
        DUALMP_ENV
    log:
        "logs/models/{family}/{teacher}/base.log",
    benchmark:
        "benchmarks/models/{family}/{teacher}/base.tsv"
    shell:
        "dualmp train --demos {input.demos} --instances {input.instances} --config {params.config} "
        "--threads {threads} --out {output.model} --log-csv {output.log_csv} > {log} 2>&1"


rule base_models:
    input:
        expand(paths.MODEL, family=FAMILIES, teacher=TEACHERS, stage=["base"]),
