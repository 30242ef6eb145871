# dualmp: the whole benchmark as one DAG (docs/spec.md §Pipeline).  Thin on purpose: the
# stages live in workflow/rules/*.smk and every rule calls the `dualmp` CLI.
from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


# typed --config overrides, the strict schema check, the run's config file
include: "workflow/rules/config.smk"
# the names every stage shares (wildcard values, file layout, rerun triggers), then the resources
include: "workflow/rules/common.smk"
include: "workflow/rules/resources.smk"
include: "workflow/rules/instances.smk"
include: "workflow/rules/bootstrap.smk"
include: "workflow/rules/models.smk"
include: "workflow/rules/dagger.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/continual.smk"  # reuses the DAgger rules
include: "workflow/rules/generalisation.smk"  # reuses train_base
include: "workflow/rules/reports.smk"
include: "workflow/rules/targets.smk"


rule all:
    input:
        rules.instances.input,
        rules.demonstrations.input,
        rules.base_models.input,
        rules.s1_models.input,
        rules.tables.output,
        rules.table4.output,
        rules.pareto.output,
        rules.family_figures.input,
        rules.report_files.input,
        rules.qcomponents.output,
        rules.hyper_tables.output,
        rules.compute_table.output,
        rules.charts.output,
        rules.generalisation.output,
    default_target: True
