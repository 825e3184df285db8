# gap_crossing with a 0.29 m gap instead of 0.26 (the far floor 3 cm further away); the torso
# still ends over the far edge. A variant nothing was tuned on (issue 37).
name: gap_crossing_wider
description: A 0.29 m gap in the floor (gap_crossing's is 0.26 m); the torso ends 0.58 m ahead.
friction: 0.7
surfaces:
  floor_start: {centre: [-0.1, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.45, 0.45]}
  floor_end: {centre: [1.04, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.45]}
obstacles:
  boxes:
    floor_start_box: {lower: [-1.0, -1.0, -0.4], upper: [0.35, 1.0, 0.0]}
    floor_end_box: {lower: [0.64, -1.0, -0.4], upper: [2.0, 1.0, 0.0]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.58, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.58, 0.0, 0.0997]]
posture:
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 60
