# A typed agrefine message signed by its publisher (Ed25519, application level: the PyPI
# Fast DDS has no DDS Security). body holds the message's CDR serialization (what
# rclpy.serialization.serialize_message returns), so the signed bytes are the bytes sent and
# a receiver deserializes the body only after the signature checked. Carries the Controller
# (signer: the subsystem), ComposedRegion and Verdict ('coordinator'), PlantState
# ('simulator') and PlantInput ('coordinator'). Replaces the v1 JSON envelope in std_msgs/String.

uint8 VERSION = 2

uint8 version            # VERSION
string signer            # the principal that signed: a subsystem's name, 'coordinator' or 'simulator'
string topic             # the fully qualified topic it was signed for (/ns/agrefine/S3/controller): no cross-topic replay
string problem_hash      # SHA-256 (hex) of the problem the body belongs to: no cross-problem replay
string run_id            # the run the body belongs to; '' while runs have no id
uint64 seq               # above the signer's previous seq on this topic: max(previous + 1, time in ns); no replay
string type              # the ROS type of body, e.g. 'agrefine_interfaces/msg/Controller'
uint8[] body             # the CDR serialization of the typed message
uint8[64] signature      # Ed25519 signature of the ASCII line 'agrefine-signed-v2' and its newline (0x0a), followed by the CDR serialization of this message with signature all zero
