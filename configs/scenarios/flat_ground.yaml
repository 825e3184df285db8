# Flat ground: walk 0.3 m forward on one floor patch. The smallest scenario, the default
# of `vfi-jax plan` and the end-to-end test in CI.
name: flat_ground
description: >
  Corin walks 0.3 m straight ahead on flat ground (one floor patch, μ = 0.7). Needs
  nothing but the lifting, transition and placement stages on a single surface.
friction: 0.7
surfaces:
  floor: {centre: [0.3, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.8, 0.5]}
obstacles:
  faces:
    ground: {normal: [0, 0, 1], point: [0, 0, 0]}   # the body stays above the floor (8)
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}     # m, rad
goal:
  torso: [0.3, 0.0, 0.0997]
  tolerance: 0.05
guide:
  torso: [[0.0, 0.0, 0.0997], [0.3, 0.0, 0.0997]]
search:
  horizon: 1
  max_steps: 40
