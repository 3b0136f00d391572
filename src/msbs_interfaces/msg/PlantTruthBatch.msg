# Consecutive PlantTruth samples of the plant (topic /msbs/plant/truth_batch), published instead
# of the per-step /msbs/plant/truth when the plant's batch_steps is above 1: batch_steps samples
# per message (fewer at a pause, a reset or the end of a run), in step order, each with its own
# header stamp (simulated time) and step. The recorder writes each sample to the bag as one
# PlantTruth on /msbs/plant/truth, so a bag holds every step either way.
PlantTruth[] samples
