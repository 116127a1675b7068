# The health of a fleet of actuators (topic /fleet_health): how many are at each status, and the
# worst one. Statuses are those of diagnostic_msgs/DiagnosticStatus (not damage levels); each actuator's status is that
# of its "<actuator>: EHA health" status on /diagnostics, or STALE when none came within
# status_timeout_s. Worst ranks ERROR, then STALE (not known, so it may hide a fault), then WARN, then OK;
# within a status the larger damage estimate.

uint8 OK = 0
uint8 WARN = 1
uint8 ERROR = 2
uint8 STALE = 3

std_msgs/Header header             # stamp: when the summary was made
uint32 actuators                   # actuators in the fleet
uint32 ok                          # the count at each status
uint32 warn
uint32 error
uint32 stale
string worst_actuator              # its namespace (hardware_id); empty for an empty fleet
uint8 worst_status                 # its status: OK, WARN, ERROR or STALE
string worst_message               # the message of its health status
float64 status_timeout_s           # an actuator not heard from for this long counts STALE
string[] names                     # every actuator, worst first
uint8[] statuses                   # the status of each: OK, WARN, ERROR or STALE
float64[] damage_pct               # the largest damage estimate of each [%], NaN before a diagnosis
