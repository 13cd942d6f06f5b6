# The names and units of the plant's states and inputs, and the topic of each state's typed
# copy. Topic plant/layout: published once by the simulator, latched (reliable, transient
# local, depth 1), unsigned. Typed form of the agrefine.plant_layout/1 document (whose arrays
# also name the t and k elements of the Float64MultiArray on plant/state and plant/input).

string KIND_SCALAR = "scalar"             # any quantity, in its unit: std_msgs/Float64 on its topic
string KIND_TEMPERATURE = "temperature"   # a temperature in degrees Celsius: sensor_msgs/Temperature

std_msgs/Header header   # stamp: publication (sim time); frame_id ''
string problem_hash      # SHA-256 (hex) of the problem
string[] state_names     # (n,) the states, in the problem's order
string[] state_units     # (n,) their units ('' unknown)
string[] state_kinds     # (n,) KIND_SCALAR or KIND_TEMPERATURE
string[] state_topics    # (n,) the topic of each state's typed copy, plant/<name>
string[] input_names     # (m,) the inputs, in the problem's order
string[] input_units     # (m,) their units ('' unknown)
