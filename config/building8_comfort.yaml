# The 8-room building of config/building8.yaml (the paper's Sec. 6 setup, S2 with 9 inputs per
# dimension) held in comfort for ever: a lasso plan. From [28, 30] °C every room is cooled 2 °C per
# period to [22, 24], held there for one more period, then kept in the comfort cell [20, 22] for ever
# (the cycle of one cell: invariance).
#
# Why this cell and not the paper's last one: the inputs only cool (u ∈ [-1, 0]), and a subsystem
# must assume its foreign inputs and unobserved rooms anywhere in their ranges. Room 6 is ventilated
# by 0.25 u8 too, so S2 must assume it cooled by up to a quarter of full ventilation that it does not
# control; with u6 = 0 its temperature can fall by about 0.9 °C per period at 25 °C, and no input
# can warm it. Of the cells [c, c+2]^8 of the grid, [20, 22]^8 is the only one every subsystem can
# hold (S2 cannot hold [22, 24] or above; S1, S4, S5 cannot hold [26, 28]); the paper's last cell
# (rooms 1, 2 in [26, 28], ..., 7, 8 in [20, 22]) is not invariant for S1, S2 and S4. 20-22 °C lies
# in the usual comfort range for occupied rooms (e.g. EN 16798-1 category II: 20-24 °C in the heating
# season). The dwell at [22, 24]: a reach box of T6 is about 1.2 °C wide after a period, so only the
# lower part of [22, 24] can be brought into [20, 22] in one step; one more period there lets the
# whole guaranteed region get there.
#
# Layout (2 x 4 grid; "|" and "-" are walls, "D" open doors):
#     1 D 3 D 5 | 7
#     |   |   D   D
#     2 D 4 D 6 | 8
format: agrefine/problem-1
name: building8_comfort
description: 8-room building held in the comfort cell [20, 22] °C for ever (lasso plan)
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
plan:                        # a lasso: the prefix, then the cycle repeated for ever
  prefix:
    - {T1: [28, 30], T2: [28, 30], T3: [28, 30], T4: [28, 30], T5: [28, 30], T6: [28, 30], T7: [28, 30], T8: [28, 30]}
    - {T1: [26, 28], T2: [26, 28], T3: [26, 28], T4: [26, 28], T5: [26, 28], T6: [26, 28], T7: [26, 28], T8: [26, 28]}
    - {T1: [24, 26], T2: [24, 26], T3: [24, 26], T4: [24, 26], T5: [24, 26], T6: [24, 26], T7: [24, 26], T8: [24, 26]}
    - {T1: [22, 24], T2: [22, 24], T3: [22, 24], T4: [22, 24], T5: [22, 24], T6: [22, 24], T7: [22, 24], T8: [22, 24]}
    - {T1: [22, 24], T2: [22, 24], T3: [22, 24], T4: [22, 24], T5: [22, 24], T6: [22, 24], T7: [22, 24], T8: [22, 24]}
  cycle:
    - {T1: [20, 22], T2: [20, 22], T3: [20, 22], T4: [20, 22], T5: [20, 22], T6: [20, 22], T7: [20, 22], T8: [20, 22]}
subsystems:
  - {name: S1, controlled: [T1, T3], observed: [],   inputs: [u1, u3], input_values: 5}
  - {name: S2, controlled: [T4, T6], observed: [],   inputs: [u4, u6], input_values: 9}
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
  input_search: guided       # monotone pruning + aimed guesses; 'ordered': first valid in input_order wins; 'aimed': fit over every step's boxes
  # split_dims: all          # default; 'overshoot': cut only the controlled dimensions where the best reach box leaves the target
  # refine_inputs: false     # default; true: add input midpoints at input gaps before splitting states
# controller:                # what the runtime applies (optional section)
#   choice: first            # default; 'min_cost': keep every valid input, apply the cheapest (bisect: 4 steps toward cheaper off-grid inputs)
#   cost: ventilation        # Σ|u_j| (default), or a mapping input -> weight: Σ w_j|u_j|
