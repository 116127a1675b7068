# The damage trend of one fault from its diagnoses (ehafdi_monitor core.prognosis).

float64 damage_pct                # damage now [%], from the fitted trend
float64 damage_sigma_pct
float64 rate_pct_per_h            # growth rate now [% per operating hour]
float64 rate_sigma_pct_per_h
string model                      # linear, exponential, or none (too few diagnoses)
float64 model_probability         # posterior probability of that model
uint32 diagnoses_used             # in the current segment
uint32 outliers                   # diagnoses set aside in the current segment
uint32 segment                    # segments begun so far; a maintenance drop starts a new one
float64 segment_age_h             # operating hours since the current segment began
ThresholdTime[] thresholds        # 10 %, 15 % and the end of life, ascending
ThresholdTime end_of_life
string advice                     # what to do, in a maintainer's words: inspect (the window does not fit the
                                  # fault model), replace the part now (confirmed level 3 or end of life
                                  # reached) or within a time (the 5 % quantile of the time to the end of life,
                                  # the trend showing growth), or no action
float64 advice_within_h           # the latest time to act, operating hours from now: 0 now, NaN none
