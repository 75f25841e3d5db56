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
  centreline-pp:
    speed: 3.0         # the local-map study's reference driver (run id c1)
