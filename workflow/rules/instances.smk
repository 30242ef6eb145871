# Stage 1: the instance sets, one Parquet file per (family, split).


rule instance_set:
    output:
        "data/instances/{family}/{split}.parquet",
    params:
        # rerun triggers: exactly the config values this file depends on
        family_cfg=lambda w: canon(config["family_params"][w.family]),
        split_cfg=lambda w: canon(config["splits"][w.split]),
        shared_cfg=canon({k: config[k] for k in ("robot", "drift", "max_draws")}),
        config=RUN_CONFIG,  # the file the CLI reads (not a rerun trigger, config.smk)
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=lambda w, attempt: runtime_min(STARTUP_S + _count(w.split) * INSTANCE_S * _factor(w.family), attempt),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/instances/{family}/{split}.log",
    benchmark:
        "benchmarks/instances/{family}/{split}.tsv"
    shell:
        "dualmp instances --family {wildcards.family} --split {wildcards.split} "
        "--config {params.config} --out {output} > {log} 2>&1"


rule instances:
    input:
        expand("data/instances/{family}/{split}.parquet", family=FAMILIES, split=SPLITS),

