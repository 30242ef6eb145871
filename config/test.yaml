# Tiny overlay on config/config.yaml for tests and CI:
#   snakemake -j2 all --configfile config/test.yaml
#   dualmp instances ... --config config/config.yaml config/test.yaml
# One job per (family, teacher) and per (family, planner), and one
# continual-learning block: with 3 instances a shard saves nothing and each job
# costs a process start (1.5 CPU-s for torch alone).  tests/test_workflow.py
# runs two shards and two blocks on top of this.
splits:
  train: {count: 3, seed: 7}
  eval: {count: 3, seed: 8}
  probe: {count: 2, seed: 700}
s2:
  bootstrap_shards: 1
  mpc:
    solver: fatrop
    jit: false   # no 30 s gcc compile of the NLP on a fresh CI machine
s1:
  train:
    epochs: 2
  dagger:
    epochs: 1
continual:
  blocks: 1
  epochs: 1
evaluate:
  shards: 1
