# A typed agrefine message signed by its publisher (Ed25519 at the application level: the PyPI
# Fast DDS has no DDS Security). body holds the message's CDR serialization (the bytes
# rclpy.serialization.serialize_message returns); a receiver checks the signature, the signer,
# topic, problem and seq first and deserializes body (as type) only then. It carries the
# Controller (signed by its subsystem), the ComposedRegion, the Verdicts and the PlantInput
# (by 'coordinator') and the PlantState (by 'simulator'), and replaces the JSON envelope
# (version 1) that std_msgs/String carries today.
#
# The signed bytes: the ASCII line 'agrefine-signed-v2' and its newline (0x0a); version (1 byte);
# signer, topic, problem_hash, run_id (each: its UTF-8 length as uint32 little-endian, then its
# bytes); seq (uint64 little-endian); type (as the strings); body (its length as uint32
# little-endian, then its bytes as carried). Never a re-serialization: CDR leaves its alignment
# padding unset, so serializing one message twice can give different bytes.

uint8 VERSION = 2        # this layout; version 1 is the JSON envelope {signer, signature, payload}

uint8 version            # VERSION
string signer            # the principal that signed: a subsystem's name, 'coordinator' or 'simulator'
string topic             # the fully qualified topic it was signed for (/<namespace>/agrefine/S3/controller): no cross-topic replay
string problem_hash      # SHA-256 (hex) of the problem the body belongs to: no cross-problem replay
string run_id            # the run the body belongs to; '' while runs have no id
uint64 seq               # above the signer's previous seq on this topic (max(previous + 1, time in ns)): no replay
string type              # the ROS type of body, e.g. 'agrefine_interfaces/msg/Controller'
uint8[] body             # the CDR serialization of the typed message
uint8[64] signature      # Ed25519 signature of the signed bytes (above)
