# The paper's Table II grid: every planner lmrace has, on aut, esp and gbr, 5 laps each
# (lap 0 from the start pose, then random starts shared by every planner). Each planner is
# raced at the paper's friction and at the other one, so every comparison with the paper
# can be made at equal mu.
description: "Table II: lap times of the two-stage, MPCC and Follow-The-Gap planners at both frictions"
config: ../paper.yaml
maps: [aut, esp, gbr]
laps: 5
seeds: [12345]
runs:
  - planner: local-two-stage
    set: [planner.mu=0.6]
  - planner: local-two-stage
    set: [planner.mu=0.7]
  - planner: global-two-stage
    set: [planner.mu=0.6]
  - planner: global-two-stage
    set: [planner.mu=0.7]
  - planner: global-mpcc
    set: [planner.mu=0.7]
  - planner: global-mpcc
    set: [planner.mu=0.6]
  - planner: local-mpcc
    set: [planner.mu=0.6]
  - planner: local-mpcc
    set: [planner.mu=0.7]
  - planner: ftg
