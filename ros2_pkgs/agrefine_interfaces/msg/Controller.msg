# The local controller of one subsystem i, the result of its refinement (Algorithm 1): for each
# plan step k < r the partition of sigma^k on the subsystem's states and each valid symbol's input.
# Topic agrefine/<subsystem>/controller: published once, latched (reliable, transient local,
# depth 1), as the body of a SignedEnvelope signed by <subsystem>; the coordinator composes the
# controllers only from signed ones. Typed form of the agrefine.controller/1 (choice 'first')
# and agrefine.controller/2 (choice 'min_cost') documents, and of the controller files.

string STATUS_SOLVED = "solved"     # every step has a valid symbol
string STATUS_FAILED = "failed"     # reason says why not
string CHOICE_FIRST = "first"       # input: the first valid input the search found
string CHOICE_MIN_COST = "min_cost" # input: the cheapest valid input, cost sum_j weights[j] * |u_j|

std_msgs/Header header          # stamp: publication (the node's clock: sim time under use_sim_time); frame_id ''

# The problem.
string problem_name            # the problem file's name
string problem_hash             # SHA-256 (hex) of the problem
string[] states                 # (n,) every state name, in the problem's order
string[] inputs                 # (m,) every input name, in the problem's order
string[] subsystems             # every subsystem's name
float64[] plan_lo               # ((r+1)*n,) the plan sigma^0 ... sigma^r, shape (r+1, n): lower bounds, in the units of the states
float64[] plan_hi               # ((r+1)*n,) upper bounds

# The subsystem.
string subsystem                # its name (the signer of the envelope)
string[] controlled             # the states it controls
string[] observed               # the states it only observes (others control them)
string[] modelled               # (d,) controlled and observed, in the problem's order: the dimensions of every box
string[] subsystem_inputs       # (p,) its inputs, in the order of every input vector
# Its input grid, one of two forms (the other empty):
float64[] input_values          # (M*p,) shape (M, p): the grid's inputs, listed
float64[] input_axes            # a product grid: the values of subsystem_inputs[0], then of [1], ...
uint32[] input_axis_sizes       # (p,) with input_axes: how many values each input has

# The refinement.
string status                   # STATUS_SOLVED or STATUS_FAILED
string reason                   # one line: why it failed; '' if solved
uint32[] refinement_sequence    # the plan steps whose partitions were split, in order
uint64 evaluations              # reachable-set evaluations
uint64 cache_hits               # evaluations the reach cache saved
float64 seconds                 # wall-clock seconds the refinement took
string choice                   # CHOICE_FIRST or CHOICE_MIN_COST
float64[] weights               # (p,) with CHOICE_MIN_COST: the cost weights, >= 0; else empty
ControllerStep[] steps          # (r,) the plan steps k = 0 ... r-1
