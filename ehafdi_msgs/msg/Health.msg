# Health of one actuator after one valid step window. Published latched (transient_local, depth 1).

uint8 TOPOLOGY_NONE = 0       # no fault present
uint8 TOPOLOGY_SINGLE = 1     # one fault present
uint8 TOPOLOGY_COMBINED = 2   # both faults present

std_msgs/Header header                # header.stamp: time of the diagnosis
FaultHealth clogging                  # first-stage filter clogging
FaultHealth gain_loss                 # torque-motor gain loss
uint8 topology                        # NN1 verdict, one of TOPOLOGY_*
bool consistent                       # the level branch and NN7 agree
string model_id                       # identifies the trained model file
uint32 window_index                   # the StepFeatures window this diagnosis came from
builtin_interfaces/Time window_start
builtin_interfaces/Time window_end
