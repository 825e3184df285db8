# Corin hexapod (University of Manchester) — robot model for vfi_jax.
#
# Sources: geometry, joint limits, masses, link CoMs and inertias are the URDF of
# EEEManchester/corin (mcorin_description/robots/mcorin.urdf), which agrees with the DH
# table of DanSJohnson/dqrobotics_legged_robots_build (CorinHexapod). Masses: URDF
# (total 4.62 kg), not corin_control/constant.py (4.4 kg). Collision radii are our
# estimates (the URDF uses meshes). See docs/robot.md and shared/reference/corin.md.
#
# Units: m, rad, kg, kg m².
#
# Configuration q ∈ R^(7 + 3·legs) = [qw qx qy qz, x y z, θ]: torso unit quaternion,
# torso position in the world, then θ leg by leg in the order of `legs` below
# (L1 L2 L3 R1 R2 R3 = left front, middle, rear; right front, middle, rear), each leg
# (coxa, femur, tibia).
#
# Frames. Torso: x forward, y left, z up, origin at the trunk centre. Each leg is a
# standard-DH chain: link i = rot_z(θ_i + theta_offset_i) · trans_z(d_i) · trans_x(a_i) ·
# rot_x(alpha_i), starting at the hip frame (hip position, rotated by `yaw` about the
# torso z). The body frame of a link (coxa, femur, tibia) is the frame in which its joint
# turns, after the joint rotation: origin on the joint axis, z along the axis, x along the
# link (the link runs from 0 to (a, 0, d) in it). This is also the URDF link frame and the
# MuJoCo body frame. The foot frame is the DH frame at the end of the tibia; the foot point
# is its origin, the centre of the foot sphere.
#
# Signs (checked with our FK, tests/test_robot.py::test_sign_conventions): with
# alpha_1 = +π/2 the femur axis is z_1 = −y of the coxa frame, so q2 > 0 LIFTS the foot
# (femur tilts up) on every leg, and q3 > 0 folds the tibia up as well. q1 > 0 turns the
# leg counter-clockwise seen from above (left legs swing backwards, right legs forwards).
# At θ = 0 a leg is straight and horizontal, pointing along its hip yaw.
#
# Inertias are principal moments about the body CoM in body axes (URDF; used only by the
# MJCF export). Collision primitives are given per body in its body frame: points
# (spheres) and segments (capsules), radius 0 allowed. The foot sphere (radius below) is
# a collision point of the foot body, named <leg>_foot.

name: corin

# Every joint is a Dynamixel MX-64 servo. Its stall torque is 6.0 N m at 12 V and 4.1 A
# (ROBOTIS e-Manual, MX-64T/R and MX-64AT/AR specifications: 5.5 N m at 11.1 V, 7.3 N m at
# 14.8 V; it notes that the performance graph's maximum torque is below the stall torque).
# Corin's corin_control/constant.py uses 2.85 N m (shared/reference/corin.md). The limit is
# the stall torque at the recommended 12 V: what a joint can hold at all. The MuJoCo scene
# caps its servos at it, and `vfi-jax validate` checks the static torques against it.
actuator:
  name: Dynamixel MX-64
  torque_limit: 6.0        # N m, each joint

torso:
  mass: 1.58
  com: [0.0, 0.0, 0.0]
  inertia: [0.00491116666667, 0.00761033333333, 0.0112311666667]
  box: [0.23, 0.18, 0.07]          # trunk extents (x, y, z) for the MJCF geom
  collision:
    # The trunk box as its 8 corners (radius 0): a box is on the safe side of a plane iff
    # all its corners are.
    points:
      - {name: corner_flu, position: [0.115, 0.09, 0.035], radius: 0.0}
      - {name: corner_fru, position: [0.115, -0.09, 0.035], radius: 0.0}
      - {name: corner_blu, position: [-0.115, 0.09, 0.035], radius: 0.0}
      - {name: corner_bru, position: [-0.115, -0.09, 0.035], radius: 0.0}
      - {name: corner_fld, position: [0.115, 0.09, -0.035], radius: 0.0}
      - {name: corner_frd, position: [0.115, -0.09, -0.035], radius: 0.0}
      - {name: corner_bld, position: [-0.115, 0.09, -0.035], radius: 0.0}
      - {name: corner_brd, position: [-0.115, -0.09, -0.035], radius: 0.0}

