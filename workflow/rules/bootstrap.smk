# Stage 2: bootstrap demonstrations, the train set solved by each S2 teacher.

BOOT_SHARDS = int(config["s2"]["bootstrap_shards"])


wildcard_constraints:
    teacher="|".join(TEACHERS),
    shard=r"\d+",


rule bootstrap_shard:
    input:
        "data/instances/{family}/train.parquet",
    output:
        results="data/bootstrap/{family}/{teacher}/results_{shard}.parquet",
        trajectories="data/bootstrap/{family}/{teacher}/trajectories_{shard}.parquet",
    params:
        planner=lambda w: TEACHERS[w.teacher],
        nshards=BOOT_SHARDS,
        # rerun triggers: this teacher's settings and the timeout
        solver_cfg=lambda w: canon(config["s2"][w.teacher]),
        timeout=config["s2"]["timeout_s"],
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=solve_mem(teacher_kind),
        runtime=solve_runtime(teacher_kind, "train", BOOT_SHARDS),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/bootstrap/{family}/{teacher}/shard_{shard}.log",
    benchmark:
        "benchmarks/bootstrap/{family}/{teacher}/shard_{shard}.tsv"
    shell:
        "dualmp solve --instances {input} --planner {params.planner} --shard {wildcards.shard}/{params.nshards} "
        "--config {params.config} --threads {threads} --out {output.results} --trajectories {output.trajectories} > {log} 2>&1"


rule demos:
    input:
        results=expand("data/bootstrap/{{family}}/{{teacher}}/results_{k}.parquet", k=range(BOOT_SHARDS)),
        trajectories=expand("data/bootstrap/{{family}}/{{teacher}}/trajectories_{k}.parquet", k=range(BOOT_SHARDS)),
    output:
        "data/demos/{family}/{teacher}.parquet",
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/demos/{family}/{teacher}.log",
    shell:
        "dualmp demos --family {wildcards.family} --teacher {wildcards.teacher} "
        "--results {input.results} --trajectories {input.trajectories} --out {output} > {log} 2>&1"


rule demonstrations:
    input:
        expand("data/demos/{family}/{teacher}.parquet", family=FAMILIES, teacher=TEACHERS),
