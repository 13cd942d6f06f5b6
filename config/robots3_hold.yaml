# config/robots3.yaml's three unicycles cross the room in their lanes, keeping their formation, and then
# park in the last column in formation for ever: a lasso plan (prefix: the first three columns; cycle:
# the last column, invariance). Each robot is one subsystem; a follower observes its leader's y.
#
# Two changes from robots3.yaml make a hold possible, each because the hold cannot be had without it:
# - Parking needs slow speeds, both ways: inputs v ∈ [-0.4, 1.4] m/s, input values {-0.2, 0, 0.2} m/s to
#   park and {0.8, 1, 1.2} to cross (× 5 turn rates). A unicycle that must keep moving (v ≥ 0.6) leaves
#   any bounded cell.
# - Each robot also keeps the centre of its marked lane (lanes, gain 0.2/s). Without it nothing pulls a
#   parked robot's y back against the lateral disturbance (±0.02 m/s): a unicycle can only move sideways by
#   driving, and the greatest fixed point of the last column is empty (computed independently on 16^3
#   symbols of robot 1: every layer of y is lost, pass after pass); a follower's formation term alone
#   pulls it towards its leader's y - 2, which may be its lane's edge.
#
# Room (x → across, 4 cells of 2 m; y ↑, one 2 m lane per robot):
#   y 4-6 | R1 → → → P |
#   y 2-4 | R2 → → → P |     P: parked for ever
#   y 0-2 | R3 → → → P |
#          0  2  4  6  8 m
format: agrefine/problem-1
name: robots3_hold
description: 3 unicycles cross a room in formation, then park in formation in the last column for ever
system:
  model: agrefine_sim.robots:robots
  params:
    names: [1, 2, 3]
    neighbours: {2: [1], 3: [2]}          # robot 2 follows robot 1, robot 3 follows robot 2
    offsets: {2: {1: -2.0}, 3: {2: -2.0}} # wanted y_i - y_j (m)
    k: 0.05                               # formation gain (1/s)
    lanes: {1: 5.0, 2: 3.0, 3: 1.0}       # each robot also keeps the centre of its marked lane (m) ...
    lane_gain: 0.2                        # ... with this gain (1/s)
sampling_period: 2                        # s
state_space:                              # (x, y, θ) per robot: m, m, rad
  lower: [0, 0, -0.3, 0, 0, -0.3, 0, 0, -0.3]
  upper: [8, 6, 0.3, 8, 6, 0.3, 8, 6, 0.3]
  cells: [4, 3, 1, 4, 3, 1, 4, 3, 1]
inputs:                                   # (v, ω) per robot: m/s, rad/s; slowly backwards too
  lower: [-0.4, -0.15, -0.4, -0.15, -0.4, -0.15]
  upper: [1.4, 0.15, 1.4, 0.15, 1.4, 0.15]
disturbances:                             # (w_x, w_y, w_θ) per robot: m/s, m/s, rad/s
  lower: [-0.02, -0.02, -0.01, -0.02, -0.02, -0.01, -0.02, -0.02, -0.01]
  upper: [0.02, 0.02, 0.01, 0.02, 0.02, 0.01, 0.02, 0.02, 0.01]
plan:                                     # a lasso: cross the room, then park in formation for ever
  prefix:
    - {x1: [0, 2], y1: [4, 6], th1: [-0.3, 0.3], x2: [0, 2], y2: [2, 4], th2: [-0.3, 0.3], x3: [0, 2], y3: [0, 2], th3: [-0.3, 0.3]}
    - {x1: [2, 4], y1: [4, 6], th1: [-0.3, 0.3], x2: [2, 4], y2: [2, 4], th2: [-0.3, 0.3], x3: [2, 4], y3: [0, 2], th3: [-0.3, 0.3]}
    - {x1: [4, 6], y1: [4, 6], th1: [-0.3, 0.3], x2: [4, 6], y2: [2, 4], th2: [-0.3, 0.3], x3: [4, 6], y3: [0, 2], th3: [-0.3, 0.3]}
  cycle:
    - {x1: [6, 8], y1: [4, 6], th1: [-0.3, 0.3], x2: [6, 8], y2: [2, 4], th2: [-0.3, 0.3], x3: [6, 8], y3: [0, 2], th3: [-0.3, 0.3]}
subsystems:    # input values per robot: 6 speeds (m/s: three to park, three to cross) x 5 turn rates (rad/s)
  - {name: R1, controlled: [x1, y1, th1], observed: [],   inputs: [v1, om1], input_values: [[-0.2, 0, 0.2, 0.8, 1.0, 1.2], [-0.15, -0.075, 0, 0.075, 0.15]]}
  - {name: R2, controlled: [x2, y2, th2], observed: [y1], inputs: [v2, om2], input_values: [[-0.2, 0, 0.2, 0.8, 1.0, 1.2], [-0.15, -0.075, 0, 0.075, 0.15]]}
  - {name: R3, controlled: [x3, y3, th3], observed: [y2], inputs: [v3, om3], input_values: [[-0.2, 0, 0.2, 0.8, 1.0, 1.2], [-0.15, -0.075, 0, 0.075, 0.15]]}
reach:
  method: auto              # not monotone, gives Jacobian bounds (System.jacobian_bounds): growth_bound
  rk4_steps: 10             # per sampling period
  margin: 1.0e-4            # m, rad added to every reach box for integration error
refinement:
  max_depth: 4
  split: 2
  queue: coarsest-oldest
  input_order: grid
  input_search: guided      # no ruling out for non-monotone methods: the predicted best input first
