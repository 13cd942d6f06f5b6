# The guaranteed region V_1^0 (x) ... (x) V_m^0 of the composed controller: the initial states
# from which the composition of the local controllers keeps the plant on the plan. It is the
# Cartesian product of the factors, one per group of subsystems that share states.
# Topic agrefine/coordinator/composed: published once, latched (reliable, transient local,
# depth 1), as the body of a SignedEnvelope signed by 'coordinator'; the simulator starts in it.
# Typed form of the agrefine.composed/1 document.

uint32 MAX_LISTED = 10000   # boxes lists the product when count <= MAX_LISTED

std_msgs/Header header      # stamp: publication (the node's clock: sim time under use_sim_time); frame_id ''
string problem_hash         # SHA-256 (hex) of the problem
string[] subsystems         # the subsystems composed
uint64 count                # boxes of the product: the factors' counts multiplied
float64 volume_fraction     # the region's volume over sigma^0's, in [0, 1]
BoxArray[] factors          # the factors; their dims partition the problem's states
bool listed                 # whether boxes lists the product (count <= MAX_LISTED)
BoxArray boxes              # with listed: the product's boxes over all n states; else empty
