# Medium scale (the committed reports/ run): paper-scale training sets (100 per
# family) and bootstrap, 100 eval instances per family (the first 100 of the
# paper's 500: instance streams depend only on the index), and the authors'
# plain S1-then-S2 gate beside our metacognitive controller.
#   snakemake -j2 all --configfile config/medium.yaml
splits:
  eval: {count: 100, seed: 8}
evaluate:
  shards: 2
  planners: [NN, CBF, MPC, DMP-CBF, DMP-MPC, DMP-Warm, DMP-CBF-Gate, DMP-MPC-Gate]
