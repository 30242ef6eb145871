# Stage last: tables and figures under reports/.


rule family_figure:
    input:
        "data/instances/{family}/eval.parquet",
    output:
        "reports/figures/families/{family}.png",
    log:
        "logs/figures/families/{family}.log",
    shell:
        "dualmp show --instances {input} --index 0 --out {output} > {log} 2>&1"


rule family_figures:
    input:
        expand("reports/figures/families/{family}.png", family=FAMILIES),


# Tables 1-3 always; Table 5 when a warm-starting configuration's cold twin is
# evaluated too; the ablation when the config names its ladder.
TABLES = ["table1", "table2", "table3"]
TABLES += ["table5"] if any(cold_partner(c, REGISTRY) for c in REGISTRY.values()) else []
TABLES += ["ablation"] if config.get("ablation") else []


rule tables:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        expand("reports/tables/{table}.{ext}", table=TABLES, ext=["md", "csv", "tex"]),
        "reports/tables/comparison.md",
        "reports/tables/table2_versus_s2.csv",
        "reports/tables/configurations.json",
    params:
        families=" ".join(FAMILIES),
        registry=canon({n: c.settings() | {"label": c.label, "compare": c.compare} for n, c in REGISTRY.items()}),
        ablation=config.get("ablation", []),
    log:
        "logs/reports/tables.log",
    shell:
        "dualmp tables --results-dir data/results --families {params.families} --config {CONFIGFILES} "
        "--out reports/tables > {log} 2>&1"


# The runtime-quality trade-off (issue 11): every configuration of the registry,
# the quality-threshold sweeps joined in threshold order, the Pareto front.
rule pareto:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        "reports/tables/pareto.csv",
        "reports/figures/pareto.png",
        "reports/figures/pareto.pdf",
    params:
        families=" ".join(FAMILIES),
        registry=canon({n: c.settings() | {"label": c.label} for n, c in REGISTRY.items()}),
    log:
        "logs/reports/pareto.log",
    shell:
        "dualmp pareto --results-dir data/results --families {params.families} --config {CONFIGFILES} "
        "--csv reports/tables/pareto.csv --figure reports/figures/pareto > {log} 2>&1"
