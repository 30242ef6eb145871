# Paper scale (docs/spec.md §Splits and seeds): 100 / 500 / 500 instances per family, seeds 7 / 8 / 700.
families: [LS, DC, SW, MB, LSM, BT]

splits:
  train: {count: 100, seed: 7}
  eval: {count: 500, seed: 8}
  probe: {count: 500, seed: 700}

# A layout is redrawn while invalid (start/goal blocked, or no path for the disc).
max_draws: 1000

robot:
  body_radius: 0.25
  u_max: 3.0
  dt: 0.075
  horizon: 900

drift:
  sink: {a: [0.25, 0.85], b: [0.25, 0.85], s: [-0.6, 0.6]}
  rotate_cw: {d: [0.25, 0.75], omega: [0.8, 1.9]}
  rotate_ccw: {d: [0.25, 0.75], omega: [0.8, 1.9]}
  weak_shear: {a: [0.35, 0.9], b: [0.35, 0.9], s: [-0.9, 0.9]}

family_params:
  LS:
    bounds: [-10, 10, -10, 10]
    start: [5, 5]
    goal: [0, 0]
    goal_tol: 0.5
    regimes: [sink, rotate_cw, rotate_ccw, weak_shear]
    n_boxes: [3, 5]
    side: [1.2, 2.8]
    center_range: [-2.5, 7.5]   # box centres, both axes (paper silent; docs/families.md)
    keep_start_goal: 0.9
    keep_between: 0.25
  DC:
    bounds: [-10, 10, -10, 10]
    start: [5, 5]
    goal: [0, 0]
    goal_tol: 0.5
    regimes: [sink, rotate_cw, rotate_ccw, weak_shear]
    n_boxes: [9, 14]
    side: [0.7, 1.8]
    center_range: [-2.5, 7.5]
    keep_start_goal: 0.9
    keep_between: 0.25
  SW:
    bounds: [-10, 10, -10, 10]
    start: [5, 5]
    goal: [0, 0]
    goal_tol: 0.5
    regimes: [sink, rotate_cw, rotate_ccw, weak_shear]
    n_walls: [2, 4]
    rows: [-5.5, -2.4, 0.7, 3.8]
    thickness: [0.35, 0.7]
    gap_width: [1.3, 2.4]
    gap_offset: [2.0, 5.5]
  MB:
    bounds: [-10, 10, -10, 10]
    start: [5, 5]
    goal: [0, 0]
    goal_tol: 0.5
    regimes: [sink, rotate_cw, rotate_ccw, weak_shear]
    thickness: 0.45
    vertical_x: [-6, -2, 2, 6]
    v_gap: [1.6, 2.8]
    horizontal_y: [-6.5, -1.5, 3.5]
    p_horizontal: 0.65
    h_gap: [1.7, 3.0]
    gap_center: [-5.5, 5.5]
  LSM:
    bounds: [-30, 30, -30, 30]
    start: [25, 24]
    goal: [-25, -24]
    goal_tol: 0.6
    regimes: [sink, rotate_cw, rotate_ccw]
    rows: [18, 14, 10, 6, 2, -2, -6, -10, -14, -18]
    barrier_center: [5.5, 7.0]
    barrier_width: [12.0, 13.5]
    barrier_height: [1.8, 2.2]
    blocker_size: [3.0, 2.4]
    blocker_center: [13.0, 15.0]
    blocker_drop: [1.5, 2.2]
  BT:
    bounds: [-10, 10, -10, 10]
    start: [5, 5]
    goal: [0, 0]
    goal_tol: 0.5
    regimes: [sink, rotate_cw, rotate_ccw, weak_shear]
    side: [4.0, 6.5]
    thickness: [0.35, 0.75]
    center_x: [-2.0, 2.0]
    center_y: [-1.8, 1.8]
    opening: [1.0, 1.9]

# System-2 solvers (keys of CBFSettings / MPCSettings in dualmp/planners).
s2:
  timeout_s: 60          # wall-clock planning limit per instance
  bootstrap_shards: 4    # the train set of each (family, teacher) is solved in this many jobs
  cbf: {}
  mpc:
    solver: fatrop
    # (ours, docs/mpc.md "Per-step time") the JIT's compiler flags: -O3 -march=native took
    # 12 % less CPU than the MPCSettings default -O1 on the probe split, results identical;
    # the compiled solver then runs on this machine's CPU type only
    jit_flags: "-O3 -march=native"

