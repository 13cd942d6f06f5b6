# The plant's state x^k, sampled at t = k tau by the simulator. Topic plant/state/signed
# (reliable, transient local, depth 1), as the body of a SignedEnvelope signed by 'simulator':
# the coordinator acts only on it. Typed form of the agrefine.state/1 document.

std_msgs/Header header   # stamp: t, the sample time (sim time); frame_id ''
uint32 k                 # the plan step of the sample
float64[] x              # (n,) the state, in the problem's state order and units (PlantLayout)
