# Paper-sized chimney walking (the experiment's, vfi_jax.experiment.PAPER_SCENARIOS): the
# geometry of chimney_walking, with its torso guide in segments of at most 0.15 m.
#
# Size: the paper's result here (RHCP − CVBFP = −37.0 stance changes) bounds RHCP's count only
# by the 12 every plan needs, so nothing calls for a longer chimney than chimney_walking's:
# ours makes 46 stance changes in it (seed 0, RESULTS.md). Segments: as paper_wall_walking's
# (docs/scenarios.md, "Paper-sized scenarios").
#
# Chimney walking: the floor is absent for 0.5 m between two opposite walls.
#
# Top view:   y = +0.36  ====================== wall_left (face −y)
#             floor_start |  NO FLOOR (0.3 < x < 0.8)  | floor_end
#             y = −0.36  ====================== wall_right (face +y)
#
# Over the missing stretch the robot must hold itself between the walls: feet pressing
# on both walls, friction carrying the weight (μ = 1.0), a per-foot normal-force cap
# (planner support.max_normal_force) bounding the support region of opposing contacts.
name: paper_chimney_walking
description: >
  chimney_walking with its torso guide in segments of at most 0.15 m, for the paper's
  experiment: a chimney 0.72 m wide whose floor is missing for 0.5 m; the robot walks
  suspended between the two walls (μ = 1.0) to the floor beyond.
friction: 1.0
surfaces:
  floor_start: {centre: [-0.1, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.34]}
  floor_end: {centre: [1.2, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.34]}
  wall_left: {centre: [0.55, 0.36, 0.14], normal: [0, -1, 0], u_axis: [1, 0, 0], half_extents: [0.75, 0.11]}
  wall_right: {centre: [0.55, -0.36, 0.14], normal: [0, 1, 0], u_axis: [1, 0, 0], half_extents: [0.75, 0.11]}
obstacles:
  boxes:
    floor_start_box: {lower: [-1.0, -0.36, -0.5], upper: [0.3, 0.36, 0.0]}
    floor_end_box: {lower: [0.8, -0.36, -0.5], upper: [2.0, 0.36, 0.0]}
    wall_left_box: {lower: [-1.0, 0.36, -0.5], upper: [2.0, 0.8, 0.6]}
    wall_right_box: {lower: [-1.0, -0.8, -0.5], upper: [2.0, -0.36, 0.6]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [1.05, 0.0, 0.0997]
  tolerance: 0.06
guide:
  # generated foot waypoints at least 3 cm inside their patches: without it the feet's
  # guides run along the walls' bottom edge (z = 0.036 on a patch from 0.03) and end on
  # floor_end's edge, where the rear feet cannot be placed (seed 3 stalled there;
  # benchmarks/RESULTS.md and CHANGELOG.md)
  patch_margin: 0.03
  torso: [[0.0, 0.0, 0.0997], [0.15, 0.0, 0.1099], [0.3, 0.0, 0.12], [0.425, 0.0, 0.12], [0.55, 0.0, 0.12], [0.675, 0.0, 0.12], [0.8, 0.0, 0.12], [0.925, 0.0, 0.1099], [1.05, 0.0, 0.0997]]
search:
  horizon: 1
  max_steps: 120
  # Φ's balance term (docs/planner.md): a stance whose CoM lies outside the support of its
  # feet other than the slowest one costs 5 × that distance, so the rear feet are not left
  # behind the support; measured: 23–37 steps instead of 27–55 (benchmarks/RESULTS.md and CHANGELOG.md)
  balance_weight: 5.0
