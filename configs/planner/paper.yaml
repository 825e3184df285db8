# The paper's method (Derwent et al., "Multi-contact posture generation using vector field
# inequalities"), and nothing of ours: default.yaml with each of our additions switched off.
# The experiment's `rhcp-paper` planner; our improvements are measured against it.
#
# A preset: these values override a scenario's own posture: and search: sections, so every
# scenario planned with it runs this method (docs/presets.md lists each difference from
# default and its measured effect). What the paper leaves open (gains, buffers, limits,
# evaluation limits) stays default.yaml's.
base: default
preset: true
description: RHCP as the paper states it (horizon 2, no shifting stage, uncapped tasks, no margins of ours)

posture:
  shift_steps: 0          # no shifting stage: the torso moves only where lifting or reaching needs it
  task_speed: .inf        # the task error is η_o x̃ as printed, not capped
  waypoint_handover: 0.0  # §4.4's p_T: the end of the segment holding p_U
  balance_margin: 0.0     # (10) as printed: the CoM inside the support polygon (less b_d), no margin of ours
  collision: points       # (8) as §4.1 states it: robot primitives against the planes Π_obj(q); our points and
                          # capsule endpoints, not exact distances to box edges and corners (ours: capsules)
  self_collision: feet    # (9) between primitives "forbidden from colliding"; the paper names no pairs: the feet

search:
  horizon: 2              # "RHCP used a two-step planning horizon" (§6)
  reach: .inf             # "one call to the posture generator ... for each combination of a foot and a contact
                          # surface in the environment" (§5.2): no reach pruning
  torso_weight: 0.0       # Φ is the feet's guide potential alone
  balance_weight: 0.0     # no balance term in Φ
  deepening: 0            # the horizon is the horizon
  target: horizon         # the horizon leaf that best minimises the potential (§5.2)
