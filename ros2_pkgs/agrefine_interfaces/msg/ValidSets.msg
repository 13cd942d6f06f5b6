# The valid sets V_i^0 ... V_i^(r-1) of one subsystem i once its refinement (Algorithm 1) ended.
# Topic agrefine/<subsystem>/valid_sets: published once, latched (reliable, transient local,
# depth 1), unsigned: for people and tools, no node acts on it (the signed Controller is what
# the coordinator composes). Typed form of the agrefine.valid_sets/1 document.

string STATUS_SOLVED = "solved"   # every step has a valid symbol
string STATUS_FAILED = "failed"   # some step has none (Controller.reason says why)

std_msgs/Header header   # stamp: publication (the node's clock: sim time under use_sim_time); frame_id ''
string subsystem         # the subsystem's name
string problem_hash      # SHA-256 (hex) of the problem
string status            # STATUS_SOLVED or STATUS_FAILED
string[] dims            # (d,) the subsystem's states (controlled and observed), in the problem's order
string[] inputs          # (p,) the subsystem's inputs, in the order of every input vector below
ValidSetsStep[] steps    # (r,) the plan steps k = 0 ... r-1
