# Gap crossing: a gap in the floor wider than Corin's body (0.23 m hip to hip).
#
# Side view (x forward):   floor_start  |<-- gap 0.26 m -->|  floor_end
#                          x ≤ 0.35                          x ≥ 0.61
#
# The gap is longer than the body but shorter than the stance (front to rear feet about
# 0.5 m), so the robot can cross by stepping the feet over it one by one; the middle
# feet must step across the whole gap in one placement. The floors are boxes, so the
# legs are kept out of the gap's side walls (Π_obj(q) picks top or side faces).
name: gap_crossing
description: >
  A 0.26 m gap in the floor, wider than the 0.23 m body: the torso ends 0.55 m ahead,
  over the far edge, which needs the front and middle feet across the gap.
friction: 0.7
surfaces:
  floor_start: {centre: [-0.1, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.45, 0.45]}
  floor_end: {centre: [1.01, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.45]}
obstacles:
  boxes:
    floor_start_box: {lower: [-1.0, -1.0, -0.4], upper: [0.35, 1.0, 0.0]}
    floor_end_box: {lower: [0.61, -1.0, -0.4], upper: [2.0, 1.0, 0.0]}
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.55, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.55, 0.0, 0.0997]]
posture:
  # the CoM 2 cm inside the support polygon instead of the planner's 5 mm: with 5 mm the
  # physics replay passed 4 of these two scenarios' 10 plans (slips, a tip, a fall, and a
  # tibia cut into an edge), with 2 cm 8 of 10, with 3 cm 7 (docs/validation.md)
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 60
