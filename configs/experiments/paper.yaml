# The paper's whole evaluation, as `lmrace reproduce` runs it: every planner at the
# paper's settings (configs/paper.yaml: local planners at mu 0.6, global at 0.7) on aut,
# esp and gbr, 5 laps each; the local-map study (Table I); one profiled lap per planner on
# esp (the computation figure); the end-to-end agents trained on gbr. Planners lmrace does
# not have (not registered) are skipped and named in the report.
description: "The paper's evaluation: Table I, Table II and every figure"
config: ../paper.yaml
maps: [aut, esp, gbr]
laps: 5
seeds: [12345]
runs:
  - planner: local-two-stage
  - planner: global-two-stage
    set: [planner.localisation=pf]      # the paper's full stack: particle-filter pose
  - planner: ftg
  - planner: local-mpcc
  - planner: global-mpcc
    set: [planner.localisation=pf]
  - planner: td3                        # races the policy the train section makes
  - planner: sac
extract:
  maps: [aut, esp, gbr]
  laps: 1
profile:
  map: esp
train:
  map: gbr
  steps: 60000
  seed: 12345
  algos: [td3, sac]
