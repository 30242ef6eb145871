# Stage last: tables and figures under reports/. Every file a reader looks at is
# marked with report(...) (captions in workflow/report/*.rst), so
# `snakemake --report report.html` holds them all; the tables go into the report
# as HTML renderings of their Markdown (rules html_*).

FIGURES = config.get("figures", {})
N_EVAL = int(config["splits"]["eval"]["count"])
FAMILY_INDEX = int(FIGURES.get("family_instance", 0))
# the family figures: MPC beside DMP-MPC (paper appendix), or what this run evaluates
FAMILY_PLANNERS = [p for p in ("MPC", "DMP-MPC") if p in PLANNERS] or PLANNERS[:2]
QUALITY_PLANNERS = ["NN", "CBF", "MPC"]
# (family, eval index) pairs of the quality-visuals figure; families this run has
QUALITY_PAIRS = [(f, int(i)) for f, i in FIGURES.get("quality_visuals", [["BT", 6]]) if f in FAMILIES] \
    if set(QUALITY_PLANNERS) <= set(PLANNERS) else []
CL_TEACHER = list(TEACHERS)[0]


wildcard_constraints:
    qidx=r"\d+",


rule family_figure:
    input:
        instances="data/instances/{family}/eval.parquet",
        results=expand("data/results/{{family}}/{planner}.parquet", planner=FAMILY_PLANNERS),
        trajectories=expand("data/trajectories/{{family}}/{planner}.parquet", planner=FAMILY_PLANNERS),
    output:
        png=report("reports/figures/families/{family}.png", caption="../report/family.rst",
                   category="4 Per-family pictures", labels={"family": "{family}", "figure": "MPC and DMP-MPC"}),
        pdf="reports/figures/families/{family}.pdf",
    params:
        index=FAMILY_INDEX,
        note=index_note(FAMILY_INDEX),
        planners=" ".join(FAMILY_PLANNERS),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/figures/families/{family}.log",
    shell:
        "dualmp instance-figure --instances {input.instances} --index {params.index} --results-dir data/results "
        "--planners {params.planners} --out {output.png} > {log} 2>&1"


rule families_figure:
    input:
        instances=expand("data/instances/{family}/eval.parquet", family=FAMILIES),
        results=expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=FAMILY_PLANNERS),
        trajectories=expand("data/trajectories/{family}/{planner}.parquet", family=FAMILIES, planner=FAMILY_PLANNERS),
    output:
        png=report("reports/figures/families.png", caption="../report/families.rst", category="3 Appendix",
                   labels={"paper label": "fig:appendix_domains", "artefact": "families"}),
        pdf="reports/figures/families.pdf",
    params:
        index=FAMILY_INDEX,
        note=index_note(FAMILY_INDEX),
        planners=" ".join(FAMILY_PLANNERS),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/figures/families.log",
    shell:
        "dualmp family-grid --instances {input.instances} --index {params.index} --results-dir data/results "
        "--planners {params.planners} --out {output.png} > {log} 2>&1"


rule family_figures:
    input:
        expand("reports/figures/families/{family}.png", family=FAMILIES),
        "reports/figures/families.png",


rule quality_visuals:
    input:
        instances="data/instances/{family}/eval.parquet",
        results=expand("data/results/{{family}}/{planner}.parquet", planner=QUALITY_PLANNERS),
        trajectories=expand("data/trajectories/{{family}}/{planner}.parquet", planner=QUALITY_PLANNERS),
    output:
        png=report("reports/figures/quality_visuals_{family}_{qidx}.png", caption="../report/quality_visuals.rst",
                   category="3 Appendix", labels={"paper label": "fig:appendix_quality_visual",
                                                  "artefact": "quality visuals {family} {qidx}"}),
        pdf="reports/figures/quality_visuals_{family}_{qidx}.pdf",
    params:
        planners=" ".join(QUALITY_PLANNERS),
        note=lambda w: index_note(int(w.qidx)),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/figures/quality_visuals_{family}_{qidx}.log",
    shell:
        "dualmp quality-figure --instances {input.instances} --index {wildcards.qidx} --results-dir data/results "
        "--planners {params.planners} --out {output.png} > {log} 2>&1"


rule charts:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        png=report("reports/figures/success_runtime.png", caption="../report/charts.rst", category="1 Main results",
                   labels={"paper label": "tab:main_results, tab:per_family (chart)", "artefact": "success_runtime"}),
        pdf="reports/figures/success_runtime.pdf",
        csv="reports/figures/success_runtime.csv",
    params:
        config=RUN_CONFIG,
        families=" ".join(FAMILIES),
        planners=" ".join(PLANNERS),  # rerun trigger; the CLI takes them, in the registry's order, from the config
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/charts.log",
    shell:
        "dualmp charts --results-dir data/results --families {params.families} --config {params.config} "
        "--out {output.png} > {log} 2>&1"


rule qcomponents:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        expand("reports/tables/qcomponents.{ext}", ext=["md", "csv", "tex"]),
    params:
        config=RUN_CONFIG,
        families=" ".join(FAMILIES),
        planners=" ".join(PLANNERS),  # rerun trigger; the CLI takes them, in the registry's order, from the config
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/qcomponents.log",
    shell:
        "dualmp qcomponents --results-dir data/results --families {params.families} --config {params.config} "
        "--out reports/tables > {log} 2>&1"


