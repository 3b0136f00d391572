# Consecutive ControllerStatus samples of the controller (topic /msbs/controller/status_batch),
# published instead of the per-step /msbs/controller/status when the controller's batch_steps
# is above 1: batch_steps samples per message (fewer once no measurement came for a while, and
# at the end of a run), in step order, each with its own header stamp and step. The recorder
# writes each sample to the bag as one ControllerStatus on /msbs/controller/status.
ControllerStatus[] samples
