# Stage 2: bootstrap demonstrations, the train set solved by each S2 teacher.


rule bootstrap_shard:
    input:
        paths.fill(paths.INSTANCES, split="train"),
    output:
        results=paths.BOOT_RESULTS,
        trajectories=paths.BOOT_TRAJECTORIES,
    params:
        planner=lambda w: TEACHERS[w.teacher],
        nshards=BOOT_SHARDS,
        config=RUN_CONFIG,
        # rerun triggers: the timeout, and the teacher's configuration as `solve` builds it
        reads=reads("solve", resolved=True),
        settings=lambda w: configuration_settings(TEACHERS[w.teacher]),
    resources:
        mem_mb=solve_mem(teacher_kind),
        runtime=solve_runtime(teacher_kind, "train", BOOT_SHARDS),
    conda:
        DUALMP_ENV
    log:
        "logs/bootstrap/{family}/{teacher}/shard_{shard}.log",
    benchmark:
        "benchmarks/bootstrap/{family}/{teacher}/shard_{shard}.tsv"
    shell:
        "dualmp solve --instances {input} --planner {params.planner} --shard {wildcards.shard}/{params.nshards} "
        "--config {params.config} --threads {threads} --out {output.results} --trajectories {output.trajectories} > {log} 2>&1"


rule demos:
    input:
        results=shards(paths.BOOT_RESULTS, BOOT_SHARDS),
        trajectories=shards(paths.BOOT_TRAJECTORIES, BOOT_SHARDS),
    output:
        paths.DEMOS,
    resources:
        **SMALL_JOB,
    conda:
        DUALMP_ENV
    log:
        "logs/demos/{family}/{teacher}.log",
    shell:
        "dualmp demos --family {wildcards.family} --teacher {wildcards.teacher} "
        "--results {input.results} --trajectories {input.trajectories} --out {output} > {log} 2>&1"


rule demonstrations:
    input:
        expand(paths.DEMOS, family=FAMILIES, teacher=TEACHERS),
