# Dead end: a 0.4 m walk on flat ground beside a wall, for the backing-up rule.
#
# Top view (x forward, y left):
#
#      y = 0.36  ====================================== wall (face −y), contact patch z 0.03–0.20
#      y = 0.34  +--------------------------------------
#                |  floor (x from −0.5 to 1.3)
#      y = −0.34 +--------------------------------------
#
# On the open floor a walk of 0.4 m runs into a dead end: the potential pulls each foot
# as far along its guide as it reaches, the front and middle feet step 0.3–0.35 m ahead,
# and the rear foot R3, last to move, is stranded 0.44 m behind the torso: the CoM,
# which the planted rear leg holds back, lies behind the support of the other five feet,
# so R3 cannot be lifted and no step lowers the potential (without the wall the plan ends
# NO_PROGRESS: docs/planner.md, "Backing up"). The wall
# is the way out, and a step onto it raises the potential: only the backing-up rule's
# non-progress moves take it (L1 onto the wall widens the support, R3 lifts).
name: dead_end
description: >
  A 0.4 m walk on flat ground beside a wall (μ = 0.9): greedy stepping strands the rear
  foot R3 behind the others' support (a dead end: no step lowers the potential); the
  backing-up rule's sidesteps get out by putting a left foot on the wall.
friction: 0.9
surfaces:
  floor: {centre: [0.4, 0.0, 0.0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.9, 0.34]}
  wall: {centre: [0.55, 0.36, 0.115], normal: [0, -1, 0], u_axis: [1, 0, 0], half_extents: [0.75, 0.085]}
obstacles:
  faces:
    floor: {normal: [0, 0, 1], point: [0, 0, 0]}     # the body stays above the floor (8)
    wall: {normal: [0, -1, 0], point: [0, 0.36, 0]}  # and off the wall
start:
  xy: [0.0, 0.0]
  yaw: 0.0
  std: {xy: 0.01, yaw: 0.02}
goal:
  torso: [0.4, 0.0, 0.0997]
  tolerance: 0.06
guide:
  torso: [[0.0, 0.0, 0.0997], [0.4, 0.0, 0.0997]]
search:
  horizon: 1
  max_steps: 60
