# When one fault's damage is predicted to reach a threshold. Times are operating hours from the
# prognosis (hours with the unit working; a parked unit does not age), and dates in ISO 8601 UTC
# at the unit's recent utilisation. NaN and "", with the reason, when not predicted.

float64 threshold_pct
bool predicted
bool reached                  # the damage is at or above the threshold now
float64 remaining_h           # median operating hours to the crossing
float64 remaining_low_h       # 5-95 % interval of that time
float64 remaining_high_h
string date_utc               # the median crossing as a date, for example 2027-01-14T09:30Z
string low_date_utc           # the 5 % bound as a date: act before it
string reason                 # why not predicted; empty when predicted
