# The DC-DC boost converter of SCOTS v0.2's examples/dcdc (Girard's example): two switching modes, the
# invariance of the safe set [1.15, 1.55] A x [5.45, 5.85] V, sampling period 0.5 s, no disturbance.
# The model is affine in each mode (sim/agrefine_sim/dcdc.py): reach.method auto takes `linear`, the
# exact hull of a box's image. One subsystem (two states, one input): the plan is invariance, the cycle
# of one cell, and the refinement splits only the invalid symbols next to the valid set
# (split_symbols: adjacent), so symbols stay coarse far from the invariant set's boundary.
format: agrefine/problem-1
name: dcdc
description: DC-DC boost converter (SCOTS' dcdc example), invariance of the safe set
system:
  model: agrefine_sim.dcdc:dcdc
  params: {xc: 70, xl: 3, rc: 0.005, rl: 0.05, ro: 1, vs: 1}
sampling_period: 0.5                               # s
state_space: {lower: [1.15, 5.45], upper: [1.55, 5.85], cells: [1, 1]}   # i_l (A), v_c (V)
inputs: {lower: [1], upper: [2]}                   # the switch mode: 1 or 2 (System.finite_inputs)
disturbances: {lower: [], upper: []}
plan:
  cycle:                                           # invariance: stay in the safe set for ever
    - {i_l: [1.15, 1.55], v_c: [5.45, 5.85]}
subsystems:
  - {name: C, controlled: [i_l, v_c], inputs: [mode], input_values: [[1, 2]]}
reach:
  method: auto
  margin: 1.0e-9                                   # exact up to rounding: a floor for the hull
refinement:
  max_depth: 9                                     # a symbol split 9 times at most: 0.4/512 = 0.00078 wide (SCOTS: 0.0005)
  split: 2
  split_symbols: adjacent
  input_search: exhaustive                         # two modes: both evaluated at once
  until: max_depth                                 # then on, to the finest symbols: the largest invariant set