legs:
  L1:
    hip: {position: [0.115, 0.09, 0.0], yaw: 0.8726646259971648}     # +50°
    dh: &dh
      theta_offset: [0.0, 0.0, 0.0]
      d: [0.0, 0.0, 0.0]
      a: [0.06, 0.15, 0.134]
      alpha: [1.5707963267948966, 0.0, 0.0]
    limits: &limits_outer                 # front and rear legs
      lower: [-1.0, -2.22, -2.79]
      upper: [1.0, 2.22, 2.79]
    home: &home [0.0, 0.34, -1.85]        # legacy Corin standing posture
    bodies: &bodies
      coxa:
        mass: 0.0406
        com: [0.02471, 0.0, 0.0]
        inertia: [3.8e-5, 3.8e-5, 4.0e-5]
        collision:
          segments: [{name: link, from: [0.0, 0.0, 0.0], to: [0.06, 0.0, 0.0], radius: 0.02}]
      femur:
        mass: 0.35
        com: [0.075, 0.0, 0.0]
        inertia: [1.4e-5, 4.7e-5, 5.1e-5]
        collision:   # URDF collision box 0.15 × 0.04 × 0.04
          segments: [{name: link, from: [0.0, 0.0, 0.0], to: [0.15, 0.0, 0.0], radius: 0.02}]
      tibia:
        mass: 0.076
        com: [0.0887, 0.0, 0.0]
        inertia: [2.5e-5, 1.05e-4, 1.17e-4]
        collision:   # up to the foot sphere's centre
          segments: [{name: link, from: [0.0, 0.0, 0.0], to: [0.134, 0.0, 0.0], radius: 0.012}]
      foot:
        mass: 0.04
        com: [0.0, 0.0, 0.0]
        inertia: [4.0e-6, 4.0e-6, 4.0e-6]
        radius: 0.016                     # sphere centred at the foot point (tip at 0.15 m)
  L2:
    hip: {position: [0.0, 0.09, 0.0], yaw: 1.5707963267948966}       # +90°
    dh: *dh
    limits: &limits_middle
      lower: [-0.84, -2.22, -2.79]
      upper: [0.84, 2.22, 2.79]
    home: *home
    bodies: *bodies
  L3:
    hip: {position: [-0.115, 0.09, 0.0], yaw: 2.2689280275926285}    # +130°
    dh: *dh
    limits: *limits_outer
    home: *home
    bodies: *bodies
  R1:
    hip: {position: [0.115, -0.09, 0.0], yaw: -0.8726646259971648}   # −50°
    dh: *dh
    limits: *limits_outer
    home: *home
    bodies: *bodies
  R2:
    hip: {position: [0.0, -0.09, 0.0], yaw: -1.5707963267948966}     # −90°
    dh: *dh
    limits: *limits_middle
    home: *home
    bodies: *bodies
  R3:
    hip: {position: [-0.115, -0.09, 0.0], yaw: -2.2689280275926285}  # −130°
    dh: *dh
    limits: *limits_outer
    home: *home
    bodies: *bodies

