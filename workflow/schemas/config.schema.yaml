$schema: "https://json-schema.org/draft/2020-12/schema"
description: >-
  dualmp workflow configuration (config/config.yaml; overlays such as
  config/test.yaml and `--config` values are merged on top).  Strict: every
  object lists its keys (additionalProperties: false), so a misspelt key fails
  at DAG build, named with its closest valid spelling.  The solver and
  training sections list the fields of the dataclasses they configure
  (tests/test_config.py keeps them in step).  The S1 planner options and the
  MC settings have their defaults here (`default`) where config/config.yaml
  does not list them, and their value checks here only: the dataclasses
  (dualmp.planners.s1_options.S1Options, dualmp.planners.dual.DualSettings)
  check themselves against these sections.
type: object
additionalProperties: false
definitions:
  tau: {type: number, minimum: 0, maximum: 1}
  s1_model:
    type: object
    additionalProperties: false
    description: "fields of dualmp.learning.architecture.ModelConfig"
    properties:
      context_len: {type: integer, minimum: 1}
      grid_n: {type: integer, minimum: 1}
      dyn_dim: {type: integer, minimum: 1}
      goal_dim: {type: integer, minimum: 1}
      conv_channels:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 3
        maxItems: 3
      kernel: {type: integer, minimum: 1}
      sit_width: {type: integer, minimum: 1}
      dyn_width: {type: integer, minimum: 1}
      goal_width: {type: integer, minimum: 1}
      hidden: {type: integer, minimum: 1}
      dropout: {type: number, minimum: 0, exclusiveMaximum: 1}
      hold: {type: integer, minimum: 1}
      subgoal:
        type: number
        minimum: 0
        description: "(ours) m: the goal input is the point this far ahead along the guidance route (0: the goal, the paper)"
  range:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  posrange:
    type: array
    items: {type: number, exclusiveMinimum: 0}
    minItems: 2
    maxItems: 2
  intrange:
    type: array
    items: {type: integer, minimum: 0}
    minItems: 2
    maxItems: 2
  bounds:
    type: array
    items: {type: number}
    minItems: 4
    maxItems: 4
  point:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  goal_tol: {type: number, exclusiveMinimum: 0}
  # (ours) early stopping of S1 training (dualmp.learning.epochs.stop_epoch)
  patience:
    type: [integer, "null"]
    minimum: 0
    description: >-
      stop training after this many epochs in a row without a validation improvement
      of at least min_delta; `epochs` stays the maximum and the best-validation
      checkpoint is kept; null or 0: every epoch
  min_delta:
    type: number
    minimum: 0
    description: "the validation-loss decrease that counts as an improvement for patience (0: any decrease)"
  # (ours) constant-size fine-tuning epochs (dualmp.learning.dagger.constant_mixture)
  epoch_size:
    type: [number, "null"]
    exclusiveMinimum: 0
    description: >-
      rows every fine-tuning epoch draws, as a multiple of the bootstrap rows: the
      newest round's (block's) relabels, a replay sample of the earlier ones' and of
      the bootstrap rows; null: as many rows as there are so far, so the epochs grow
      round by round
  replay_old:
    type: number
    minimum: 0
    maximum: 1
    description: "with epoch_size: the earlier rounds' (blocks') share of the relabel rows an epoch draws; the rest are the newest's"
  regimes:
    type: array
    minItems: 1
    items: {enum: [sink, rotate_cw, rotate_ccw, weak_shear]}
  split:
    type: object
    additionalProperties: false
    required: [count, seed]
    properties:
      count: {type: integer, minimum: 0}
      seed: {type: integer, minimum: 0}
  # Every family lists the common keys (bounds, start, goal, goal_tol,
  # regimes) itself: with explicit properties, additionalProperties: false can
  # name a misspelt key (an allOf of shared parts could not).
  boxes:
    type: object
    additionalProperties: false
    required: [bounds, start, goal, goal_tol, regimes, n_boxes, side, center_range, keep_start_goal, keep_between]
    properties:
      bounds: {$ref: "#/definitions/bounds"}
      start: {$ref: "#/definitions/point"}
      goal: {$ref: "#/definitions/point"}
      goal_tol: {$ref: "#/definitions/goal_tol"}
      regimes: {$ref: "#/definitions/regimes"}
      n_boxes: {$ref: "#/definitions/intrange"}
      side: {$ref: "#/definitions/posrange"}
      center_range: {$ref: "#/definitions/range"}
      keep_start_goal: {type: number, minimum: 0}
      keep_between: {type: number, minimum: 0}
      place_tries: {type: integer, minimum: 1}
  drift_sink:
    type: object
    additionalProperties: false
    required: [a, b, s]
    properties: {a: {$ref: "#/definitions/range"}, b: {$ref: "#/definitions/range"}, s: {$ref: "#/definitions/range"}}
  drift_rotate:
    type: object
    additionalProperties: false
    required: [d, omega]
    properties: {d: {$ref: "#/definitions/range"}, omega: {$ref: "#/definitions/range"}}
