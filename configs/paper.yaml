# The paper's experiment settings ("High-performance Racing on Unmapped Tracks using Local
# Maps"), for every planner: pass with --config configs/paper.yaml.
#
# Only what the paper's runs set is written here; every other value is the planner's own
# default (defined once, in its parameter dataclass: `lmrace planners`, and the docstrings).
# The paper's result ids: LocalMapPP_mu60, FullStackPP_mu70, FollowTheGap_Std.
simulator:
  seed: 12345          # the start positions and the scan noise derive from it
planners:
  local-two-stage:
    mu: 0.6            # friction the local speed profile assumes (LocalMapPP_mu60)
  global-two-stage:
    mu: 0.7            # friction of the offline raceline's speed profile (FullStackPP_mu70)
    localisation: pf   # "full stack": the pose of a particle filter on the scan, not the true one
    pf:
      particles: 100   # the paper's filter: 100 particles ...
      beams: 45        # ... scoring 45 of the 1080 beams
  global-mpcc:
    mu: 0.7            # friction bound of the MPCC on the centre line (FullStackMPCC3_mu70)
    localisation: pf   # full stack, as the global two-stage planner
    pf:
      particles: 100
      beams: 45
  local-mpcc:
    mu: 0.6            # friction bound of the MPCC on the local map (LocalMPCC_mu60)
  centreline-pp:
    speed: 3.0         # the local-map study's reference driver (run id c1)
