# Every track lmrace races on: the paper's three (aut, esp, gbr), the three generated ones
# (lmr1-3, bundled) and the 17 public F1TENTH tracks; the local and the global two-stage
# planner at mu 0.6 and 0.7, 5 laps each (lap 0 from the start pose, then random starts
# shared by both planners). `python -m benchmarks.all_tracks` races it and prints, per
# track and mu, both lap times, the gap, the lateral acceleration and the command changes.
description: "Local against global two-stage on every track, mu 0.6 and 0.7"
config: ../paper.yaml
maps: [aut, esp, gbr, lmr1, lmr2, lmr3, Austin, BrandsHatch, Catalunya, Hockenheim, IMS,
       Melbourne, Montreal, MoscowRaceway, Nuerburgring, Sakhir, SaoPaulo, Sepang, Shanghai,
       Silverstone, Sochi, Spa, YasMarina]
laps: 5
seeds: [12345]
runs:
  - planner: local-two-stage
    set: [planner.mu=0.6]
  - planner: global-two-stage
    set: [planner.mu=0.6]
  - planner: local-two-stage
    set: [planner.mu=0.7]
  - planner: global-two-stage
    set: [planner.mu=0.7]