required: [families, splits, max_draws, robot, drift, family_params, s2, s1, continual, evaluate, dual, configurations]
properties:
  families:
    type: array
    minItems: 1
    uniqueItems: true
    items: {enum: [LS, DC, SW, MB, LSM, BT]}
  splits:
    type: object
    additionalProperties: false
    required: [train, eval, probe]
    properties:
      train: {$ref: "#/definitions/split"}
      eval: {$ref: "#/definitions/split"}
      probe: {$ref: "#/definitions/split"}
  max_draws: {type: integer, minimum: 1}
  figures:
    type: object
    additionalProperties: false
    description: "reports/figures settings: the quality-visuals (family, eval index) pairs and the family figures' eval index"
    properties:
      quality_visuals:
        type: array
        items:
          type: array
          prefixItems: [{enum: [LS, DC, SW, MB, LSM, BT]}, {type: integer, minimum: 0}]
          minItems: 2
          maxItems: 2
      family_instance: {type: integer, minimum: 0}
  robot:
    type: object
    additionalProperties: false
    required: [body_radius, u_max, dt, horizon]
    properties:
      body_radius: {type: number, exclusiveMinimum: 0}
      u_max: {type: number, exclusiveMinimum: 0}
      dt: {type: number, exclusiveMinimum: 0}
      horizon: {type: integer, minimum: 1}
  drift:
    type: object
    additionalProperties: false
    required: [sink, rotate_cw, rotate_ccw, weak_shear]
    properties:
      sink: {$ref: "#/definitions/drift_sink"}
      rotate_cw: {$ref: "#/definitions/drift_rotate"}
      rotate_ccw: {$ref: "#/definitions/drift_rotate"}
      weak_shear: {$ref: "#/definitions/drift_sink"}
  family_params:
    type: object
    additionalProperties: false
    required: [LS, DC, SW, MB, LSM, BT]
    properties:
      LS: {$ref: "#/definitions/boxes"}
      DC: {$ref: "#/definitions/boxes"}
      SW:
        type: object
        additionalProperties: false
        required: [bounds, start, goal, goal_tol, regimes, n_walls, rows, thickness, gap_width, gap_offset]
        properties:
          bounds: {$ref: "#/definitions/bounds"}
          start: {$ref: "#/definitions/point"}
          goal: {$ref: "#/definitions/point"}
          goal_tol: {$ref: "#/definitions/goal_tol"}
          regimes: {$ref: "#/definitions/regimes"}
          n_walls: {$ref: "#/definitions/intrange"}
          rows: {type: array, items: {type: number}, minItems: 1}
          thickness: {$ref: "#/definitions/posrange"}
          gap_width: {$ref: "#/definitions/posrange"}
          gap_offset: {$ref: "#/definitions/range"}
      MB:
        type: object
        additionalProperties: false
        required: [bounds, start, goal, goal_tol, regimes, thickness, vertical_x, v_gap, horizontal_y, p_horizontal, h_gap, gap_center]
        properties:
          bounds: {$ref: "#/definitions/bounds"}
          start: {$ref: "#/definitions/point"}
          goal: {$ref: "#/definitions/point"}
          goal_tol: {$ref: "#/definitions/goal_tol"}
          regimes: {$ref: "#/definitions/regimes"}
          thickness: {type: number, exclusiveMinimum: 0}
          vertical_x: {type: array, items: {type: number}}
          v_gap: {$ref: "#/definitions/posrange"}
          horizontal_y: {type: array, items: {type: number}}
          p_horizontal: {type: number, minimum: 0, maximum: 1}
          h_gap: {$ref: "#/definitions/posrange"}
          gap_center: {$ref: "#/definitions/range"}
      LSM:
        type: object
        additionalProperties: false
        required: [bounds, start, goal, goal_tol, regimes, rows, barrier_center, barrier_width, barrier_height, blocker_size, blocker_center, blocker_drop]
        properties:
          bounds: {$ref: "#/definitions/bounds"}
          start: {$ref: "#/definitions/point"}
          goal: {$ref: "#/definitions/point"}
          goal_tol: {$ref: "#/definitions/goal_tol"}
          regimes: {$ref: "#/definitions/regimes"}
          rows: {type: array, items: {type: number}, minItems: 1}
          barrier_center: {$ref: "#/definitions/range"}
          barrier_width: {$ref: "#/definitions/posrange"}
          barrier_height: {$ref: "#/definitions/posrange"}
          blocker_size: {$ref: "#/definitions/posrange"}
          blocker_center: {$ref: "#/definitions/range"}
          blocker_drop: {$ref: "#/definitions/range"}
      BT:
        type: object
        additionalProperties: false
        required: [bounds, start, goal, goal_tol, regimes, side, thickness, center_x, center_y, opening]
        properties:
          bounds: {$ref: "#/definitions/bounds"}
          start: {$ref: "#/definitions/point"}
          goal: {$ref: "#/definitions/point"}
          goal_tol: {$ref: "#/definitions/goal_tol"}
          regimes: {$ref: "#/definitions/regimes"}
          side: {$ref: "#/definitions/posrange"}
          thickness: {$ref: "#/definitions/posrange"}
          center_x: {$ref: "#/definitions/range"}
          center_y: {$ref: "#/definitions/range"}
          opening: {$ref: "#/definitions/posrange"}
  s2:
    type: object
    additionalProperties: false
    required: [timeout_s, bootstrap_shards, cbf, mpc]
    properties:
      timeout_s: {type: number, exclusiveMinimum: 0}
      bootstrap_shards: {type: integer, minimum: 1}
      cbf:
        type: object
        additionalProperties: false
        description: "fields of dualmp.planners.cbf.CBFSettings"
        properties:
          barrier: {enum: [distance, superellipse]}
          exponent: {type: number, exclusiveMinimum: 0}
          margin: {type: number, minimum: 0}
          adapt_margin: {type: boolean}
          min_margin: {type: number, minimum: 0}
          tight_margin: {type: number, exclusiveMinimum: 0}
          condition: {enum: [discrete, continuous]}
          gamma: {type: number, exclusiveMinimum: 0}
          lookahead: {type: number, exclusiveMinimum: 0}
          speed: {type: number, exclusiveMinimum: 0}
          route_clearance: {type: number, minimum: 0}
          cover_eps: {type: number, minimum: 0}
          bounds_margin: {type: number, minimum: 0}
          slack_weight: {type: number, exclusiveMinimum: 0}
          constraint_tol: {type: number, exclusiveMinimum: 0}
          row_eps: {type: number, minimum: 0}
      mpc:
        type: object
        additionalProperties: false
        description: "solver plus the fields of dualmp.planners.mpc.MPCSettings"
        properties:
          solver: {enum: [fatrop, ipopt, sqp_rti]}
          horizon: {type: integer, minimum: 1}
          du_max: {type: number, exclusiveMinimum: 0}
          w_pos: {type: number, minimum: 0}
          w_u: {type: number, minimum: 0}
          w_du: {type: number, minimum: 0}
          w_term: {type: number, minimum: 0}
          obstacle_model: {enum: [distance, superellipse]}
          margin: {type: number, minimum: 0}
          inflate: {type: number, minimum: 0}
          exponent: {type: integer, minimum: 2}
          w_clear: {type: number, minimum: 0}
          clear_extra: {type: number, minimum: 0}
          n_obstacles: {type: integer, minimum: 0}
          w_slack_l1: {type: number, minimum: 0}
          w_slack_l2: {type: number, minimum: 0}
          ref_spacing: {type: number, exclusiveMinimum: 0}
          route_clearance: {type: number, minimum: 0}
          bounds_margin: {type: number, minimum: 0}
          replan_deviation: {type: number, exclusiveMinimum: 0}
          replan_every: {type: integer, minimum: 1}
          stall_steps: {type: integer, minimum: 1}
          stall_progress: {type: number, minimum: 0}
          max_iter: {type: integer, minimum: 1}
          tol: {type: number, exclusiveMinimum: 0}
          mu_init: {type: number, exclusiveMinimum: 0}
          rti_iters: {type: integer, minimum: 1}
          rti_qpsol: {enum: [hpipm, qrqp, osqp]}
          max_fallback: {type: integer, minimum: 0}
          rescue_du_max: {type: number, exclusiveMinimum: 0}
          rescue_cap: {type: boolean}
          safety_check: {type: boolean}
          soften: {type: boolean}
          soft_floor: {type: number, minimum: 0}
          soft_growth: {type: number, minimum: 0}
          soft_trigger: {type: number, minimum: 0}
          route_gap: {type: number, minimum: 0}
          escape: {type: boolean}
          jit: {type: boolean}
          jit_flags: {type: string}
  s1:
    type: object
    additionalProperties: false
    required: [train]
    properties:
      follower:
        type: object
        additionalProperties: false
        required: [speed, lookahead, hold]
        description: "(ours) the route follower, S1 with no learning (dualmp.planners.follower.FollowerSettings)"
        properties:
          speed: {type: number, exclusiveMinimum: 0, description: "m/s along the guidance route"}
          lookahead: {type: number, exclusiveMinimum: 0, description: "m: the carrot's distance ahead of the robot's projection"}
          hold: {type: integer, minimum: 1, description: "steps each control is held"}
      planner:
        type: object
        additionalProperties: false
        description: "run-time options of dualmp.planners.neural.NeuralPlanner (dualmp.planners.s1_options.S1Options)"
        properties:
          capture_radius: {type: number, minimum: 0}
          escape: {type: boolean, default: true}
          progress_window: {type: [integer, "null"], minimum: 1, default: null}
          progress_distance: {type: number, minimum: 0, default: 0.25}
          comfort_margin: {type: number, minimum: 0, default: 0.0}
          comfort_patience: {type: [integer, "null"], minimum: 0, default: null}
      dagger:
        type: object
        additionalProperties: false
        description: "(ours) DAgger rounds on the train split before evaluation (dualmp.learning.dagger)"
        properties:
          rounds: {type: integer, minimum: 0}
          states: {type: integer, minimum: 1}
          include_start: {type: boolean}
          replay: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          epoch_size: {$ref: "#/definitions/epoch_size"}
          replay_old: {$ref: "#/definitions/replay_old"}
          epochs: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          patience: {$ref: "#/definitions/patience"}
          min_delta: {$ref: "#/definitions/min_delta"}
      variants:
        type: object
        description: "(ours) S1 model variants trained beside the default: name -> fields of ModelConfig over s1.train.model (dualmp.learning.variants)"
        # a path component (data/models/{family}/{teacher}-{variant}/) and a wildcard value
        propertyNames: {pattern: "^[a-z0-9]+$"}
        additionalProperties: {$ref: "#/definitions/s1_model"}
      train:
        type: object
        additionalProperties: false
        description: "keys of dualmp.learning.train.DEFAULT_TRAIN_CONFIG"
        properties:
          epochs: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          weight_decay: {type: number, minimum: 0}
          batch_size: {type: integer, minimum: 1}
          val_fraction: {type: number, minimum: 0, exclusiveMaximum: 1}
          grad_clip: {type: number, exclusiveMinimum: 0}
          huber_delta: {type: number, exclusiveMinimum: 0}
          rollout_horizon: {type: integer, minimum: 1}
          rollout_every: {type: integer, minimum: 0}
          progress_fraction: {type: number, minimum: 0, maximum: 1}
          obs_margin: {type: number, minimum: 0}
          max_val_rollouts: {type: integer, minimum: 0}
          max_rows_per_epoch: {type: [integer, "null"], minimum: 1}
          patience: {$ref: "#/definitions/patience"}
          min_delta: {$ref: "#/definitions/min_delta"}
          seed: {type: integer, minimum: 0}
          weights:
            type: object
            additionalProperties: false
            description: "loss-term weights (dualmp.learning.losses.DEFAULT_WEIGHTS)"
            properties:
              u: {type: number, minimum: 0}
              x: {type: number, minimum: 0}
              dir: {type: number, minimum: 0}
              spd: {type: number, minimum: 0}
              prog: {type: number, minimum: 0}
              roll: {type: number, minimum: 0}
              smo: {type: number, minimum: 0}
              obs: {type: number, minimum: 0}
          model: {$ref: "#/definitions/s1_model"}
  continual:
    type: object
    additionalProperties: false
    required: [blocks, seed]
    description: "continual learning (Table 4): blocks of the eval split, DAgger relabels, fine-tuning"
    properties:
      blocks: {type: integer, minimum: 1}
      seed: {type: integer, minimum: 0}
      states: {type: integer, minimum: 1}
      include_start: {type: boolean}
      replay: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      epoch_size: {$ref: "#/definitions/epoch_size"}
      replay_old: {$ref: "#/definitions/replay_old"}
      epochs: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
      patience: {$ref: "#/definitions/patience"}
      min_delta: {$ref: "#/definitions/min_delta"}
  evaluate:
    type: object
    additionalProperties: false
    required: [shards]
    properties:
      shards: {type: integer, minimum: 1}
      # one job per (family, shard) solving every configuration, instance by instance
      per_family: {type: boolean}
  configurations:
    type: object
    minProperties: 1
    description: "the configuration registry (dualmp.configurations): name -> entry, null drops an entry"
    propertyNames: {pattern: "^[A-Za-z0-9]+(-[A-Za-z0-9]+)*$"}
    # each entry is checked by dualmp.configurations.registry at DAG build, strictly
    # (unknown fields rejected), with a message naming the configuration and the field
    additionalProperties: {type: [object, "null"]}
  generalisation:
    type: object
    additionalProperties: false
    description: "the generalisation matrix (dualmp.cross_family, reports/tables/generalisation.*)"
    properties:
      eval_count: {type: integer, minimum: 1, description: "the first N eval instances of each family"}
      families:
        type: array
        minItems: 1
        uniqueItems: true
        description: "the matrix's families, a subset of the run's (default: the run's)"
        items: {enum: [LS, DC, SW, MB, LSM, BT]}
      nn: {type: string, description: "the S1-alone configuration of the NN arm"}
      dual: {type: string, description: "the dual configuration of the DMP arms (its S2 alone is the reference)"}
      guard:
        type: object
        additionalProperties: false
        description: "MC overrides of the guarded DMP arm"
        properties:
          ood_threshold: {type: number, minimum: 0}
  ablation:
    type: array
    description: "configuration names, each adding one change to the one before (reports/tables/ablation.*)"
    minItems: 2
    uniqueItems: true
    items: {type: string}
  dual:
    type: object
    additionalProperties: false
    description: "fields of dualmp.planners.dual.DualSettings"
    properties:
      threshold: {type: number, exclusiveMinimum: 0, maximum: 1}
      time_quantile: {type: number, minimum: 0, maximum: 1}
      time_neighbours: {type: integer, minimum: 1}
      budget_factor: {type: number, exclusiveMinimum: 0}
      s2_step_ms:
        type: object
        additionalProperties: false
        description: "S2 (registry spelling) -> nominal wall ms per S2 control step (the budget rule's price)"
        properties: {cbf: {type: number, exclusiveMinimum: 0}, mpc: {type: number, exclusiveMinimum: 0}}
      handover: {enum: [restart, interleave]}
      repair_steps: {type: integer, minimum: 0}
      backoff_steps: {type: integer, minimum: 0}
      progress_window: {type: integer, minimum: 1}
      progress_gain: {type: number, minimum: 0}
      max_repairs: {type: integer, minimum: 0}
      repair_budget: {type: number, exclusiveMinimum: 0}
      monitor_first: {type: boolean}
      first_window: {type: integer, minimum: 0, default: 0}
      deadline_pace: {type: number, minimum: 0}
      deadline_share: {type: number, minimum: 0, maximum: 1}
      warm_confidence: {type: number, minimum: 0, default: 0.0}
      path_floor: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.0}
      quality_threshold: {type: number, minimum: 0, maximum: 1, default: 0.0}
      family_thresholds:
        type: object
        additionalProperties: false
        description: "family -> quality threshold, over quality_threshold"
        default: {}
        properties: {LS: {$ref: "#/definitions/tau"}, DC: {$ref: "#/definitions/tau"}, SW: {$ref: "#/definitions/tau"},
                     MB: {$ref: "#/definitions/tau"}, LSM: {$ref: "#/definitions/tau"}, BT: {$ref: "#/definitions/tau"}}
      clearance_floor: {type: number, minimum: 0, default: 0.0}
      quality_action: {enum: [escalate, polish], default: escalate}
      polish_gap: {type: number, exclusiveMinimum: 0, default: 0.2}
      polish_lead: {type: integer, minimum: 0, default: 5}
      polish_extra: {type: integer, minimum: 1, default: 30}
      polish_steps: {type: integer, minimum: 1, default: 200}
      ood_threshold: {type: number, minimum: 0, default: 0.0}
