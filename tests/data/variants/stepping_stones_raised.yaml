# stepping_stones with its stones 3 cm above the floors: boxes whose sides the legs must keep
# off, and footholds higher than the start and end. A variant nothing was tuned on (issue 37).
name: stepping_stones_raised
description: stepping_stones' stones raised 3 cm above the floors; the torso ends 0.6 m ahead.
friction: 0.7
surfaces:
  start: {centre: [-0.07, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.43, 0.42]}
  L_a: {centre: [0.46, 0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_b: {centre: [0.66, 0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  L_c: {centre: [0.86, 0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_a: {centre: [0.46, -0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_b: {centre: [0.66, -0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  R_c: {centre: [0.86, -0.27, 0.03], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.07, 0.07]}
  end: {centre: [1.36, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.4, 0.42]}
obstacles:
  faces:
    ground: {normal: [0, 0, 1], point: [0, 0, 0]}
  boxes:
    L_a_box: {lower: [0.39, 0.20, -0.3], upper: [0.53, 0.34, 0.03]}
    L_b_box: {lower: [0.59, 0.20, -0.3], upper: [0.73, 0.34, 0.03]}
    L_c_box: {lower: [0.79, 0.20, -0.3], upper: [0.93, 0.34, 0.03]}
    R_a_box: {lower: [0.39, -0.34, -0.3], upper: [0.53, -0.20, 0.03]}
    R_b_box: {lower: [0.59, -0.34, -0.3], upper: [0.73, -0.20, 0.03]}
    R_c_box: {lower: [0.79, -0.34, -0.3], upper: [0.93, -0.20, 0.03]}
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
