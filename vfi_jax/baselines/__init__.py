"""Planners the paper compares RHCP against (peers of :mod:`vfi_jax.planner`, never imported by it).

- :mod:`vfi_jax.baselines.cvbfp`: CVBFP, the global best-first contact planner with a
  non-linear-program posture generator (paper §1.1, §6; docs/cvbfp.md).
"""
