# The local controller of one subsystem at one plan step k: the partition of sigma^k into N
# symbols (boxes), each with the input the controller applies there (an invalid symbol has
# none). Boxes are over the d states Controller.modelled, inputs over the p inputs
# Controller.subsystem_inputs; every array is row-major.

uint32 k                   # the plan step, 0 <= k < r
float64[] cell_lo          # (d,) sigma^k on the modelled states: lower bounds
float64[] cell_hi          # (d,) upper bounds
float64[] lo               # (N*d,) the symbols' boxes, shape (N, d): lower bounds
float64[] hi               # (N*d,) upper bounds
uint32[] level             # (N,) how often each symbol's ancestors were split (0: the cell itself)
bool[] valid               # (N,) whether the symbol is valid, i.e. has an input
float64[] input            # (N*p,) shape (N, p): each symbol's input; NaN in the rows of invalid ones
# Controller.choice CHOICE_MIN_COST only (else both empty): every valid input of every symbol.
uint32[] input_set_start   # (N+1,) symbol i's valid inputs are rows input_set_start[i] ... input_set_start[i+1]-1 of input_sets
float64[] input_sets       # (M*p,) shape (M, p): those inputs, cheapest first for each symbol
float64[] inputs_added     # (A*p,) shape (A, p): inputs added to the grid at this step (input refinement's midpoints, min_cost's off-grid inputs); empty if none
