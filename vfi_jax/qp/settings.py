"""The interior-point method's settings, one frozen record read by every backend.

``IPMSettings`` holds a call's stopping rule (``tol``, ``max_iter``) and XLA-path options
(``compact``, ``restart``), the defaults they take when a caller leaves them out, and the
constants of the method: regularisation, start, step and shift rules. The XLA loop
(``vfi_jax.qp.ipm``), the fused Pallas kernel and the CUDA kernel (whose library takes them
as FFI attributes and one compile-time define) all compute their constants from it, with
the same expressions, so the three take the same steps. Every value here is the one the
measurements of docs/qp.md were made with.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class IPMSettings:
    """Settings of one QP call (all static: a pytree without leaves, hashable).

    A call's stopping rule and options (``solve_qp``'s arguments of the same names):
      tol: stopping tolerance (primal residual, relative dual residual and relative
        complementarity, see ``vfi_jax.qp``); None: ``default_tolerance`` of the backend
        and dtype (``resolved``).
      max_iter: iteration cap (a retried step counts); None: the backend's default.
      compact: gather unfinished lanes of a vmapped batch as the others finish (XLA path).
      restart: solve a lane stopped by the cap once more with the robust steps (XLA path).
      refine: every step adds one round of iterative refinement of the dual equation
        (XLA path; ``solve_qp`` turns it on: docs/qp.md, "Why 13 of 3,072 failed").

    Defaults of a call:
      tol_float64, tol_float32: ``tol`` for float64 / float32 inputs (interior point).
      max_iter_ipm: ``max_iter`` of the interior-point backends.
      tol_osqp, max_iter_osqp: ``tol`` and ``max_iter`` of ``"jaxopt_osqp"`` (ADMM).
      cpu_chunk: ``chunk="auto"`` on a CPU: vmapped chunks of this many problems.

    The method (ε the machine epsilon of the dtype):
      step_fraction: fraction of the step to the boundary of t, z > 0.
      theta_cold, theta_warm: the start's slacks are at least θ and its multipliers θ²/t;
        cold start (x minimises the regularised problem) and warm start from x0.
      rel_reg: relative diagonal regularisation of the dense Newton matrix (``kkt.Dense``,
        ``kkt.Separable``).
      reg_exponent: primal regularisation of the Newton matrix, reg = ε^reg_exponent.
      delta_exponent: equality regularisation, δ = ε^delta_exponent (1e-10 in float64).
      first_shift_eps: the first dynamic shift after a non-finite step, first_shift_eps·ε.
      shift_growth: the shift grows by this factor at each failure and falls by it after
        each finite step (to 0 below its first value).
      max_shift_sqrt_eps: a lane gives up (NUMERICAL_ERROR) once the shift would exceed
        max_shift_sqrt_eps·√ε (float64; float32 gives up at once).
      tol_inf_factor, tol_inf_max: the infeasibility certificates' tolerance,
        min(tol_inf_factor·tol, tol_inf_max) (the rays are normalised by their ∞-norm).
    """

    tol: float | None = None
    max_iter: int | None = None
    compact: bool = True
    restart: bool = False
    refine: bool = False
    tol_float64: float = 1e-9  # measured: violation ≤ 1e-9, objective gap ≤ 1e-9 relative
    tol_float32: float = 1e-4  # measured on SOLVED lanes: violation ≤ 1e-4, gap ≤ 1e-3
    max_iter_ipm: int = 50
    tol_osqp: float = 1e-3
    max_iter_osqp: int = 4000
    cpu_chunk: int = 16
    step_fraction: float = 0.99
    theta_cold: float = 1.0  # cold start: slacks ≥ 1, multipliers 1/t
    theta_warm: float = 0.1  # warm start from x0: slacks ≥ 0.1, multipliers 0.01/t
    rel_reg: float = 3e-15
    reg_exponent: float = 0.75
    delta_exponent: float = 0.625
    first_shift_eps: float = 10.0  # 10 ε (relative)
    shift_growth: float = 100.0
    max_shift_sqrt_eps: float = 1.0  # give up once the shift would exceed √ε (float64)
    tol_inf_factor: float = 1e3
    tol_inf_max: float = 1e-3

    def default_tolerance(self, dtype) -> float:
        """The interior point's ``tol`` for inputs of ``dtype``: ``tol_float64`` for float64,
        ``tol_float32`` otherwise."""
        return self.tol_float64 if jnp.dtype(dtype) == jnp.float64 else self.tol_float32

    def resolved(self, dtype, backend: str) -> IPMSettings:
        """These settings with ``tol`` and ``max_iter`` filled in for ``backend`` (a
        registry name) and inputs of ``dtype`` where they are None."""
        osqp = backend == "jaxopt_osqp"
        tol = self.tol
        if tol is None:
            tol = self.tol_osqp if osqp else self.default_tolerance(dtype)
        max_iter = self.max_iter
        if max_iter is None:
            max_iter = self.max_iter_osqp if osqp else self.max_iter_ipm
        return dataclasses.replace(self, tol=tol, max_iter=max_iter)

    def tol_inf(self) -> float:
        """The certificates' tolerance, min(tol_inf_factor·tol, tol_inf_max) (``tol`` resolved)."""
        assert self.tol is not None, "tol_inf needs resolved settings (IPMSettings.resolved)"
        return min(self.tol_inf_factor * self.tol, self.tol_inf_max)

    def reg(self, eps):
        """Primal regularisation ε^reg_exponent, in the type of ``eps`` (a NumPy scalar of
        the dtype, or a Python float)."""
        return eps**self.reg_exponent

    def delta(self, eps):
        """Equality regularisation δ = ε^delta_exponent, in the type of ``eps``."""
        return eps**self.delta_exponent

    def first_shift(self, eps):
        """The first dynamic shift, first_shift_eps·ε, in the type of ``eps``."""
        return self.first_shift_eps * eps

    def max_shift(self, dtype) -> float:
        """The largest dynamic shift, max_shift_sqrt_eps·√ε for float64 and 0 otherwise:
        float32 gives up at once (its retries turned 13–15 % NUMERICAL_ERROR lanes into
        8–11 % MAX_ITER ones that ran all iterations)."""
        eps = jnp.finfo(dtype).eps
        return self.max_shift_sqrt_eps * float(eps) ** 0.5 if jnp.dtype(dtype) == jnp.float64 else 0.0

    def theta(self, warm: bool) -> float:
        """θ of the start: ``theta_warm`` from a given x0, ``theta_cold`` otherwise."""
        return self.theta_warm if warm else self.theta_cold


# every field static: settings select the program, they are not data
jax.tree_util.register_dataclass(
    IPMSettings, data_fields=[], meta_fields=[f.name for f in dataclasses.fields(IPMSettings)]
)
