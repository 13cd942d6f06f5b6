# One event of a subsystem's refinement (Algorithm 1), live. Topic agrefine/<subsystem>/progress
# (reliable, volatile, depth 100), unsigned: for people and tools. Typed form of the JSON
# progress events. The fields an event does not use are 0 or ''.

string EVENT_VALID_SETS = "valid_sets"        # Algorithm 2 at step k: valid of symbols are valid
string EVENT_REFINE = "refine"                # the partition of step k was split: symbols now
string EVENT_REFINE_INPUTS = "refine_inputs"  # input values were added at step k: inputs now
string EVENT_INPUT_SETS = "input_sets"        # choice min_cost, step k: entries valid (symbol, input) pairs over symbols valid symbols, cheaper of them given a cheaper off-grid input
string EVENT_DONE = "done"                    # the refinement ended: status, reason, seconds

std_msgs/Header header   # stamp: when the event happened (the node's clock); frame_id ''
string subsystem         # the subsystem's name
string event             # one of EVENT_*
uint32 k                 # the plan step (every event but EVENT_DONE)
uint32 symbols           # valid_sets, refine: symbols of the partition of sigma^k; input_sets: its valid symbols
uint32 valid             # valid_sets: how many of them are valid
uint32 inputs            # refine_inputs: input values of step k now
uint32 entries           # input_sets: valid (symbol, input) pairs
uint32 cheaper           # input_sets: symbols given a cheaper off-grid input
uint64 evaluations       # reachable-set evaluations so far
uint32 refinements       # partition splits so far
string status            # done: 'solved' or 'failed'
string reason            # done: why it failed; '' if solved
float64 seconds          # done: wall-clock seconds of the refinement
