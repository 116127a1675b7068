# Damage trends and predicted times to the thresholds of one actuator. Published latched
# (transient_local, depth 1) after a diagnosis: the first, then once every prognosis_period_s of
# window time (a monitor parameter, 0: every one) and at once when a trend begins a new segment.
# Every diagnosis goes into the trend and the history behind it, which survives restarts.

std_msgs/Header header            # header.stamp: time of the prognosis (ROS clock)
float64 operating_h               # operating hours of the unit this monitor has counted (the trends' clock)
float64 utilisation               # operating hours per clock hour over the last week: the dates' basis
float64 end_of_life_pct           # the threshold that ends a fault's useful life
FaultPrognosis clogging
FaultPrognosis gain_loss
uint32 diagnoses_stored           # rows in the history store (0 when it is unavailable)
string history                    # the store's file, or why it is unavailable
string model_id
