# flat_ground's floor with a goal 0.12 m ahead: a second scenario of flat_ground's shapes (one
# compile serves both) whose plans take a few steps, for the experiment's end-to-end test.
name: flat_short
description: Corin walks 0.12 m straight ahead on flat_ground's floor.
friction: 0.7
surfaces:
  floor: {centre: [0.3, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.8, 0.5]}
obstacles:
  faces:
    ground: {normal: [0, 0, 1], point: [0, 0, 0]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.12, 0.0, 0.0997]
  tolerance: 0.05
guide:
  torso: [[0.0, 0.0, 0.0997], [0.12, 0.0, 0.0997]]
search:
  horizon: 1
  max_steps: 20
