# The 8-room building of config/building8_paper.yaml (Meyer & Dimarogonas, Sec. 6: 5 input values
# per dimension for every subsystem, where S2 fails on the hand-written plan) given a specification
# instead of a plan: from the cell [28, 30]^8 reach the comfort cell [20, 22]^8 and stay there for
# ever, never leaving X = [20, 30]^8 (every plan cell is a cell of its grid). The plan search derives
# candidate plans on the coarse abstraction, fewest periods first, and refines along them until one
# succeeds (README, "Specifications instead of plans"). One change from the paper: max_depth 5, not 4.
# With 4, S2 fails on every one of the first 40 derived plans; with 5, the first derived plan is solved
# while S2 still fails at step 0 of the hand-written plan (tests/agrefine/test_spec.py).
#
# Layout (2 x 4 grid; "|" and "-" are walls, "D" open doors):
#     1 D 3 D 5 | 7
#     |   |   D   D
#     2 D 4 D 6 | 8
format: agrefine/problem-1
name: building8_spec
description: the paper's 8-room building (5 input values everywhere) from a specification, not a plan
system:
  model: agrefine_sim.building:building
  params:
    rooms: [1, 2, 3, 4, 5, 6, 7, 8]
    doors: [[1, 3], [3, 5], [2, 4], [4, 6], [5, 6], [7, 8]]
    walls: [[1, 2], [3, 4], [5, 7], [6, 8]]
    exterior_walls: {1: 2, 2: 2, 3: 1, 4: 1, 5: 1, 6: 1, 7: 2, 8: 2}
    ventilation: {6: {6: 0.75, 8: 0.25}}   # room 6 is ventilated by 0.75 u6 + 0.25 u8
    a_door: 3.0e-5
    a_wall: 1.0e-5
    a_floor: 1.0e-5
    a_ceiling: 1.0e-5
    a_outside: 1.0e-5
    b: 2.0e-4
    c: 1.0e-13
    valid_above: 16.0        # monotone for room temperatures above the warmest underfloor air
sampling_period: 1800        # s
state_space: {lower: 20, upper: 30, cells: 5}      # °C, X = [20, 30]^8, 5 cells per dimension
inputs: {lower: -1, upper: 0}                      # ventilation (cooling), U = [-1, 0]^8
disturbances:                                      # w = (T_u, T_c, T_o, T_b), °C
  lower: [15, 26, 28, 37]
  upper: [16, 28, 30, 37]
spec:                      # the plan is derived: fewest periods first (see README, "Specifications instead of plans")
  start: {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30], T8: [28, 30]}
  reach: {T1: [20, 22], T2: [20, 22], T3: [20, 22], T4: [20, 22], T5: [20, 22], T6: [20, 22], T7: [20, 22], T8: [20, 22]}
  stay: true                 # hold the target for ever (a lasso: its cycle in [20, 22]^8)
  horizon: 12                # at most 12 periods (6 h) before the target
  max_plans: 8               # candidate plans refined before the search gives up
subsystems:
  - {name: S1, controlled: [T1, T3], observed: [],   inputs: [u1, u3], input_values: 5}
  - {name: S2, controlled: [T4, T6], observed: [],   inputs: [u4, u6], input_values: 5}
  - {name: S3, controlled: [T7, T8], observed: [],   inputs: [u7, u8], input_values: 5}
  - {name: S4, controlled: [T2],     observed: [T4], inputs: [u2],     input_values: 5}
  - {name: S5, controlled: [T5],     observed: [T6], inputs: [u5],     input_values: 5}
reach:
  method: monotone
  signs: model               # the model declares a cooperative structure; checked on samples
  rk4_steps: 10              # per sampling period: error < 2e-7 °C vs DOP853 (tests/agrefine/test_reach.py)
  margin: 1.0e-5             # °C added to every reach box for integration error (50x the RK4 error)
refinement:
  max_depth: 5               # refinements per plan cell (up to 32 per dimension); with the paper's 4 no
                             # derived plan succeeds for S2 (README), and at 5 the hand-written plan still fails
  split: 2                   # each invalid symbol splits in 2 per dimension
  queue: coarsest-oldest     # refine the coarsest candidate cell; ties: oldest last refinement
  input_order: grid          # the order inputs are tried in (and listed in controller files)
  input_search: guided       # monotone pruning + aimed guesses; 'ordered': first valid in input_order wins