# System-1 neural policy (keys of dualmp.learning.train.DEFAULT_TRAIN_CONFIG).
s1:
  # run-time options of the S1 planner (dualmp.planners.neural.NeuralPlanner)
  # (the defaults of every configuration's s1.planner, and the options of the
  # DAgger and continual-learning rollouts)
  planner:
    capture_radius: 4.0  # (ours) within 4 m of the goal and in clear view of it, steer straight in (0: off, the paper)
    # escape (ours, NeuralPlanner default true): the filter's last tier, full-authority
    # controls in 16 directions; false gives the paper's tiers
  # (ours) the route follower, S1 with no learning (dualmp.planners.follower, configuration RF):
  # steer at `speed` towards the point `lookahead` ahead on the guidance route, drift
  # cancelled; chosen on the first 30 probe instances per family (docs/s1.md)
  follower:
    speed: 2.0
    lookahead: 0.3
    hold: 4
  # (ours, docs/deviations.md) DAgger on the train split before evaluation: S1 is rolled
  # out on the train instances, its rejected rollouts are relabelled by its teacher from
  # `states` states evenly spaced along them, and the model is fine-tuned on the
  # bootstrap demonstrations (share `replay` of each epoch) plus the relabels.
  # rounds: 0 evaluates the paper's bootstrap-only S1.
  dagger:
    rounds: 1
    states: 4
    include_start: false  # the start's teacher solution is the bootstrap demonstration already
    replay: 0.6
    epochs: 12
    lr: 3.0e-4
    patience: 4      # (ours) as s1.train's, for the fine-tune
    min_delta: 0.0
    # epoch_size (null): one round, so the epochs do not grow; see `continual`
  # (ours) S1 model variants, each trained beside the default model (base and every DAgger
  # round, data/models/{family}/{teacher}-{variant}/) with these fields of the architecture
  # (s1.train.model) changed; a configuration evaluates one with s1.variant. A variant
  # trains for the (family, teacher) pairs of the configurations that name it.
  # sg: the route-conditioned goal input, the point 1.5 m ahead along the guidance
  # route (docs/s1.md)
  variants:
    sg: {subgoal: 1.5}
  train:
    epochs: 35       # the most; early stopping may end training sooner
    lr: 1.0e-3
    batch_size: 64
    # (ours) stop after `patience` epochs in a row without a validation loss lower by at
    # least `min_delta` than the last improvement's; the best-validation checkpoint is
    # kept (docs/s1.md: to be checked on the probe split). null or 0: every epoch
    patience: 6
    min_delta: 0.0
    seed: 7

# Evaluation of every configuration of the registry below on the eval split.
evaluate:
  # true: one job per (family, shard) solves every configuration of the registry,
  # instance by instance, alternating which runs first, so each dual arm's time is
  # paired with its S2's in one process (the tables' ratios are paired timings); a
  # changed configuration then reruns the family's whole evaluation. false: one job
  # per (family, configuration, shard), timed apart (docs/workflow.md)
  per_family: true
  # jobs per family (per_family) or per (family, configuration); at most one per eval
  # instance. 4 keeps both cores of a 2-core machine busy (LSM's shards are the
  # longest); the SLURM profile sets 8, so a cluster runs them at once
  shards: 4

