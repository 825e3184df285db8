# gap_crossing mirrored in x: the gap lies behind the start and the robot, turned by π,
# crosses it walking along −x. A variant nothing was tuned on (issue 37).
name: gap_crossing_mirrored
description: gap_crossing's mirror image, crossed along −x from a start turned by π.
friction: 0.7
surfaces:
  floor_start: {centre: [0.1, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.45, 0.45]}
  floor_end: {centre: [-1.01, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.45]}
obstacles:
  boxes:
    floor_start_box: {lower: [-0.35, -1.0, -0.4], upper: [1.0, 1.0, 0.0]}
    floor_end_box: {lower: [-2.0, -1.0, -0.4], upper: [-0.61, 1.0, 0.0]}
start:
  xy: [0.0, 0.0]
  yaw: 3.141592653589793
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [-0.55, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [-0.55, 0.0, 0.0997]]
  yaw: [3.141592653589793, 3.141592653589793]   # the torso faces −x all the way
posture:
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 60
