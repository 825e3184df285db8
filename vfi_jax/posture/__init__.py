"""The posture generator (paper §3–5.1): lift, shift, transition and placement stages as
one jit-compiled, vmappable function.

``generate_posture(problem, q0, stance, foot, surface)`` moves the foot of interest (FOI)
``foot`` from its contact in ``stance`` onto contact surface ``surface`` with a sequence
of QPs (6) over q̇, and returns the new stance, its witness posture and the whole-body
trajectory; ``expand`` is its batched form (one call per row, split over the devices).

The package, by concern (each module's docstring has the details):

- ``types``: ``PostureParams``, ``Problem`` (``make_problem``), ``Stance``, ``PostureResult``, ``PostureStatus``
  and the stage indices ``LIFT, SHIFT, TRANSITION, PLACE``;
- ``call``: the data of one call fixed during it (support polygons, π_con, torso target);
- ``rows``: the constraint rows (8)–(17) in named groups (``ROW_GROUPS``,
  ``constraint_margins``) and the non-inflated check;
- ``stages``: each stage's task Ψ, the criteria that end it, the potentials;
- ``generator``: the loop of attempts (QP (6), integration (18), drift QP (19), the check
  and τ back-off), ``generate_posture`` and ``expand``.

Its parameters come from ``configs/planner/*.yaml`` through ``vfi_jax.config.planner``
(``load_posture_params``).
"""

from vfi_jax.posture.generator import (
    expand,
    expand_jit,
    expand_mixed_jit,
    generate_posture,
    generate_posture_jit,
    stack_problems,
)
from vfi_jax.posture.rows import ROW_GROUPS, configuration_limits, constraint_margins
from vfi_jax.posture.types import (
    LIFT,
    PLACE,
    SHIFT,
    TRANSITION,
    PostureParams,
    PostureResult,
    PostureStatus,
    Problem,
    Stance,
    compiled_params,
    make_problem,
)

__all__ = [
    "LIFT",
    "PLACE",
    "ROW_GROUPS",
    "SHIFT",
    "TRANSITION",
    "PostureParams",
    "PostureResult",
    "PostureStatus",
    "Problem",
    "Stance",
    "compiled_params",
    "configuration_limits",
    "constraint_margins",
    "expand",
    "expand_jit",
    "expand_mixed_jit",
    "generate_posture",
    "generate_posture_jit",
    "make_problem",
    "stack_problems",
]
