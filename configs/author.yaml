# Author parity: every switch that makes lmrace behave as the paper author's code did,
# bugs included, in one place. Pass with --config configs/author.yaml to compare a faithful
# run with lmrace's defaults (which fix those bugs). Each line names what it restores.
#
# Not reproducible by a switch (lmrace keeps the fix): the asymmetric collision footprint
# of the article-era simulator, its LiDAR overshoot of ~0.025 m and 2000-bin beam
# directions, its lap cut-off at 99.5 % progress, and FTG's smoothing before clipping and
# one-beam-lopsided bubble.
simulator:
  edge_points: 0              # collisions tested at the body's four corners only
planners:
  local-two-stage:
    end_speed: free           # the end of the visible map assumed drivable at v_max (8 m/s)
    start_anchor: centreline  # the path pinned to the first local centre point, behind the car
    steer_cap_accel: 0.0      # no steering speed cap ...
    steer_cap_share: null     # ... at any friction
    lookahead_const: 0.3      # pure-pursuit lookahead 0.3 + 1.6 v / 8 m
    lookahead_speed: 0.2
    consistency_weight: 0.0   # every path planned afresh, with no pull to the previous one
    map_memory: false         # every map from its own scan alone
    speed_headroom: 0.0       # the speed command free to run ahead of the car
    speed_filter: 0.0         # the speed command as planned, step by step
    hidden_corner: 0.0        # the line planned on the visible map alone
    clearance_reach: 0.0      # the corridor as the map's normals measure it
    qp_retries: 0             # a failed QP falls back at once, unrepaired
    localmap:
      wall_choice: first_last   # first candidate wall on the right, last on the left
      arclength_window: 1       # raw chord lengths (noise inflates the walls' length)
      clip_short_ends: false    # visible run ended by the width test only
      w_max: 2.5                # pairs from 2.5 m apart are not visible track
      width_source: nominal     # the unseen wall projected at the nominal 1.8 m
  global-two-stage:
    cost_form: tph            # the QP cost with the doubled linear term of TPH's code
    profile: open             # speed profile from v_max, closing element skipped
    speed_preview: 0.0        # the speed command read at the car
    join_distance: 0.0        # steer straight onto the raceline from the start
    wall_margin: null         # the nominal corridor, however close it runs to a wall
    pf:                       # his particle filter (with planner.localisation=pf)
      beam_angles: author       # beams 24 j modelled at -2.35 + j 4.7/44 rad (0.10 rad off)
      turn_rate: steering       # yaw rate v tan(delta) / L from the commanded steering
      motion_std: [0.05, 0.05, 0.05]  # isotropic motion noise per period
      resample_threshold: 1.0   # resampled every step
      lost_steps: 0             # no recovery
  ftg:
    gap_rule: leftmost        # the first wide-enough gap from the left, not the best
    obstacle_range: 0.0       # only the bubble makes obstacles
    lateral_accel: 0.0        # the step speed rule (3 / 5 / 5 m/s on the steering angle)
