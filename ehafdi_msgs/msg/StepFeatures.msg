# The seven step-response features of one step window (Dalla Vedova et al. 2017, section V), or a
# window of ordinary operation (any command) for the in-flight diagnosis, with its samples.
# One message per window, invalid windows included with their reason.

uint8 WINDOW_STEP = 0                 # a step test: its features and its response
uint8 WINDOW_OPERATIONAL = 1          # a stretch of ordinary operation: its command and samples; features NaN

std_msgs/Header header                # header.stamp: time the window closed
uint8 window_kind                     # one of WINDOW_*
uint32 window_index                   # counts windows (of both kinds) since the feature node started
builtin_interfaces/Time window_start  # the step instant (operational: the first sample)
builtin_interfaces/Time window_end
float64 step_from_m                   # commanded jack position before the step [m]
float64 step_amplitude_m              # commanded change, signed [m]
int8 direction                        # +1 extending, -1 retracting

bool valid
string invalid_reason                 # empty when valid

# Raw features, SI units. Jack features are measured from the step instant.
float64 delay_time_s                  # first time the jack reaches 50 % of the step
float64 rise_time_s                   # 10 % to 90 % of the step
float64 settling_time_s               # last exit from the +-5 % band
float64 overshoot_ratio               # peak overshoot as a fraction of the step (0 if none)
float64 peak_time_s                   # time of the jack peak
float64 spool_saturation_m            # spool plateau while the current is saturated
float64 spool_speed_max_m_s           # maximum spool speed

# The same seven, in the order above, divided by their values for the healthy actuator.
float64[7] normalised

# The measured samples of the window, for the monitor's model-based refinement and novelty test.
# The first pre_step_samples lie before the step instant (the actuator at rest); sample
# pre_step_samples is the step instant. Empty when the window is invalid.
float64 sample_period_s               # [s]
uint32 pre_step_samples
float64[] jack_m                      # measured jack position [m]
float64[] spool_m                     # measured spool position [m]
float64[] command_m                   # operational windows: the commanded position per sample [m]; empty for steps

# Samples repaired before the features were measured (ehafdi_monitor core/repair.py): lost
# (non-finite) samples filled on the line between their neighbours, spikes replaced the same way.
# Zero and empty when nothing was repaired or the window is invalid.
uint32 samples_filled                 # lost samples filled, jack and spool together
uint32 spikes_replaced                # spikes replaced, jack and spool together
uint32[] jack_repaired                # indices into jack_m of its repaired samples
uint32[] spool_repaired               # indices into spool_m of its repaired samples
