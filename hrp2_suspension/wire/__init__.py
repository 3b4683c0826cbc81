"""The wire contract of the node graph: topic names and types, QoS per stream, and the one
builder (and decoder) of every message. Used by the nodes, the bag code and the SROS2 policy."""