# The configuration registry (dualmp/configurations.py, docs/configurations.md):
# every planner the workflow evaluates and the tables show, declared once.
# Each entry: label (the tables' name), compare (the paper's Table-1 row it is
# set beside), s1 {teacher, stage base|daggerK, planner: S1 options over
# s1.planner}, s2 {planner cbf|mpc, settings over s2.<planner>}, mc {mode
# mc|gate, warm, handover, other `dual` fields over `dual`}.  An overlay adds
# an entry, or drops one with `NAME: null`.
configurations:
  # ours: DAgger-trained S1 with terminal capture, the escape tier and the
  # filter's comfort preference; the MC stops a wandering S1 (path floor) and
  # holds verified trajectories to a quality bar, polishing the ones below it
  # with S2; DMP-MPC interleaves S1 and S2 under deadline rules, DMP-CBF has the
  # cheap CBF solve afresh (docs/dual.md; settings chosen on the probe split,
  # docs/results.md)
  NN:
    label: NN
    compare: NN
    s1: {teacher: cbf, stage: dagger1, planner: &s1_ours {comfort_margin: 0.25, comfort_patience: 80}}
  CBF:
    label: CBF
    compare: CBF
    s2: {planner: cbf}
  MPC:
    label: MPC
    compare: MPC
    s2: {planner: mpc}
  DMP-CBF:
    label: DMP-CBF
    compare: DMP-CBF
    s1: {teacher: cbf, stage: dagger1, planner: *s1_ours}
    s2: {planner: cbf}
    mc: &mc_ours_cbf {mode: mc, warm: false, handover: restart, path_floor: 0.6, quality_threshold: 0.6,
                      quality_action: polish}
  DMP-MPC:
    label: DMP-MPC
    compare: DMP-MPC
    s1: &s1_ours_mpc {teacher: mpc, stage: dagger1, planner: *s1_ours}
    s2: {planner: mpc}
    mc: &mc_ours_mpc {mode: mc, warm: false, handover: interleave, path_floor: 0.4, quality_threshold: 0.5,
                      quality_action: polish}
  DMP-Warm:
    label: DMP-Warm
    compare: DMP-Warm
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: &mc_ours_warm {mode: mc, warm: true, handover: interleave, path_floor: 0.4, quality_threshold: 0.5,
                       quality_action: polish}
  # (ours) DMP-Warm with the warm start gated on the rejected rollout's
  # confidence: 0.75 was the best gating threshold on the probe split (docs/results.md;
  # no threshold beat the cold DMP-MPC there): Table 5's third row beside cold and always-warm
  DMP-Warm-gated:
    label: DMP-Warm (gated 0.75)
    eval_count: 100  # a study: Table 5 sets it beside DMP-MPC on these instances
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: {<<: *mc_ours_warm, warm_confidence: 0.75}
  # (ours) S1 with no learning: the route follower (s1.follower) alone and as the S1 of
  # each dual arm, so every table answers whether the network earns its place
  RF:
    label: RF (route follower)
    s1: &s1_follower {follower: {}, planner: *s1_ours}
  DMP-CBF-RF:
    label: DMP-CBF (route-follower S1)
    s1: *s1_follower
    s2: {planner: cbf}
    mc: *mc_ours_cbf
  DMP-MPC-RF:
    label: DMP-MPC (route-follower S1)
    s1: *s1_follower
    s2: {planner: mpc}
    mc: *mc_ours_mpc
  # (ours) the route-conditioned S1 (model variant sg: its goal input is the point 1.5 m
  # ahead along the guidance route, s1.variants) alone and as the S1 of each dual arm,
  # beside the paper's goal input of NN, DMP-CBF and DMP-MPC (docs/configurations.md).
  # Its base model, before any DAgger round: on the probe split the DAgger round made it
  # worse (docs/results.md, "The route-conditioned S1 after a DAgger round")
  NN-SG:
    label: NN (route-conditioned S1)
    s1: {teacher: cbf, stage: base, variant: sg, planner: *s1_ours}
  DMP-CBF-SG:
    label: DMP-CBF (route-conditioned S1)
    s1: {teacher: cbf, stage: base, variant: sg, planner: *s1_ours}
    s2: {planner: cbf}
    mc: *mc_ours_cbf
  DMP-MPC-SG:
    label: DMP-MPC (route-conditioned S1)
    s1: {teacher: mpc, stage: base, variant: sg, planner: *s1_ours}
    s2: {planner: mpc}
    mc: *mc_ours_mpc
  # (ours, beyond the paper) the cross-teacher arms: each S2 with the S1 the other S2 taught
  DMP-CBF-xt:
    label: DMP-CBF (MPC-taught S1)
    eval_count: 100  # a study: the first 100 eval instances per family (docs/configurations.md)
    s1: *s1_ours_mpc
    s2: {planner: cbf}
    mc: *mc_ours_cbf
  DMP-MPC-xt:
    label: DMP-MPC (CBF-taught S1)
    eval_count: 100
    s1: {teacher: cbf, stage: dagger1, planner: *s1_ours}
    s2: {planner: mpc}
    mc: *mc_ours_mpc
  # (ours) both S2s under one MC: DMP-CBF's S1 and MC, and per escalated instance
  # the S2 with the least expected time per success within the budget, from models of each
  # S2's success and time by difficulty fitted on the train split (data/portfolio/), then
  # the other when the first fails and it often solves what the first cannot (docs/dual.md)
  DMP-Portfolio:
    label: DMP-Portfolio
    s1: {teacher: cbf, stage: dagger1, planner: *s1_ours}
    s2: {planner: portfolio, solvers: [cbf, mpc]}
    mc: *mc_ours_cbf
  # the runtime-quality trade-off (reports/figures/pareto.png): DMP-MPC with S2 solving
  # from the start every verified trajectory below tau (escalate), for three tau
  DMP-MPC-e60:
    label: DMP-MPC tau 0.6 (escalate)
    eval_count: 100
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: &mc_escalate {mode: mc, warm: false, handover: interleave, path_floor: 0.4, quality_threshold: 0.6,
                      quality_action: escalate}
  DMP-MPC-e70:
    label: DMP-MPC tau 0.7 (escalate)
    eval_count: 100
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: {<<: *mc_escalate, quality_threshold: 0.7}
  DMP-MPC-e80:
    label: DMP-MPC tau 0.8 (escalate)
    eval_count: 100
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: {<<: *mc_escalate, quality_threshold: 0.8}
  # the paper's Table 1 as the paper describes it: S1 by behaviour cloning on
  # the bootstrap demonstrations only, no terminal capture, the paper's filter
  # tiers (no comfort preference); the MC escalates to S2 solving from the start
  # (DMP-Warm: warm-started from the rejected S1 rollout) and accepts any
  # verified S1 rollout (no quality bar)
  NN-paper:
    label: NN (paper)
    compare: NN
    s1: &s1_paper_cbf {teacher: cbf, stage: base, planner: {capture_radius: 0.0, escape: false, comfort_margin: 0.0}}
  DMP-CBF-paper:
    label: DMP-CBF (paper)
    compare: DMP-CBF
    s1: *s1_paper_cbf
    s2: {planner: cbf}
    mc: &mc_paper {mode: mc, warm: false, handover: restart, deadline_pace: 0.0, deadline_share: 0.0,
                   path_floor: 0.0, quality_threshold: 0.0}
  DMP-MPC-paper:
    label: DMP-MPC (paper)
    compare: DMP-MPC
    s1: &s1_paper_mpc {teacher: mpc, stage: base, planner: {capture_radius: 0.0, escape: false, comfort_margin: 0.0}}
    s2: {planner: mpc}
    mc: *mc_paper
  DMP-Warm-paper:
    label: DMP-Warm (paper)
    compare: DMP-Warm
    # a study: the paper's warm start beside DMP-MPC (paper) in Table 5 and the comparison;
    # the paper's method itself (DMP-MPC (paper)) runs on the whole split
    eval_count: 100
    s1: *s1_paper_mpc
    s2: {planner: mpc}
    mc: {<<: *mc_paper, warm: true}
  # the ablation ladder from DMP-MPC (paper) to DMP-MPC, one of our additions at a time
  DMP-MPC-abl1:
    label: DMP-MPC (paper) + escape
    eval_count: 100
    s1: {teacher: mpc, stage: base, planner: {capture_radius: 0.0, escape: true, comfort_margin: 0.0}}
    s2: {planner: mpc}
    mc: *mc_paper
  DMP-MPC-abl2:
    label: DMP-MPC (paper) + escape + capture
    eval_count: 100
    s1: {teacher: mpc, stage: base, planner: &s1_abl {escape: true, comfort_margin: 0.0}}
    s2: {planner: mpc}
    mc: *mc_paper
  DMP-MPC-abl3:
    label: DMP-MPC (paper) + escape + capture + DAgger
    eval_count: 100
    s1: &s1_abl_dagger {teacher: mpc, stage: dagger1, planner: *s1_abl}
    s2: {planner: mpc}
    mc: *mc_paper
  DMP-MPC-abl4:
    label: DMP-MPC (paper) + escape + capture + DAgger + interleave
    eval_count: 100
    s1: *s1_abl_dagger
    s2: {planner: mpc}
    mc: {<<: *mc_paper, handover: interleave}
  DMP-MPC-abl5:
    label: "... + interleave + deadline rules"
    eval_count: 100
    s1: *s1_abl_dagger
    s2: {planner: mpc}
    mc: &mc_abl5 {mode: mc, warm: false, handover: interleave, path_floor: 0.0, quality_threshold: 0.0}
  DMP-MPC-abl6:
    label: "... + deadline rules + comfort"
    eval_count: 100
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: *mc_abl5
  DMP-MPC-abl7:
    label: "... + comfort + path floor"
    eval_count: 100
    s1: *s1_ours_mpc
    s2: {planner: mpc}
    mc: {<<: *mc_abl5, path_floor: 0.4}