rule hyper_tables:
    input:
        base=model_path(FAMILIES[0], CL_TEACHER, 0),
        dagger=[model_path(FAMILIES[0], CL_TEACHER, DAGGER_ROUNDS)] if DAGGER_ROUNDS else [],
        continual=cl_model(FAMILIES[0], CL_TEACHER, "B0"),
    output:
        expand("reports/tables/{table}.{ext}", table=["hyper_s1", "hyper_settings"], ext=["md", "csv", "tex"]),
    params:
        config=RUN_CONFIG,
        dagger=lambda w, input: f"--dagger {input.dagger[0]}" if input.dagger else "",
        # rerun triggers: every config section the tables print
        cfg=canon({k: config[k] for k in ("splits", "robot", "s1", "s2", "continual", "evaluate", "dual")}),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/hyper.log",
    shell:
        "dualmp hyper --config {params.config} --base {input.base} {params.dagger} --continual {input.continual} "
        "--out reports/tables > {log} 2>&1"


rule compute_table:
    input:
        # everything with a benchmark: file, so the sums see every job of the run
        rules.instances.input,
        rules.demonstrations.input,
        rules.s1_models.input,
        rules.results.input,
        expand("data/continual/{family}/{teacher}/probe.parquet", family=FAMILIES, teacher=TEACHERS),
    output:
        expand("reports/tables/{table}.{ext}", table=["compute", "compute_families"], ext=["md", "csv", "tex"]),
    params:
        config=RUN_CONFIG,
        planners=" ".join(PLANNERS),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/compute.log",
    shell:
        "dualmp compute --benchmarks benchmarks --config {params.config} --planners {params.planners} "
        "--out reports/tables > {log} 2>&1"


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
        config=RUN_CONFIG,
        families=" ".join(FAMILIES),
        registry=canon({n: c.settings() | {"label": c.label, "compare": c.compare} for n, c in REGISTRY.items()}),
        ablation=config.get("ablation", []),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/tables.log",
    shell:
        "dualmp tables --results-dir data/results --families {params.families} --config {params.config} "
        "--out reports/tables > {log} 2>&1"


# The runtime-quality trade-off: every configuration of the registry,
# the quality-threshold sweeps joined in threshold order, the Pareto front.
rule pareto:
    input:
        expand("data/results/{family}/{planner}.parquet", family=FAMILIES, planner=PLANNERS),
    output:
        "reports/tables/pareto.csv",
        report("reports/figures/pareto.png", caption="../report/pareto.rst", category="1 Main results",
               labels={"paper label": "(ours) runtime-quality trade-off", "artefact": "pareto"}),
        "reports/figures/pareto.pdf",
    params:
        config=RUN_CONFIG,
        families=" ".join(FAMILIES),
        registry=canon({n: c.settings() | {"label": c.label} for n, c in REGISTRY.items()}),
    threads: 1
    resources:
        mem_mb=MEM_SMALL,
        runtime=MIN_RUNTIME,
    conda:
        "../envs/dualmp.yaml"
    log:
        "logs/reports/pareto.log",
    shell:
        "dualmp pareto --results-dir data/results --families {params.families} --config {params.config} "
        "--csv reports/tables/pareto.csv --figure reports/figures/pareto > {log} 2>&1"


# The tables in the HTML report: category, paper label of each.
HTML_TABLES = {
    "table1": ("1 Main results", "tab:planner_configs"),
    "table2": ("1 Main results", "tab:main_results"),
    "table3": ("1 Main results", "tab:per_family"),
    "comparison": ("1 Main results", "Tables 2, 3, 5 beside the paper"),
    "qcomponents": ("1 Main results", "Q components (docs/results.md)"),
    "table5": ("1 Main results", "tab:warmstart"),
    "ablation": ("1 Main results", "ablation ladder (ours)"),
    "generalisation": ("1 Main results", "(ours) generalisation matrix"),
    "table4": ("2 Continual learning", "tab:cl"),
    "compute": ("3 Appendix", "tab:appendix_compute"),
    "compute_families": ("3 Appendix", "tab:appendix_compute (per family)"),
    "hyper_s1": ("3 Appendix", "tab:appendix_s1"),
    "hyper_settings": ("3 Appendix", "tab:appendix_experiment_settings"),
}
HTML_TABLES = {t: v for t, v in HTML_TABLES.items()
               if t in TABLES or t not in ("table1", "table2", "table3", "table5", "ablation")}

for _table, (_cat, _label) in HTML_TABLES.items():

    rule:
        name:
            f"html_{_table}"
        localrule: True
        input:
            f"reports/tables/{_table}.md",
        output:
            report(f"reports/html/{_table}.html", caption=f"../report/{_table}.rst", category=_cat,
                   labels={"paper label": _label, "artefact": _table}),
        threads: 1
        resources:
            mem_mb=MEM_SMALL,
            runtime=MIN_RUNTIME,
        conda:
            "../envs/dualmp.yaml"
        log:
            f"logs/reports/html_{_table}.log",
        shell:
            "dualmp html-table --md {input} --out {output} > {log} 2>&1"


rule report_files:
    input:
        expand("reports/html/{table}.html", table=HTML_TABLES),
        rules.family_figures.input,
        expand("reports/figures/quality_visuals_{p[0]}_{p[1]}.png", p=QUALITY_PAIRS),
        "reports/figures/success_runtime.png",
        "reports/figures/pareto.png",
        "reports/figures/generalisation.png",
