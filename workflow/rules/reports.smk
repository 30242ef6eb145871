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
