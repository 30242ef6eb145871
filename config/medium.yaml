# Medium scale (the committed reports/ run): paper-scale training sets (100 per
# family) and bootstrap, 100 eval instances per family (the first 100 of the
# paper's 500: instance streams depend only on the index), and the authors'
# plain S1-then-S2 gate beside our metacognitive controller (the registry's
# configurations, the paper profile and the ablation ladder included).
#   snakemake -j2 all --configfile config/medium.yaml
splits:
  eval: {count: 100, seed: 8}
evaluate:
  shards: 2
configurations:  # the registry of config.yaml, plus the authors' plain gate for both DMP arms
  DMP-CBF-Gate:
    label: DMP-CBF-Gate
    s1: {teacher: cbf, stage: dagger1}
    s2: {planner: cbf}
    mc: {mode: gate, warm: false, handover: restart}
  DMP-MPC-Gate:
    label: DMP-MPC-Gate
    s1: {teacher: mpc, stage: dagger1}
    s2: {planner: mpc}
    mc: {mode: gate, warm: false, handover: restart}
