# Health of one actuator after one window (a step test or ordinary operation). Published latched
# (transient_local, depth 1).

uint8 TOPOLOGY_NONE = 0       # no fault present
uint8 TOPOLOGY_SINGLE = 1     # one fault present
uint8 TOPOLOGY_COMBINED = 2   # both faults present

uint8 VERDICT_DIAGNOSED = 0          # both faults estimated within the modelled range
uint8 VERDICT_UNKNOWN = 1            # the window does not fit the fault model: no named level
uint8 VERDICT_OUTSIDE_ENVELOPE = 2   # beyond what the model covers; magnitudes are flagged
uint8 VERDICT_INVALID = 3            # the window could not be diagnosed; see reason
uint8 VERDICT_WITHHELD = 4           # an operational window told too little of either fault (not published)

std_msgs/Header header                # header.stamp: time of the diagnosis
uint8 window_kind                     # the StepFeatures.WINDOW_* of the window diagnosed
uint8 verdict                         # one of VERDICT_*
string reason                         # why the verdict is not DIAGNOSED; empty when it is
string unit_serial                    # the unit diagnosed
bool commissioned                     # true: faults are the changes since the unit's commissioned baseline;
                                      # false: the damage against the design, the unit's tolerances unknown
builtin_interfaces/Time commissioned_since   # time of the baseline's last window; zero when not commissioned
uint16 commissioning_windows_done     # windows taken by the commissioning under way
uint16 commissioning_windows_needed   # windows it needs; 0 when no commissioning is under way
FaultHealth clogging                  # first-stage filter clogging
FaultHealth gain_loss                 # torque-motor gain loss
bool flow_gain_loss_estimated         # the window did not fit the two faults, and did with this third
FaultHealth flow_gain_loss            # main-stage flow-gain loss (silting, wear); no paper verdict
uint8 topology                        # the paper's NN1 verdict, one of TOPOLOGY_*; operational windows: of the levels told
bool consistent                       # the paper's NN1-NN6 levels equal the published levels
float64 residual                      # novelty statistic of this window (threshold below)
float64 residual_threshold
float64 supply_pressure_pa            # the supply pressure the diagnosis used, as measured on supply_pressure
                                      # [Pa]; NaN: not measured, the nominal pressure assumed
float64 jack_noise_m                  # sensor noise sigma estimated from this window [m]
float64 spool_noise_m
float64 window_age_s                  # how old the window was when this was published [s] (NaN: no clock)
bool current                          # false when the window came late, and when republished because
                                      # no fresh window came within the monitor's stale timeout
string model_id                       # identifies the trained model file
uint32 window_index                   # the StepFeatures window this diagnosis came from
builtin_interfaces/Time window_start
builtin_interfaces/Time window_end
