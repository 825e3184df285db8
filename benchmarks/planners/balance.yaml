# Φ's balance term on (w_b = 5, chimney_walking's value, not tuned here) over the default planner:
# a stance that leaves the CoM outside the support of its contact feet other than the slowest one
# costs w_b per metre. Measured on stepping_stones in benchmarks/RESULTS.md, "Φ's balance term on
# stepping stones".
base: default
preset: true
description: default with Φ's balance term w_b = 5
search:
  balance_weight: 5.0
