# Overlay for `dualmp bench paired` / `dualmp bench s1-step`: the route-conditioned S1 with a
# compact network (model variant sgc: convolutions 32-64-64, hidden layers 128 wide; the
# situation, dynamics and goal encoders as the default's), beside the registry's arms, which
# evaluate variant sg's base model (the default architecture) (docs/s1.md, "A compact network
# for the route-conditioned S1").
#   snakemake -j2 data/models/BT/mpc-sgc/base.pt ... \
#       --configfile config/config.yaml config/studies/route_conditioned_compact.yaml
#   dualmp bench paired --config config/config.yaml config/studies/route_conditioned_compact.yaml \
#       --variants DMP-MPC-SG DMP-MPC-SGC DMP-CBF-SG DMP-CBF-SGC --split probe --n 100
s1:
  variants:
    sg: {subgoal: 1.5}
    sgc: {subgoal: 1.5, conv_channels: [32, 64, 64], hidden: 128}
configurations:
  NN-SGC:
    label: NN (route-conditioned S1, compact network)
    s1: {teacher: cbf, stage: base, variant: sgc, planner: {comfort_margin: 0.25, comfort_patience: 80}}
  DMP-CBF-SGC:
    label: DMP-CBF (route-conditioned S1, compact network)
    s1: {teacher: cbf, stage: base, variant: sgc, planner: {comfort_margin: 0.25, comfort_patience: 80}}
    s2: {planner: cbf}
    mc: {mode: mc, warm: false, handover: restart, path_floor: 0.6, quality_threshold: 0.6, quality_action: polish}
  DMP-MPC-SGC:
    label: DMP-MPC (route-conditioned S1, compact network)
    s1: {teacher: mpc, stage: base, variant: sgc, planner: {comfort_margin: 0.25, comfort_patience: 80}}
    s2: {planner: mpc}
    mc: {mode: mc, warm: false, handover: interleave, path_floor: 0.4, quality_threshold: 0.5, quality_action: polish}
