# Paper-sized wall walking (the experiment's, vfi_jax.experiment.PAPER_SCENARIOS): the geometry
# of wall_walking, with the torso guide in segments of 0.125 m.
#
# Size: the paper's result here (RHCP − CVBFP = −53.9 stance changes) bounds RHCP's count only
# by the 12 every plan needs (each foot lifted and placed once), so nothing calls for a longer
# passage than wall_walking's: ours makes 16–60 stance changes in it (RESULTS.md, run P1).
# Segments: with the paper's method (no task-speed cap) a step asks for τ_η x̃ whatever τ, and
# U_F's progress term grows with the segment that remains, so a long segment makes every step
# too long to be valid (docs/scenarios.md, "Paper-sized scenarios"); 0.125 m is one step.
#
# Wall walking: a narrow passage beside a wall whose floor ends on the wall side.
#
# Layout (metres; x forward, y left, z up; top view):
#
#      y = 0.36  ============================= wall (face −y), contact patch z 0.03–0.20
#                floor_start  |   PIT (no floor) between y = 0.12 and the wall
#      y = 0.12               +-----------------------------------------
#                floor_start  |   floor_right
#               x = -0.5     x = 0.35                                 x = 1.3
#
# Once the left feet pass x = 0.35 there is no floor under them: they must go onto the
# wall while the right feet stay on floor_right. The pit's edge is a ledge — non-convex
# free space — so each obstacle plane has activation planes (the configuration-dependent
# plane selection Π_obj(q) of §4.1): a point above a floor is held off its top, a point
# below floor level beside the pit off the pit's walls.
name: paper_wall_walking
description: >
  wall_walking with its torso guide in 0.125 m segments, for the paper's experiment: a
  passage beside a wall where the floor ends on the wall side after 0.35 m; the left feet
  must walk on the wall (μ = 0.9) while the right feet stay on the floor.
friction: 0.9
surfaces:
  floor_start: {centre: [-0.075, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.425, 0.34]}
  floor_right: {centre: [0.825, -0.19, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.475, 0.29]}
  wall: {centre: [0.55, 0.36, 0.115], normal: [0, -1, 0], u_axis: [1, 0, 0], half_extents: [0.75, 0.085]}
obstacles:
  # five planes rather than three boxes (18 faces): fewer collision rows (8) per QP
  faces:
    floor_start_top:   # z ≥ 0 where floor_start is (x ≤ 0.35)
      normal: [0, 0, 1]
      point: [0, 0, 0]
      activation: [{normal: [1, 0, 0], point: [0.35, 0, 0]}]
    floor_right_top:   # z ≥ 0 where floor_right is (y ≤ 0.12)
      normal: [0, 0, 1]
      point: [0, 0, 0]
      activation: [{normal: [0, 1, 0], point: [0, 0.12, 0]}]
    pit_back:          # the pit's back wall x = 0.35, below floor level, beside the wall
      normal: [1, 0, 0]
      point: [0.35, 0, 0]
      activation: [{normal: [0, 0, 1], point: [0, 0, 0]}, {normal: [0, -1, 0], point: [0, 0.12, 0]}]
    pit_side:          # the pit's side wall y = 0.12 (floor_right's edge), below floor level
      normal: [0, 1, 0]
      point: [0, 0.12, 0]
      activation: [{normal: [0, 0, 1], point: [0, 0, 0]}, {normal: [-1, 0, 0], point: [0.35, 0, 0]}]
    wall:              # the wall face y = 0.36, everywhere
      normal: [0, -1, 0]
      point: [0, 0.36, 0]
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.5, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.125, 0.0, 0.0997], [0.25, 0.0, 0.0997], [0.375, 0.0, 0.0997], [0.5, 0.0, 0.0997]]
search:
  horizon: 1
  max_steps: 60
