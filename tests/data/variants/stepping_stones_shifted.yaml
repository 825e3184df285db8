# stepping_stones with its stones moved: both rows 3 cm ahead and 2 cm further in (y = ±0.25),
# the end floor 3 cm ahead too. A variant nothing was tuned on (issue 37).
name: stepping_stones_shifted
description: stepping_stones' stones 3 cm ahead and 2 cm inwards; the torso ends 0.6 m ahead.
friction: 0.7
surfaces:
  start: {centre: [-0.07, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.43, 0.42]}
  L_a: {centre: [0.49, 0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_b: {centre: [0.69, 0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_c: {centre: [0.89, 0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_a: {centre: [0.49, -0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_b: {centre: [0.69, -0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_c: {centre: [0.89, -0.25, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  end: {centre: [1.39, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.42]}
obstacles:
  faces:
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
  balance_margin: 0.02
search:
  horizon: 1
  max_steps: 80
  # Φ's balance term, as stepping_stones.yaml sets it (benchmarks/RESULTS.md, "Φ's balance term on
  # stepping stones")
  balance_weight: 5.0
