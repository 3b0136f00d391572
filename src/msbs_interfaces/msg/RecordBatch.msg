# Consecutive messages a node published on its recorded topics, for the recorder (topic
# msbs/record/<node name>): each message's CDR bytes exactly as published on its own topic,
# in publication order, record_batch_steps steps per message (fewer at a pause, a reset, a
# parameter change, after 50 ms without a step and at the end of a run). The recorder writes
# each message to the bag under its topic, with the stamp it would give the message taken from
# that topic, so the bag is the one a recording of the per-step topics makes.

# the node's recorded topics (fully qualified names); topic_index refers to them
string[] topic_names
# per message: the index of its topic in topic_names [-]
uint8[] topic_index
# per message: the offset one past its last byte in data [bytes]
uint32[] ends
# the messages' serialized bytes (each with its CDR encapsulation header), one after the other
uint8[] data
