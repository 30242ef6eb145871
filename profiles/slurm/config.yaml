# A SLURM cluster through snakemake-executor-plugin-slurm
# (pip install snakemake-executor-plugin-slurm):
#   snakemake --profile profiles/slurm all
# Each heavy job is one sbatch with the threads, mem_mb and runtime its rule
# declares (workflow/rules/resources.smk); the small gather/report rules are
# localrules and run in this Snakemake process.  Set the partition and
# account for your site in default-resources (or drop them for the defaults).
executor: slurm
jobs: 100                      # jobs queued at once
default-resources:
  slurm_partition: ""          # your partition, e.g. "cpu"; "" leaves the cluster's default
  slurm_account: ""            # your account, if the site needs one
  mem_mb: 1000
  runtime: 30                  # minutes
  cpus_per_task: threads       # what sbatch gets: the rule's threads (printed by a dry run)
# more, shorter evaluation jobs than on one machine (config/config.yaml: evaluate.shards,
# at most one per eval instance); a --config on the command line replaces this line,
# so repeat it there
config:
  - "evaluate={shards: 8}"
retries: 2                     # transient node or file-system failures; runtime doubles per attempt
rerun-incomplete: true
printshellcmds: false
show-failed-logs: true
latency-wait: 60               # shared file systems publish outputs late
# The many short instance-set jobs (seconds each) go to the cluster as one job
# per family's three splits: groups run their members one after another on
# one node.
groups:
  - instance_set=instances
group-components:
  - instances=3
slurm-logdir: logs/slurm
