# Health of one fault mode after one window.

uint8 LEVEL_UNKNOWN = 255          # no named level: the window was not diagnosed (see Health.verdict), withheld
                                   # this fault (withheld_reason), or,
                                   # before commissioning, no level is 90 % probable (see level_probability)

uint8 level                        # damage level: 0 below 5 %, 1 from 5 %, 2 from 10 %, 3 from 15 %;
                                   # the most probable level given magnitude_pct and sigma_pct, of this window
uint8 confirmed_level              # the level /diagnostics alarms on: raised when confirmation_votes of the last
                                   # confirmation_windows diagnosed windows put the fault at it or above (3 of 5),
                                   # lowered when as many exclude it; 0 until then, and for a new unit or baseline
float64 magnitude_pct              # estimated damage [% of the fault's full scale], never below 0: the change
                                   # since commissioning (Health.commissioned), else against the design
float64 sigma_pct                  # standard uncertainty of magnitude_pct, from this window's noise
float64 ci95_low_pct               # 95 % interval of the damage [%]
float64 ci95_high_pct
float64[4] level_probability       # probability of each level 0-3
uint8 paper_level                  # the paper's NN1-NN6 verdict (Dalla Vedova et al. 2017, Fig. 11)
float64 paper_magnitude_pct        # the paper's NN7 estimate [%]
string withheld_reason             # operational windows: why this window gives this fault no level and no
                                   # magnitude (it tells too little of it); empty when it gives them
float64 bound_sigma_pct            # operational windows: the bound the window's information sets on sigma_pct
                                   # (Cramer-Rao, the unit's other parameters known); NaN for step windows
