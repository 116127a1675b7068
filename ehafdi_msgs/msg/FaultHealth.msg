# Health of one fault mode from both branches of the cascade.

uint8 level                 # NN1-NN6 damage level: 0 below 5 %, 1 from 5 %, 2 from 10 %, 3 from 15 %
float64 magnitude_pct       # NN7 estimate of the damage [% of the fault's full scale]
uint8 level_from_magnitude  # the level that magnitude_pct falls in
