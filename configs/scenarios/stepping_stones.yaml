# Stepping stones: small square stones (0.14 m) with 6 cm gaps between them.
#
# Top view:          stone stone stone
#      start floor                          end floor
#                    stone stone stone
#     x ≤ 0.36       x = 0.46, 0.66, 0.86 (centres), y = ±0.27     x ≥ 0.96
#
# Each stone is a bounded patch (Π_bound from its four edges); between them there is no
# floor, so every foot must land on a stone inside its boundary. The stones are boxes
# 0.3 m tall, so legs are kept off their sides.
name: stepping_stones
description: >
  Two rows of small 0.14 m stones with 6 cm gaps between the start and end floors: the
  feet must land inside the stones' boundaries; the torso ends 0.6 m ahead.
friction: 0.7
surfaces:
  start: {centre: [-0.07, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.43, 0.42]}
  L_a: {centre: [0.46, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_b: {centre: [0.66, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_c: {centre: [0.86, 0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_a: {centre: [0.46, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_b: {centre: [0.66, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_c: {centre: [0.86, -0.27, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  end: {centre: [1.36, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.42]}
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
  torso: [0.6, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.6, 0.0, 0.0997]]
posture:
  # the CoM 2 cm inside the support polygon instead of the planner's 5 mm: with 5 mm the
  # physics replay passed 4 of these two scenarios' 10 plans (slips, a tip, a fall, and a
  # tibia cut into an edge), with 2 cm 8 of 10, with 3 cm 7 (docs/validation.md)
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 80
  # Φ's balance term (the planner's default is 0; chimney_walking's 5, not tuned here): without it
  # 5 of 12 untuned start draws (seeds 103-114) ended NO_PROGRESS or at the call budget (seed 100,
  # diagnosed: a hind foot stranded on the start floor 0.6 m behind the others); with it 12 of 12
  # reached the goal, in 22.0 stance changes against 27.1 and half the posture calls
  # (benchmarks/RESULTS.md, "Φ's balance term on stepping stones")
  balance_weight: 5.0
