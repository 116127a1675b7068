# A block of consecutive, uniformly spaced samples of one position signal.
# Blocks keep the 10 kHz sensor stream at a few hundred messages per second.

std_msgs/Header header        # header.stamp: time of the first sample in the block
uint64 first_sample_index     # index of values_m[0] since the publisher started (detects gaps and duplicates)
float64 sample_period_s       # time between consecutive samples [s]
float64[] values_m            # positions [m]
