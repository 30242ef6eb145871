# Stage 5: continual learning (paper §Continual learning, Table 4). The eval
# instances are shuffled once (continual.seed) and cut into continual.blocks
# blocks. After block k, S1 (starting from the bootstrap model) is fine-tuned,
# warm-started from block k-1's weights, on the bootstrap demonstrations plus
# every block's DAgger relabels so far; each stage is then run on the frozen
# probe set.

CL_BLOCKS = int(config["continual"]["blocks"])
CL_STAGES = ["Base"] + [f"B{k}" for k in range(CL_BLOCKS)]


wildcard_constraints:
    block=r"\d+",
    stage="Base|B\d+",


rule continual_relabel:
    input:
        model=lambda w: cl_model(w.family, w.teacher, "Base" if int(w.block) == 0 else f"B{int(w.block) - 1}"),
        instances="data/instances/{family}/eval.parquet",
    output:
        rows="data/continual/{family}/{teacher}/relabels_block{block}.parquet",
        summary="data/continual/{family}/{teacher}/relabels_block{block}_summary.parquet",
    params:
        cl_cfg=_cl_cfg(),  # rerun triggers
        solver_cfg=lambda w: canon(config["s2"][w.teacher]),
        s1_cfg=canon(config["s1"].get("planner", {})),
        timeout=config["s2"]["timeout_s"],
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=solve_mem(teacher_kind),
        runtime=relabel_runtime(math.ceil(_count("eval") / CL_BLOCKS)),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/continual/{family}/{teacher}/relabel_block{block}.log",
    benchmark:
        "benchmarks/continual/{family}/{teacher}/relabel_block{block}.tsv"
    shell:
        "dualmp dagger --model {input.model} --teacher {wildcards.teacher} --instances {input.instances} "
        "--section continual --block {wildcards.block} --config {params.config} --threads {threads} "
        "--out {output.rows} --summary {output.summary} > {log} 2>&1"


rule continual_train:
    input:
        init=lambda w: cl_model(w.family, w.teacher, "Base" if int(w.block) == 0 else f"B{int(w.block) - 1}"),
        demos="data/demos/{family}/{teacher}.parquet",
        train="data/instances/{family}/train.parquet",
        eval="data/instances/{family}/eval.parquet",
        relabels=lambda w: [f"data/continual/{w.family}/{w.teacher}/relabels_block{k}.parquet"
                            for k in range(int(w.block) + 1)],
    output:
        model="data/continual/{family}/{teacher}/block{block}.pt",
        log_csv="data/continual/{family}/{teacher}/block{block}_training.csv",
    params:
        train_cfg=canon(config["s1"]["train"]),  # rerun triggers
        cl_cfg=_cl_cfg(),
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_TRAIN,
        # bootstrap rows (train split) plus the relabels of the eval blocks so far
        runtime=train_runtime(config["continual"].get("epochs", 12), _count("train") + _count("eval")),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/continual/{family}/{teacher}/train_block{block}.log",
    benchmark:
        "benchmarks/continual/{family}/{teacher}/train_block{block}.tsv"
    shell:
        "dualmp train --demos {input.demos} --instances {input.train} {input.eval} --config {params.config} "
        "--threads {threads} "
        "--init {input.init} --dagger {input.relabels} --section continual "
        "--out {output.model} --log-csv {output.log_csv} > {log} 2>&1"


rule continual_probe_stage:
    input:
        model=lambda w: cl_model(w.family, w.teacher, w.stage),
        instances="data/instances/{family}/probe.parquet",
    output:
        results="data/continual/{family}/{teacher}/probe_{stage}.parquet",
    params:
        s1_cfg=canon(config["s1"].get("planner", {})),  # rerun triggers
        timeout=config["s2"]["timeout_s"],  # the per-instance limit of the NN runs
        config=RUN_CONFIG,
    threads: 1
    resources:
        mem_mb=MEM_SOLVE,
        runtime=solve_runtime("NN", "probe", 1),
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/continual/{family}/{teacher}/probe_{stage}.log",
    benchmark:
        "benchmarks/continual/{family}/{teacher}/probe_{stage}.tsv"
    shell:
        "dualmp solve --instances {input.instances} --planner NN --model {input.model} --config {params.config} "
        "--threads {threads} "
        "--out {output.results} > {log} 2>&1"


rule continual_probe:
    input:
        expand("data/continual/{{family}}/{{teacher}}/probe_{stage}.parquet", stage=CL_STAGES),
    output:
        "data/continual/{family}/{teacher}/probe.parquet",
    params:
        stages=lambda w, input: " ".join(f"{s}={p}" for s, p in zip(CL_STAGES, input)),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/continual/{family}/{teacher}/probe.log",
    shell:
        "dualmp probe-gather --family {wildcards.family} --teacher {wildcards.teacher} "
        "--stage {params.stages} --out {output} > {log} 2>&1"


rule table4:
    input:
        expand("data/continual/{family}/{teacher}/probe.parquet", family=FAMILIES, teacher=TEACHERS),
    output:
        expand("reports/tables/table4.{ext}", ext=["md", "csv", "tex"]),
        "reports/tables/table4_teachers.csv",
        report("reports/figures/continual_success.png", caption="../report/continual_success.rst",
               category="2 Continual learning",
               labels={"paper label": "fig:continual_learning_succ", "artefact": "continual_success"}),
        report("reports/figures/continual_quality.png", caption="../report/continual_quality.rst",
               category="2 Continual learning",
               labels={"paper label": "fig:continual_learning_quality", "artefact": "continual_quality"}),
        expand("reports/figures/continual_{what}.pdf", what=["success", "quality"]),
    params:
        blocks=CL_BLOCKS,
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/table4.log",
    shell:
        "dualmp table4 --probes {input} --blocks {params.blocks} --out reports/tables "
        "--figures reports/figures > {log} 2>&1"


rule continual:
    input:
        rules.table4.output,
