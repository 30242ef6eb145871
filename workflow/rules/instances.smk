# Stage 1: the instance sets, one Parquet file per (family, split).


rule instance_set:
    output:
        paths.INSTANCES,
    params:
        config=RUN_CONFIG,  # the file the CLI reads (not a rerun trigger, config.smk)
        reads=reads("instances"),  # rerun trigger: this family's parameters, this split's count and seed
    resources:
        mem_mb=MEM_SMALL,
        runtime=lambda w, attempt: runtime_min(STARTUP_S + _count(w.split) * INSTANCE_S * _factor(w.family), attempt),
    conda:
        DUALMP_ENV
    log:
        "logs/instances/{family}/{split}.log",
    benchmark:
        "benchmarks/instances/{family}/{split}.tsv"
    shell:
        "dualmp instances --family {wildcards.family} --split {wildcards.split} "
        "--config {params.config} --out {output} > {log} 2>&1"


rule instances:
    input:
        expand(paths.INSTANCES, family=FAMILIES, split=SPLITS),
