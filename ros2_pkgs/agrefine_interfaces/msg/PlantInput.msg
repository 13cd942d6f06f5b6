# The input u^k the composed controller chose for x^k; the simulator holds it over
# [k tau, (k+1) tau). Topic plant/input/signed (reliable, transient local, depth 1), as the
# body of a SignedEnvelope signed by 'coordinator'. Typed form of the agrefine.input/1 document.

std_msgs/Header header   # stamp: that of the state it answers (k tau, sim time); frame_id ''
uint32 k                 # the plan step
float64[] u              # (m,) the input, in the problem's input order and units (PlantLayout)
