# The 8-room building exactly as in Meyer & Dimarogonas (Sec. 6): 5 input values per dimension
# for every subsystem. With the sound operator, S2 cannot be solved (see docs/models.md).
#
# Layout (2 x 4 grid; "|" and "-" are walls, "D" open doors):
#     1 D 3 D 5 | 7
#     |   |   D   D
#     2 D 4 D 6 | 8
format: agrefine/problem-1
name: building8_paper
description: 8-room building exactly as in the paper (5 input values per dimension everywhere)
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
plan:
  - {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30], T8: [28, 30]}
  - {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [26, 28], T8: [26, 28]}
  - {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [26, 28], T6: [26, 28], T7: [24, 26], T8: [24, 26]}
  - {T1: [28, 30], T2: [28, 30], T3: [26, 28], T4: [26, 28], T5: [24, 26], T6: [24, 26], T7: [22, 24], T8: [22, 24]}
  - {T1: [26, 28], T2: [26, 28], T3: [24, 26], T4: [24, 26], T5: [22, 24], T6: [22, 24], T7: [20, 22], T8: [20, 22]}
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
  max_depth: 4               # refinements per plan cell (a coarse cell splits into up to 16 per dimension)
  split: 2                   # each invalid symbol splits in 2 per dimension
  queue: coarsest-oldest     # refine the coarsest candidate cell; ties: oldest last refinement
  input_order: grid          # the order inputs are tried in (and listed in controller files)
  input_search: guided       # monotone pruning + aimed guesses; 'ordered': first valid in input_order wins
