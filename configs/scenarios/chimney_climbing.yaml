# Chimney climbing: climb 0.3 m up between two walls.
#
# Front view:   wall_right |                     | wall_left
#               y = −0.36  |   torso 0.10 → 0.40 | y = +0.36
#                          |_________floor_______|
#
# Every foot must move from the floor onto the walls and then up them; the weight is
# carried by friction (μ = 1.0) on opposing walls, with the per-foot normal-force cap
# of the planner bounding the support region.
name: chimney_climbing
description: >
  A chimney 0.72 m wide: the robot moves every foot from the floor onto the walls
  (μ = 1.0) and climbs until its torso is 0.3 m higher.
friction: 1.0
surfaces:
  floor: {centre: [0.0, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.5, 0.34]}
  wall_left: {centre: [0.0, 0.36, 0.35], normal: [0, -1, 0], u_axis: [1, 0, 0], half_extents: [0.5, 0.32]}
  wall_right: {centre: [0.0, -0.36, 0.35], normal: [0, 1, 0], u_axis: [1, 0, 0], half_extents: [0.5, 0.32]}
obstacles:
  boxes:
    floor_box: {lower: [-1.0, -0.36, -0.5], upper: [1.0, 0.36, 0.0]}
    wall_left_box: {lower: [-1.0, 0.36, -0.5], upper: [1.0, 0.8, 1.0]}
    wall_right_box: {lower: [-1.0, -0.8, -0.5], upper: [1.0, -0.36, 1.0]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.0, 0.0, 0.40]
  tolerance: 0.06
  height_tolerance: 0.05   # climbing: the height is the goal
guide:
  torso: [[0.0, 0.0, 0.0997], [0.0, 0.0, 0.40]]
search:
  horizon: 1
  max_steps: 120
