# Paper-sized chimney climbing (the experiment's, vfi_jax.experiment.PAPER_SCENARIOS): climb
# 0.5 m instead of 0.3 m, walls to 0.87 m, the torso guide in 0.125 m segments.
#
# Front view:   wall_right |                     | wall_left
#               y = −0.36  |   torso 0.10 → 0.60 | y = +0.36
#                          |_________floor_______|
#
# Size: the paper's RHCP made 16.6 more stance changes than its CVBFP, which cannot make fewer
# than 12, so at least 28.6 (docs/scenarios.md, "Paper-sized scenarios"). chimney_climbing's
# 0.3 m take 12 at default (each foot once onto a wall, then the torso rises); on the walls a
# foot's step is about one segment (0.1-0.15 m), a round of six feet 12 stance changes, so
# 0.2 m more for 28-36. Not yet checked by planning it with the paper preset at horizon 2
# (issue 36). Segments: the paper's method fails every call on a long guide segment
# (measured here: one 0.5 m segment, docs/scenarios.md).
name: paper_chimney_climbing
description: >
  A chimney 0.72 m wide, for the paper's experiment: the robot moves every foot from the
  floor onto the walls (μ = 1.0) and climbs until its torso is 0.5 m higher.
friction: 1.0
surfaces:
  floor: {centre: [0.0, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.5, 0.34]}
  wall_left: {centre: [0.0, 0.36, 0.45], normal: [0, -1, 0], u_axis: [1, 0, 0], half_extents: [0.5, 0.42]}
  wall_right: {centre: [0.0, -0.36, 0.45], normal: [0, 1, 0], u_axis: [1, 0, 0], half_extents: [0.5, 0.42]}
obstacles:
  boxes:
    floor_box: {lower: [-1.0, -0.36, -0.5], upper: [1.0, 0.36, 0.0]}
    wall_left_box: {lower: [-1.0, 0.36, -0.5], upper: [1.0, 0.8, 1.2]}
    wall_right_box: {lower: [-1.0, -0.8, -0.5], upper: [1.0, -0.36, 1.2]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.0, 0.0, 0.6]
  tolerance: 0.06
  height_tolerance: 0.05   # climbing: the height is the goal
guide:
  torso: [[0.0, 0.0, 0.0997], [0.0, 0.0, 0.225], [0.0, 0.0, 0.35], [0.0, 0.0, 0.475], [0.0, 0.0, 0.6]]
search:
  horizon: 1
  max_steps: 160
