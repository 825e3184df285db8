"""The QP backends, by the names users pass (``backend=`` of ``solve_qp`` and
``solve_posture_qp``, the planner config's ``qp.backend``, CLI flags).

A backend is a module with one entry ::

    solve(kkt, problem: kkt.Problem, settings: IPMSettings) -> kkt.Solution

for one (unbatched) problem: a Newton-matrix structure (``kkt.Dense``, ``kkt.Separable`` or
``kkt.Posture``),
the rows form's vectors and the resolved settings; it is traced under the API's vmap. A
backend with limits (structure, restart) raises a ValueError for a problem outside them
when it is traced. Modules are imported when a backend is first asked for (``get``), so the
CUDA library is built, and jaxopt and Pallas are imported, only when used. A new backend is
one module here and one entry in ``MODULES``.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Literal

MODULES = {
    "ipm": "vfi_jax.qp.backends.xla",  # the interior point in XLA operations, any structure
    "pallas": "vfi_jax.qp.backends.pallas",  # the same method, one fused Pallas kernel a problem (posture QP)
    "cuda": "vfi_jax.qp.backends.cuda",  # the same method, one CUDA kernel, a warp a problem (posture QP, GPU)
    "jaxopt_osqp": "vfi_jax.qp.backends.jaxopt_osqp",  # jaxopt's BoxOSQP (ADMM), a baseline
}
NAMES = tuple(MODULES)
# the names above, written out for type checkers (typing.get_args(Backend) == NAMES)
Backend = Literal["ipm", "pallas", "cuda", "jaxopt_osqp"]


def get(name: str) -> ModuleType:
    """The module of backend ``name`` (imported on first use); a ValueError naming the
    backends for an unknown name."""
    if name not in MODULES:
        names = ", ".join(repr(n) for n in NAMES[:-1]) + f" or {NAMES[-1]!r}"
        raise ValueError(f"unknown QP backend {name!r}; use {names}")
    return importlib.import_module(MODULES[name])