# Self-collision (9): the capsule pairs (segments above as <body>_<name>, foot spheres as <leg>_foot,
# `torso` for the trunk box) that can come within 1 cm anywhere in the joint ranges, from
# `python scripts/self_collision_pairs.py` (200,000 uniform samples; 152 of the 276 pairs of bodies
# not joined by a joint). The posture generator keeps them apart with `posture.self_collision: capsules`.
self_collision:
  pairs:
    - [L1_coxa_link, L1_tibia_link]
    - [L1_coxa_link, L2_femur_link]
    - [L1_coxa_link, L2_tibia_link]
    - [L1_coxa_link, L1_foot]
    - [L1_coxa_link, L2_foot]
    - [L1_femur_link, L2_femur_link]
    - [L1_femur_link, L2_tibia_link]
    - [L1_femur_link, R1_tibia_link]
    - [L1_femur_link, R2_tibia_link]
    - [L1_femur_link, L2_foot]
    - [L1_femur_link, L3_foot]
    - [L1_femur_link, R1_foot]
    - [L1_femur_link, R2_foot]
    - [L1_femur_link, torso]
    - [L1_tibia_link, L2_coxa_link]
    - [L1_tibia_link, L2_femur_link]
    - [L1_tibia_link, L2_tibia_link]
    - [L1_tibia_link, L3_tibia_link]
    - [L1_tibia_link, R1_femur_link]
    - [L1_tibia_link, R1_tibia_link]
    - [L1_tibia_link, R2_tibia_link]
    - [L1_tibia_link, R3_tibia_link]
    - [L1_tibia_link, L2_foot]
    - [L1_tibia_link, L3_foot]
    - [L1_tibia_link, R1_foot]
    - [L1_tibia_link, R2_foot]
    - [L1_tibia_link, R3_foot]
    - [L1_tibia_link, torso]
    - [L2_coxa_link, L2_tibia_link]
    - [L2_coxa_link, L3_tibia_link]
    - [L2_coxa_link, L1_foot]
    - [L2_coxa_link, L2_foot]
    - [L2_coxa_link, L3_foot]
    - [L2_femur_link, L3_coxa_link]
    - [L2_femur_link, L3_femur_link]
    - [L2_femur_link, L3_tibia_link]
    - [L2_femur_link, R1_tibia_link]
    - [L2_femur_link, R2_tibia_link]
    - [L2_femur_link, R3_tibia_link]
    - [L2_femur_link, L1_foot]
    - [L2_femur_link, L3_foot]
    - [L2_femur_link, R1_foot]
    - [L2_femur_link, R2_foot]
    - [L2_femur_link, R3_foot]
    - [L2_femur_link, torso]
    - [L2_tibia_link, L3_coxa_link]
    - [L2_tibia_link, L3_femur_link]
    - [L2_tibia_link, L3_tibia_link]
    - [L2_tibia_link, R1_tibia_link]
    - [L2_tibia_link, R2_femur_link]
    - [L2_tibia_link, R2_tibia_link]
    - [L2_tibia_link, R3_femur_link]
    - [L2_tibia_link, R3_tibia_link]
    - [L2_tibia_link, L1_foot]
    - [L2_tibia_link, L3_foot]
    - [L2_tibia_link, R1_foot]
    - [L2_tibia_link, R2_foot]
    - [L2_tibia_link, R3_foot]
    - [L2_tibia_link, torso]
    - [L3_coxa_link, L3_tibia_link]
    - [L3_coxa_link, L2_foot]
    - [L3_coxa_link, L3_foot]
    - [L3_femur_link, R3_tibia_link]
    - [L3_femur_link, L2_foot]
    - [L3_femur_link, R3_foot]
    - [L3_femur_link, torso]
    - [L3_tibia_link, R1_tibia_link]
    - [L3_tibia_link, R2_tibia_link]
    - [L3_tibia_link, R3_femur_link]
    - [L3_tibia_link, R3_tibia_link]
    - [L3_tibia_link, L1_foot]
    - [L3_tibia_link, L2_foot]
    - [L3_tibia_link, R1_foot]
    - [L3_tibia_link, R2_foot]
    - [L3_tibia_link, R3_foot]
    - [L3_tibia_link, torso]
    - [R1_coxa_link, R1_tibia_link]
    - [R1_coxa_link, R2_femur_link]
    - [R1_coxa_link, R2_tibia_link]
    - [R1_coxa_link, R1_foot]
    - [R1_coxa_link, R2_foot]
    - [R1_femur_link, R2_femur_link]
    - [R1_femur_link, R2_tibia_link]
    - [R1_femur_link, L1_foot]
    - [R1_femur_link, R2_foot]
    - [R1_femur_link, torso]
    - [R1_tibia_link, R2_coxa_link]
    - [R1_tibia_link, R2_femur_link]
    - [R1_tibia_link, R2_tibia_link]
    - [R1_tibia_link, R3_tibia_link]
    - [R1_tibia_link, L1_foot]
    - [R1_tibia_link, L2_foot]
    - [R1_tibia_link, L3_foot]
    - [R1_tibia_link, R2_foot]
    - [R1_tibia_link, R3_foot]
    - [R1_tibia_link, torso]
    - [R2_coxa_link, R2_tibia_link]
    - [R2_coxa_link, R3_tibia_link]
    - [R2_coxa_link, R1_foot]
    - [R2_coxa_link, R2_foot]
    - [R2_coxa_link, R3_foot]
    - [R2_femur_link, R3_coxa_link]
    - [R2_femur_link, R3_femur_link]
    - [R2_femur_link, R3_tibia_link]
    - [R2_femur_link, L2_foot]
    - [R2_femur_link, L3_foot]
    - [R2_femur_link, R1_foot]
    - [R2_femur_link, R3_foot]
    - [R2_femur_link, torso]
    - [R2_tibia_link, R3_coxa_link]
    - [R2_tibia_link, R3_femur_link]
    - [R2_tibia_link, R3_tibia_link]
    - [R2_tibia_link, L1_foot]
    - [R2_tibia_link, L2_foot]
    - [R2_tibia_link, L3_foot]
    - [R2_tibia_link, R1_foot]
    - [R2_tibia_link, R3_foot]
    - [R2_tibia_link, torso]
    - [R3_coxa_link, R3_tibia_link]
    - [R3_coxa_link, R2_foot]
    - [R3_coxa_link, R3_foot]
    - [R3_femur_link, L2_foot]
    - [R3_femur_link, L3_foot]
    - [R3_femur_link, R2_foot]
    - [R3_femur_link, torso]
    - [R3_tibia_link, L1_foot]
    - [R3_tibia_link, L2_foot]
    - [R3_tibia_link, L3_foot]
    - [R3_tibia_link, R1_foot]
    - [R3_tibia_link, R2_foot]
    - [R3_tibia_link, torso]
    - [L1_foot, L2_foot]
    - [L1_foot, L3_foot]
    - [L1_foot, R1_foot]
    - [L1_foot, R2_foot]
    - [L1_foot, R3_foot]
    - [L1_foot, torso]
    - [L2_foot, L3_foot]
    - [L2_foot, R1_foot]
    - [L2_foot, R2_foot]
    - [L2_foot, R3_foot]
    - [L2_foot, torso]
    - [L3_foot, R1_foot]
    - [L3_foot, R2_foot]
    - [L3_foot, R3_foot]
    - [L3_foot, torso]
    - [R1_foot, R2_foot]
    - [R1_foot, R3_foot]
    - [R1_foot, torso]
    - [R2_foot, R3_foot]
    - [R2_foot, torso]
    - [R3_foot, torso]
