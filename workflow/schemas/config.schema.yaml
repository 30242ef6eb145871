$schema: "https://json-schema.org/draft/2020-12/schema"
description: dualmp workflow configuration (config/config.yaml; overlays such as config/test.yaml are merged on top)
type: object
definitions:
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
  common:
    type: object
    required: [bounds, start, goal, goal_tol, regimes]
    properties:
      bounds: {$ref: "#/definitions/bounds"}
      start: {$ref: "#/definitions/point"}
      goal: {$ref: "#/definitions/point"}
      goal_tol: {type: number, exclusiveMinimum: 0}
      regimes: {$ref: "#/definitions/regimes"}
  s1_planner:
    type: object
    additionalProperties: false
    description: "run-time options of dualmp.planners.neural.NeuralPlanner"
    properties:
      capture_radius: {type: number, minimum: 0}
      escape: {type: boolean}
      progress_window: {type: [integer, "null"], minimum: 1}
      progress_distance: {type: number, minimum: 0}
      comfort_margin: {type: number, minimum: 0}
      comfort_patience: {type: [integer, "null"], minimum: 0}
  boxes:
    allOf:
      - $ref: "#/definitions/common"
      - type: object
        required: [n_boxes, side, center_range, keep_start_goal, keep_between]
        properties:
          n_boxes: {$ref: "#/definitions/intrange"}
          side: {$ref: "#/definitions/posrange"}
          center_range: {$ref: "#/definitions/range"}
          keep_start_goal: {type: number, minimum: 0}
          keep_between: {type: number, minimum: 0}
          place_tries: {type: integer, minimum: 1}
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
      sink:
        type: object
        required: [a, b, s]
        properties: {a: {$ref: "#/definitions/range"}, b: {$ref: "#/definitions/range"}, s: {$ref: "#/definitions/range"}}
      rotate_cw:
        type: object
        required: [d, omega]
        properties: {d: {$ref: "#/definitions/range"}, omega: {$ref: "#/definitions/range"}}
      rotate_ccw:
        type: object
        required: [d, omega]
        properties: {d: {$ref: "#/definitions/range"}, omega: {$ref: "#/definitions/range"}}
      weak_shear:
        type: object
        required: [a, b, s]
        properties: {a: {$ref: "#/definitions/range"}, b: {$ref: "#/definitions/range"}, s: {$ref: "#/definitions/range"}}
  family_params:
    type: object
    additionalProperties: false
    required: [LS, DC, SW, MB, LSM, BT]
    properties:
      LS: {$ref: "#/definitions/boxes"}
      DC: {$ref: "#/definitions/boxes"}
      SW:
        allOf:
          - $ref: "#/definitions/common"
          - type: object
            required: [n_walls, rows, thickness, gap_width, gap_offset]
            properties:
              n_walls: {$ref: "#/definitions/intrange"}
              rows: {type: array, items: {type: number}, minItems: 1}
              thickness: {$ref: "#/definitions/posrange"}
              gap_width: {$ref: "#/definitions/posrange"}
              gap_offset: {$ref: "#/definitions/range"}
      MB:
        allOf:
          - $ref: "#/definitions/common"
          - type: object
            required: [thickness, vertical_x, v_gap, horizontal_y, p_horizontal, h_gap, gap_center]
            properties:
              thickness: {type: number, exclusiveMinimum: 0}
              vertical_x: {type: array, items: {type: number}}
              v_gap: {$ref: "#/definitions/posrange"}
              horizontal_y: {type: array, items: {type: number}}
              p_horizontal: {type: number, minimum: 0, maximum: 1}
              h_gap: {$ref: "#/definitions/posrange"}
              gap_center: {$ref: "#/definitions/range"}
      LSM:
        allOf:
          - $ref: "#/definitions/common"
          - type: object
            required: [rows, barrier_center, barrier_width, barrier_height, blocker_size, blocker_center, blocker_drop]
            properties:
              rows: {type: array, items: {type: number}, minItems: 1}
              barrier_center: {$ref: "#/definitions/range"}
              barrier_width: {$ref: "#/definitions/posrange"}
              barrier_height: {$ref: "#/definitions/posrange"}
              blocker_size: {$ref: "#/definitions/posrange"}
              blocker_center: {$ref: "#/definitions/range"}
              blocker_drop: {$ref: "#/definitions/range"}
      BT:
        allOf:
          - $ref: "#/definitions/common"
          - type: object
            required: [side, thickness, center_x, center_y, opening]
            properties:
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
      cbf: {type: object, description: "fields of dualmp.planners.cbf.CBFSettings"}
      mpc:
        type: object
        description: "solver (fatrop | ipopt | sqp_rti) plus fields of dualmp.planners.mpc.MPCSettings"
        properties:
          solver: {enum: [fatrop, ipopt, sqp_rti]}
  s1:
    type: object
    additionalProperties: false
    required: [train]
    properties:
      planner: {$ref: "#/definitions/s1_planner"}
      dagger:
        type: object
        additionalProperties: false
        description: "(ours) DAgger rounds on the train split before evaluation (dualmp.learning.dagger)"
        properties:
          rounds: {type: integer, minimum: 0}
          states: {type: integer, minimum: 1}
          include_start: {type: boolean}
          replay: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          epochs: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
      train:
        type: object
        description: "options of dualmp.learning.train.DEFAULT_TRAIN_CONFIG (epochs, lr, weights, ...)"
        properties:
          epochs: {type: integer, minimum: 1}
          lr: {type: number, exclusiveMinimum: 0}
          batch_size: {type: integer, minimum: 1}
          seed: {type: integer, minimum: 0}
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
      epochs: {type: integer, minimum: 1}
      lr: {type: number, exclusiveMinimum: 0}
  evaluate:
    type: object
    additionalProperties: false
    required: [shards]
    properties:
      shards: {type: integer, minimum: 1}
  configurations:
    type: object
    minProperties: 1
    description: "the configuration registry (dualmp.configurations): name -> entry, null drops an entry"
    propertyNames: {pattern: "^[A-Za-z0-9]+(-[A-Za-z0-9]+)*$"}
    # each entry is checked by dualmp.configurations.registry at DAG build, strictly
    # (unknown fields rejected), with a message naming the configuration and the field
    additionalProperties: {type: [object, "null"]}
  ablation:
    type: array
    description: "configuration names, each adding one change to the one before (reports/tables/ablation.*)"
    minItems: 2
    uniqueItems: true
    items: {type: string}
  dual:
    type: object
    additionalProperties: false
    properties:
      threshold: {type: number, exclusiveMinimum: 0, maximum: 1}
      time_quantile: {type: number, minimum: 0, maximum: 1}
      time_neighbours: {type: integer, minimum: 1}
      budget_factor: {type: number, exclusiveMinimum: 0}
      handover: {enum: [restart, interleave]}
      repair_steps: {type: integer, minimum: 0}
      backoff_steps: {type: integer, minimum: 0}
      progress_window: {type: integer, minimum: 1}
      progress_gain: {type: number, minimum: 0}
      max_repairs: {type: integer, minimum: 0}
      repair_budget: {type: number, exclusiveMinimum: 0}
      monitor_first: {type: boolean}
      first_window: {type: integer, minimum: 0}
      deadline_pace: {type: number, minimum: 0}
      deadline_share: {type: number, minimum: 0, maximum: 1}
      path_floor: {type: number, minimum: 0, exclusiveMaximum: 1}
      quality_threshold: {type: number, minimum: 0, maximum: 1}
      family_thresholds:
        type: object
        description: "family -> quality threshold, over quality_threshold"
        additionalProperties: {type: number, minimum: 0, maximum: 1}
      clearance_floor: {type: number, minimum: 0}
      quality_action: {enum: [escalate, polish]}
      polish_gap: {type: number, exclusiveMinimum: 0}
      polish_lead: {type: integer, minimum: 0}
      polish_extra: {type: integer, minimum: 1}
      polish_steps: {type: integer, minimum: 1}
