# Stage last: tables and figures under reports/.


rule family_figure:
    input:
        "data/instances/{family}/eval.parquet",
    output:
        "reports/figures/families/{family}.png",
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/figures/families/{family}.log",
    shell:
        "dualmp show --instances {input} --index 0 --out {output} > {log} 2>&1"


rule family_figures:
    input:
        expand("reports/figures/families/{family}.png", family=FAMILIES),


TABLES = ["table2", "table3"] + (["table5"] if {"DMP-MPC", "DMP-Warm"} <= set(PLANNERS) else [])


rule tables:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        expand("reports/tables/{table}.{ext}", table=TABLES, ext=["md", "csv", "tex"]),
        "reports/tables/comparison.md",
    params:
        families=" ".join(FAMILIES),
        planners=" ".join(PLANNERS),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/tables.log",
    shell:
        "dualmp tables --results-dir data/results --families {params.families} "
        "--planners {params.planners} --out reports/tables > {log} 2>&1"