# The ablation table (reports/tables/ablation.*): these configurations in this
# order, each adding one change to the one before (the first is the paper's,
# then ours, then ours with the route-conditioned S1); the table names each step's
# change from the resolved settings.
ablation: [DMP-MPC-paper, DMP-MPC-abl1, DMP-MPC-abl2, DMP-MPC-abl3, DMP-MPC-abl4, DMP-MPC-abl5, DMP-MPC-abl6,
           DMP-MPC-abl7, DMP-MPC, DMP-MPC-SG]

# Continual learning (paper §Continual learning, Table 4): the eval instances
# shuffled once (seed) in `blocks` blocks; after each, S1 is relabelled in DAgger
# fashion (`states` per rejected rollout, the start included) and fine-tuned from
# the previous block's weights for at most `epochs` at `lr`, bootstrap rows `replay`
# of each epoch; every stage is run on the probe split.
continual:
  blocks: 5
  seed: 11
  states: 4
  include_start: true
  replay: 0.6
  # (ours, docs/continual.md) every epoch draws epoch_size x the bootstrap rows (as many as
  # the rows so far when they are fewer): `replay` of them bootstrap rows, the rest relabels, of which
  # `replay_old` from the earlier blocks and the others from the newest; null: every
  # row so far, so the epochs grow block by block
  epoch_size: 2.0
  replay_old: 0.5
  epochs: 12
  lr: 1.0e-4
  patience: 4      # (ours) as s1.train's, for each block's fine-tune
  min_delta: 0.0

