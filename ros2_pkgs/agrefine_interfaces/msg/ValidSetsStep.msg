# The valid set V_i^k of one subsystem i at one plan step k: the valid symbols (boxes) of the
# partition of the cell sigma^k, i.e. those from which one input keeps every successor in
# V_i^(k+1) (in sigma^r at k = r - 1), each with that input. Boxes are over the d states
# ValidSets.dims, inputs over the p inputs ValidSets.inputs; both arrays row-major.

uint32 k              # the plan step, 0 <= k < r
float64[] cell_lo     # (d,) sigma^k on the subsystem's states: lower bounds
float64[] cell_hi     # (d,) upper bounds
uint32 symbols        # symbols of the partition of sigma^k, valid or not
uint32 valid          # V, the valid symbols listed below
float64[] lo          # (V*d,) the valid symbols' boxes, shape (V, d): lower bounds
float64[] hi          # (V*d,) upper bounds
float64[] input       # (V*p,) shape (V, p): the input the controller applies in each valid symbol
