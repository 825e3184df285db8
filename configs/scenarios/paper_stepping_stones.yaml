# Paper-sized stepping stones (the experiment's, vfi_jax.experiment.PAPER_SCENARIOS): five
# stones a row instead of three, and the torso guide in 0.2 m segments (one stone pitch).
#
# Top view:          stone stone stone stone stone
#      start floor                                       end floor
#                    stone stone stone stone stone
#     x ≤ 0.36       x = 0.46, 0.66, 0.86, 1.06, 1.26 (centres), y = ±0.27     x ≥ 1.36
#
# Size: the paper's RHCP made 23.4 more stance changes than its CVBFP, which cannot make fewer
# than 12, so at least 35.4 (docs/scenarios.md, "Paper-sized scenarios"). stepping_stones (3
# stones a row, 0.6 m) takes 20-22 at default, 25.3 without the shifting stage (the paper has
# none; RESULTS.md, "Presets"): 33-42 a metre, so 1.0 m for 33-42, around 35.4, with the
# paper's method. Not yet checked by planning it with the paper preset at horizon 2 (issue 36).
# Segments: the paper's method fails every call on a long guide segment (docs/scenarios.md).
name: paper_stepping_stones
description: >
  Two rows of five small 0.14 m stones with 6 cm gaps between the start and end floors, for
  the paper's experiment: the feet must land inside the stones' boundaries; the torso ends
  1.0 m ahead.
friction: 0.7
surfaces:
  start: {centre: [-0.07, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.43, 0.42]}
  L_a: {centre: [0.46, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_b: {centre: [0.66, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_c: {centre: [0.86, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_d: {centre: [1.06, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_e: {centre: [1.26, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_a: {centre: [0.46, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_b: {centre: [0.66, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_c: {centre: [0.86, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_d: {centre: [1.06, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_e: {centre: [1.26, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  end: {centre: [1.76, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.42]}
obstacles:
  faces:
    # the stones' tops and the floors at z = 0 are one plane: the body stays above it
    # (the feet are guided onto the patches; a 0.3 m drop between them is free space)
    ground: {normal: [0, 0, 1], point: [0, 0, 0]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [1.0, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.2, 0.0, 0.0997], [0.4, 0.0, 0.0997], [0.6, 0.0, 0.0997], [0.8, 0.0, 0.0997], [1.0, 0.0, 0.0997]]
posture:
  # the CoM 2 cm inside the support polygon instead of the planner's 5 mm: with 5 mm the
  # physics replay passed 4 of these two scenarios' 10 plans (slips, a tip, a fall, and a
  # tibia cut into an edge), with 2 cm 8 of 10, with 3 cm 7 (docs/validation.md)
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 120
