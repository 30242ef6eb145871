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
