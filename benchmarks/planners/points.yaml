# The collision models of the paper preset over the default planner: (8) as robot points against
# the planes Π_obj(q), (9) between the foot spheres only. Measured against the exact models
# (the default since 40c3c85) in benchmarks/RESULTS.md, "The exact models as the default".
base: default
preset: true
description: default with the point collision model and foot-only self-collision
posture:
  collision: points
  self_collision: feet