# Metacognitive controller (fields of dualmp.planners.dual.DualSettings).
dual:
  threshold: 1.0       # accept S1 when correctness >= threshold (1.0: strict success)
  # the budget rule: S2 is called when the budget left >= budget_factor x the expected S2
  # time = the time_quantile of the steps of the time_neighbours nearest (in difficulty)
  # successful fresh solves of that S2 on the train split (the bootstrap's, in
  # data/portfolio/{family}.parquet) x the S2's nominal wall ms per step (s2_step_ms: the
  # median ms per step of MPC's / CBF's successes in the paper-scale run, rounded): no
  # decision learns a wall time of this run (docs/dual.md)
  time_quantile: 0.5
  time_neighbours: 25
  budget_factor: 1.0
  s2_step_ms: {cbf: 1.2, mpc: 4.0}
  # (ours) S2 takes over where a rejected S1 rollout went wrong and hands back
  # to S1 (docs/dual.md); "restart" is the paper's S2-from-scratch.  Tuned on the
  # probe split (docs/results.md).
  handover: interleave
  monitor_first: false # S1's first attempt runs as in the paper; resumed S1 pieces are monitored
  progress_window: 80  # steps without progress_gain (m) of progress stop a resumed S1
  progress_gain: 0.3
  repair_steps: 40     # S2 steps per repair
  backoff_steps: 10    # S2 takes over this many steps before S1's best point
  max_repairs: 3       # hand-backs to S1; then S2 drives on while it progresses
  repair_budget: 1.0   # S2 repair steps past this x a fresh solve's: solve from the start
  # stop S1's first attempt once S2 (at deadline_pace m of route per step; MPC's
  # measured pace is 0.17) would need more than deadline_share of the steps left,
  # and never cut S1 later than S2 could still finish from (0: off)
  deadline_pace: 0.15
  deadline_share: 0.7

# Figures under reports/figures (paper appendix). quality_visuals: (family, eval index)
# pairs of the "Visualising Trajectory Quality" figure (the paper's: Bugtrap scenario 6;
# an index past the eval count is taken modulo it, and the figure says so);
# family_instance: the eval index each family figure shows (MPC beside DMP-MPC).
figures:
  quality_visuals: [[BT, 6]]
  family_instance: 0

# The generalisation matrix (reports/tables/generalisation.*): every
# teacher's base S1 of each family (and the generalist, trained on the pooled
# train splits of `families`) run on the first `eval_count` eval instances of
# every family, as the NN arm (`nn`), the dual arm (`dual`, S2 unchanged) and the
# dual arm with the MC overrides `guard` (the out-of-distribution guard,
# threshold chosen on the probe split: docs/results.md).  The reference is
# `dual`'s S2 alone from the main evaluation (the same instances).
generalisation:
  eval_count: 20
  nn: NN
  dual: DMP-MPC
  guard: {ood_threshold: 6.0}
