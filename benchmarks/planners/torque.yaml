# The default planner with the static-torque check on: every accepted step's joint torques within
# the actuators' limits (posture.torque_ratio, vfi_jax.torques). Measured in benchmarks/RESULTS.md,
# "The exact models as the default".
base: default
preset: true
description: default with every step's static joint torques within the actuators' limits
posture:
  torque_ratio: 1.0
