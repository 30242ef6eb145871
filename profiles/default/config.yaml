# Snakemake's default profile of this workflow (Snakemake reads
# profiles/default/ of the working directory by itself; `--profile` or
# `--workflow-profile none` choose another or none).  This machine: 2 cores.
cores: 2
resources:
  mem_mb: 20000            # of the 24 GiB; jobs declare their mem_mb (workflow/rules/resources.smk)
# after a crash or a hard kill the same command finishes the run: jobs that were
# running are redone instead of stopping on IncompleteFilesException ...
rerun-incomplete: true
# ... and a stale lock is only left by a killed Snakemake: `snakemake --unlock`
# once (README, "After a crash"), then the same command.
printshellcmds: false
keep-going: false
show-failed-logs: true     # print a failed job's log instead of pointing to it
latency-wait: 5
# Snakemake's ILP scheduler starts a CBC solver at every job selection (about
# 0.5 CPU-s each, hundreds of times in a run); with no temp files and one-thread
# jobs the greedy scheduler picks the same jobs for a fraction of that.
scheduler: greedy
