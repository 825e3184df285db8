# Planner and posture-generator parameters (vfi_jax.posture.PostureParams).
#
# Units: m, rad, s. The paper (Derwent et al.) leaves every value below open; each was
# chosen by the measured sweep in docs/posture.md (scripts/sweep_posture.py), on the
# flat-ground and wall calls of tests/test_posture.py.

posture:
  eta_d: 4.0            # VFI gain η_d (1/s): max approach rate per metre of distance
  b_d: 0.001            # buffer b_d (m) inflating every restricted zone (§3)
  d_safe: 0.005         # clearance of robot bodies (trunk corners, link capsules) from faces (m)
  r_sphere: 0.004       # R_sphere of (11): a contact foot stays this close to its stance point (m)
  foot_clearance: 0.01  # extra distance between two foot spheres in (9) (m)
  balance_margin: 0.005 # the CoM is kept this far inside the support polygon (m)
  friction_margin: 1.0  # κ ≤ 1: support polygons from κ μ, a stance needs at most κ of the friction (ours)
  tilt_max: 0.35        # max angle of each torso axis from the guide's orientation (14) (rad)
  tilt_buffer: 0.01     # buffer of (14) (rad)
  contact_height: 0.002 # h of (17): a placed foot centre lies within h of the contact plane (m);
                        # ≤ r_sphere/√3, so the witness satisfies the next call's (11)
  tau_max: 0.1          # integration step τ_max (s)
  tau_min: 0.02         # τ_min: no valid step down to here fails the call (s)
  delta_tau: 0.02       # back-off Δτ (s)
  tau_eta: 0.5          # η_o = τ_η / τ (so η_o τ = τ_η ≤ 1)
  task_speed: 0.2       # a task asks its point (CoM, foot, torso) for at most this speed (m/s)
  lam: 0.05             # damping λ of (7)
  alpha: 10.0           # slack weight α of (7)
  beta: 1.0             # β of U_F (distance to the guide path)
  gamma: 0.5            # γ of U_F (progress along the guide path)
  waypoint_handover: 0.02  # within this of an interior guide waypoint U_F moves on to the next
                        # segment, once no other contact foot is behind (m; ours: without it
                        # chimney_walking's front feet park at their waypoints, docs/posture.md; 0 = off)
  lift_steps: 60        # evaluation limits: accepted steps per stage
  shift_steps: 40       # shifting stage (ours, not the paper's): at most this many steps moving
                        # the torso to its place on the torso guide; 0 = no shifting stage
  shift_tol: 0.005      # shifting ends this close to that place (m), or on a stall
  transition_steps: 150
  place_steps: 150
  max_attempts: 800     # QP (6) solves per call, accepted or backed off
  place_tol: 1.0e-7     # a placement (shifting) step that lowers U_F (‖p − p*‖²) by less than this (m²) "stalls"
  place_stall: 5        # consecutive stalled steps that end placement (shifting)
  trajectory_length: 400  # samples kept per call
  contact_rows: linear  # linear: (11) as the inscribed cube, (17) as a slab; squared: as printed
  collision_rows: 64    # QP (6) keeps the rows (8) of the 64 (point, face) pairs nearest to contact, the
                        # step's validity check all of them (0: all in the QP too). chimney_walking's first
                        # layer: 1,293 rows a QP become 157, 4.4x faster on 2 cores, the same statuses and
                        # QP counts, q within 1e-7 (docs/posture.md); one-plane scenarios have fewer than 64
  collision: capsules    # (8): the link capsules, foot spheres and trunk box against each box obstacle by exact
                         # distances (edges and corners too), points against single faces; points: the robot's
                         # points against the faces Π_obj(q) only (the paper's reading; a link across a box edge
                         # goes unseen). capsules costs 1.3-1.6x the planning time and 5-21 % more stance changes,
                         # and removes every penetration (benchmarks/RESULTS.md, "The exact collision model")
  self_collision: capsules  # (9): the robot YAML's 152 capsule pairs (links, feet, trunk box; exact distances);
                         # feet: the 15 foot-sphere pairs only, with which neighbouring femurs overlap by 24-40 mm
  self_collision_rows: 16  # with capsules: QP (6) keeps the 16 pairs nearest to contact, the check all
  torque_ratio: .inf     # every accepted step's static joint torques within this fraction of the actuators'
                         # limit (the least worst over the holding contacts' force distributions, vfi_jax.torques);
                         # a validity check, not a VFI row: a call that needs more backs off and fails. .inf: off
  blocking:             # §4.3: a foot may not cross in front of its blocking foot
    L1: null
    L2: L1
    L3: L2
    R1: null
    R2: R1
    R3: R2

support:
  n_directions: 16        # first-round LP directions; the polygon has twice as many vertices
  n_generators: 8         # edges of the inscribed friction pyramid per contact
  max_normal_force: 1.0   # per-foot normal force cap (× m g); bounds chimney stances
  box: 5.0                # half-size of the square that bounds every LP (m)

qp:
  backend: ipm            # ipm (vfi_jax.qp), pallas (the same as one fused kernel: faster on a GPU in float32 only),
                          # cuda (the same as one CUDA kernel, a warp per problem: GPU and nvcc only, 5x the ipm
                          # QP rate on an H100 in float64) or jaxopt_osqp (jaxopt BoxOSQP); docs/qp.md
  linalg: auto            # IPM Newton solves: auto, lapack, columns or scalar (vfi_jax.qp.cholesky; docs/qp.md)
  compact: true           # vmapped batches gather their unfinished posture calls and QP solves into
                          # smaller batches as the others finish (vfi_jax.batching; docs/qp.md, same results)
  restart: false          # true: a QP stopped by its iteration cap is solved once more, warm, with robust
                          # steps (vfi_jax.qp). Off: the generator backs off τ on MAX_ITER, and the restart
                          # cost 13-19 % of a posture call on the CPU with no QP restarted (docs/posture.md)
