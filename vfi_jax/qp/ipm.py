"""The interior-point method for one problem: its state pytree and its steps.

Mehrotra predictor-corrector on the rows form of ``vfi_jax.qp.kkt`` (rows g(x) = [Cx; x]
with lo ≤ g ≤ hi, A x = b). Each side of each row has a slack and a multiplier:
g + t_u = hi, g − t_l = lo, t, z > 0 (absent sides are masked: t = 1, z = 0). The
equalities are regularised, [K Aᵀ; A −δI], so dy = (A dx − r)/δ and a single n × n Cholesky
of K + AᵀA/δ solves the Newton system (an inexact Newton step: the residuals are exact, so
the iterates still converge to the solution of the unregularised problem).

Rows with lo = hi (``Problem.fixed``) are equalities, not two sides: a box of zero width has
no interior, so their slacks would be driven to 0 with weights z/t growing without bound
(past 1e18 once the primal residual is 1e-17), which spoils the dual residual (docs/qp.md,
"Why 13 of 3,072 failed"). They are regularised as the equalities A x = b are: weight 1/δ in
K and a signed multiplier dy_g = (G dx + r_f)/δ.

``IPM`` is one problem's method: its data, computed once, and the functions of an iteration
(``start``, ``active``, ``step``, ``finish``) on an ``IPMState``, the loop's carry. Both
are pytrees, so the loop (``solve``) takes the ``IPM`` as its operand and the state as its
carry. ``solve`` is the XLA backend (``vfi_jax.qp.backends.xla``); the fused Pallas and CUDA
kernels are ports of this module, step for step.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from vfi_jax import batching
from vfi_jax.qp.kkt import Dense, Posture, Problem, Separable, Solution, Status, all_finite
from vfi_jax.qp.settings import IPMSettings


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Iterate:
    """A primal-dual point (and, as the same pytree, a step from one).

    x: (N,) primal variables. y: (p,) equality multipliers.
    z_u, z_l: (m + N,) multipliers of the upper and lower sides of the rows (0 where absent).
    t_u, t_l: (m + N,) their slacks, hi − g(x) and g(x) − lo at convergence (1 where absent).
    y_g: (m + N,) signed multipliers of the fixed rows (0 elsewhere), or None without fixed
      rows; on a fixed row both sides are absent.
    """

    x: jax.Array
    y: jax.Array
    z_u: jax.Array
    z_l: jax.Array
    t_u: jax.Array
    t_l: jax.Array
    y_g: jax.Array | None = None

    def signed(self):
        """(m + N,) the rows' signed multipliers, z_u − z_l (+ y_g)."""
        zc = self.z_u - self.z_l
        return zc if self.y_g is None else zc + self.y_g


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Residuals:
    """An iterate's residuals and the status its tests give.

    r_d: (N,) dual residual P x + q + Aᵀy + Gᵀ(z_u − z_l).
    r_e: (p,) equality residual A x − b.
    r_u, r_l: (m + N,) g + t_u − hi and g − t_l − lo (0 on absent sides).
    gap: () complementarity Σ t z over both sides.
    status: () int32: SOLVED, PRIMAL_INFEASIBLE, DUAL_INFEASIBLE or MAX_ITER (not final),
      after a step also NUMERICAL_ERROR.
    r_f: (m + N,) g − lo on the fixed rows (0 elsewhere), or None without fixed rows.
    """

    r_d: jax.Array
    r_e: jax.Array
    r_u: jax.Array
    r_l: jax.Array
    gap: jax.Array
    status: jax.Array
    r_f: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class IPMState:
    """The carry of the interior-point loop (shapes of one problem).

    iterate: the current ``Iterate`` (x (N,), y (p,), z_u, z_l, t_u, t_l (m + N,)).
    residuals: its ``Residuals`` (r_d (N,), r_e (p,), r_u, r_l (m + N,), gap (), status ()).
    iterations: () int32, iterations taken (a retried step counts).
    done: () bool, the status is final (not MAX_ITER).
    shift: () dynamic relative shift of the Newton matrix's diagonal (0 unless a step
      turned non-finite).
    saved: ``Iterate``, the iterate before the first non-finite step (valid if ``failed``).
    failed: () bool, a step has turned non-finite.
    """

    iterate: Iterate
    residuals: Residuals
    iterations: jax.Array
    done: jax.Array
    shift: jax.Array
    saved: Iterate
    failed: jax.Array


def inf_norm(v):
    """‖v‖∞ of an array (0 if it is empty)."""
    return jnp.max(jnp.abs(v), initial=0.0)


def max_step(v, dv, mask):
    """Largest α with v + α dv ≥ 0 on mask (inf if none binds); v, dv, mask of one shape."""
    ratio = jnp.where(mask & (dv < 0), -v / jnp.where(dv < 0, dv, -1), jnp.inf)
    return jnp.min(ratio, initial=jnp.inf)


def select(pred, new, old):
    """The pytree ``new`` where ``pred`` (a () bool), else ``old`` (same structure)."""
    return jax.tree_util.tree_map(lambda u, v: jnp.where(pred, u, v), new, old)


def _add(state, step, alpha=None):
    """state + alpha·step (state + step for alpha None), field by field."""
    if alpha is None:
        return jax.tree_util.tree_map(lambda v, dv: v + dv, state, step)
    return jax.tree_util.tree_map(lambda v, dv: v + alpha * dv, state, step)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["kkt", "q", "A", "b", "obj0", "up", "dn", "hi0", "lo0", "n_act", "q_scale", "fix", "c0"],
    meta_fields=["settings", "robust"],
)
@dataclasses.dataclass(frozen=True)
class IPM:
    """One problem's interior-point method (module docstring); build it with ``create``.

    kkt: a Newton-matrix structure (``kkt.Dense``, ``kkt.Separable`` or ``kkt.Posture``) for one problem in R^N.
    q: (N,), A: (p, N), b: (p,), obj0: () as in ``kkt.Problem``.
    up, dn: (m + N,) bool, the finite upper and lower sides that are inequalities (not on a
      fixed row); hi0, lo0: (m + N,) the bounds, 0 where absent. n_act: () the number of
      those sides (at least 1).
    q_scale: () max(ε, ‖q‖∞), the floor of the dual residual's scale (ε, not 1: tiny
      problems stay accurate).
    fix: (m + N,) bool, the fixed rows (``Problem.fixed``), or None; c0: (m + N,) their
      value lo = hi (0 elsewhere), or None.
    settings: the resolved ``IPMSettings`` (static).
    robust: (static; the restart of the XLA backend) each step adds one round of iterative
      refinement (``refined``) and one Gondzio corrector (``centred``), two more solves with
      the same factorisation.
    """

    kkt: Dense | Separable | Posture
    q: jax.Array
    A: jax.Array
    b: jax.Array
    obj0: jax.Array
    up: jax.Array
    dn: jax.Array
    hi0: jax.Array
    lo0: jax.Array
    n_act: jax.Array
    q_scale: jax.Array
    fix: jax.Array | None
    c0: jax.Array | None
    settings: IPMSettings
    robust: bool = False

    @classmethod
    def create(cls, kkt, problem: Problem, settings: IPMSettings) -> IPM:
        """The method for ``problem`` (its x0 is used by ``start``) with Newton structure
        ``kkt`` and resolved ``settings``."""
        q, lo, hi, fix = problem.q, problem.lo, problem.hi, problem.fixed
        up, dn = jnp.isfinite(hi), jnp.isfinite(lo)
        hi0, lo0 = jnp.where(up, hi, 0), jnp.where(dn, lo, 0)
        c0 = None
        if fix is not None:
            fix = fix & up & dn
            up, dn, c0 = up & ~fix, dn & ~fix, jnp.where(fix, lo0, 0)
        return cls(
            kkt=kkt, q=q, A=problem.A, b=problem.b, obj0=jnp.asarray(problem.obj0, q.dtype), up=up, dn=dn,
            hi0=hi0, lo0=lo0, n_act=jnp.maximum(jnp.sum(up) + jnp.sum(dn), 1),
            q_scale=jnp.maximum(jnp.finfo(q.dtype).eps, inf_norm(q)), fix=fix, c0=c0, settings=settings,
        )

    # constants of the dtype and settings (Python or NumPy scalars, computed when traced)
    @property
    def dtype(self):
        return self.q.dtype

    @property
    def m(self):
        """The number of C rows m (the rows are m + N)."""
        return self.up.shape[0] - self.q.shape[0]

    @property
    def eps(self):
        return jnp.finfo(self.dtype).eps

    @property
    def reg(self):
        """Primal regularisation of K, ε^¾."""
        return self.settings.reg(self.eps)

    @property
    def delta(self):
        """Equality regularisation δ = ε^⅝ (1e-10 in float64)."""
        return self.settings.delta(self.eps)

    def robust_copy(self) -> IPM:
        """This problem with the robust steps (``refined`` and ``centred`` in ``step``)."""
        return dataclasses.replace(self, robust=True)

    def g(self, x):
        """The rows g(x) = [C x; x]: (N,) → (m + N,)."""
        return jnp.concatenate([self.kkt.Cx(x), x])

    def weights(self, it: Iterate):
        """(m + N,) the rows' weights in K: Z/T on the inequality sides, 1/δ on fixed rows."""
        d = jnp.where(self.up, it.z_u / it.t_u, 0) + jnp.where(self.dn, it.z_l / it.t_l, 0)
        return d if self.fix is None else d + jnp.where(self.fix, 1 / self.delta, 0)

    def factor(self, d, shift=0.0):
        """[K Aᵀ; A −δI] [dx; dy] = [r1 − Gᵀw; r2] by (K + AᵀA/δ) dx = r1 − Gᵀw + Aᵀr2/δ and
        dy = (A dx − r2)/δ; d: (m + N,) weights (``weights``). Returns solve(r1 (N,),
        w (m + N,), r2 (p,)) = (dx, dy, G-rows of dx)."""
        m, A, delta = self.m, self.A, self.delta
        solve_k = self.kkt.factor(d[:m], d[m:], self.reg, A / jnp.sqrt(delta), shift)

        def solve(r1, w, r2):
            dx, Cdx = solve_k(r1 - w[m:] + A.T @ r2 / delta, w[:m])
            return dx, (A @ dx - r2) / delta, jnp.concatenate([Cdx, dx])

        return solve

    def residuals(self, it: Iterate) -> Residuals:
        """Residuals and convergence / infeasibility tests of an iterate."""
        kkt, q, A, b, m = self.kkt, self.q, self.A, self.b, self.m
        tol, tol_inf = self.settings.tol, self.settings.tol_inf()
        assert tol is not None  # resolved settings
        up, dn, hi0, lo0, fix = self.up, self.dn, self.hi0, self.lo0, self.fix
        x, y, zu, zl, tu, tl = it.x, it.y, it.z_u, it.z_l, it.t_u, it.t_l
        gx, Px = self.g(x), kkt.Px(x)
        zc = it.signed()
        ATy, CTz = A.T @ y, kkt.CTz(zc[:m])
        ray = ATy + CTz + zc[m:]  # Aᵀy + Gᵀz
        r_d = Px + q + ray
        Ax = A @ x
        r_e = Ax - b
        r_u = jnp.where(up, gx + tu - hi0, 0)
        r_l = jnp.where(dn, gx - tl - lo0, 0)
        r_f = None if fix is None else jnp.where(fix, gx - self.c0, 0)
        pres = jnp.maximum(inf_norm(r_e), jnp.maximum(inf_norm(r_u), inf_norm(r_l)))
        if fix is not None:
            pres = jnp.maximum(pres, inf_norm(r_f))
        dres = inf_norm(r_d)
        gap = jnp.sum(tu * zu) + jnp.sum(tl * zl)
        obj = 0.5 * x @ Px + q @ x + self.obj0
        # dual residual relative to the size of its terms (as OSQP does)
        d_scale = jnp.maximum(
            jnp.maximum(self.q_scale, inf_norm(Px)),
            jnp.maximum(inf_norm(ATy), jnp.maximum(inf_norm(CTz), inf_norm(zc[m:]))),
        )
        d_ok = dres <= tol * d_scale
        converged = (pres <= tol) & d_ok & (gap <= tol * jnp.maximum(self.eps, jnp.abs(obj)))
        # primal infeasibility: a dual ray, Aᵀy + Gᵀz ≈ 0, z ≥ 0, bᵀy + hᵀz < 0
        z_norm = jnp.maximum(inf_norm(y), jnp.maximum(jnp.max(zu), jnp.max(zl)))
        support = b @ y + hi0 @ zu - lo0 @ zl
        if fix is not None:
            assert self.c0 is not None and it.y_g is not None  # with fix, as create and start make them
            z_norm = jnp.maximum(z_norm, inf_norm(it.y_g))
            support = support + self.c0 @ it.y_g
        p_inf = (pres > tol) & (inf_norm(ray) <= tol_inf * z_norm) & (support < -tol_inf * z_norm)
        # dual infeasibility: a primal ray, Px ≈ 0, Ax ≈ 0, Gx ≤ 0 on the finite sides, qᵀx < 0
        x_norm = inf_norm(x)
        up_g, dn_g = (up, dn) if fix is None else (up | fix, dn | fix)  # a fixed row bounds both ways
        rise = jnp.maximum(
            jnp.max(jnp.where(up_g, gx, -jnp.inf), initial=-jnp.inf),
            jnp.max(jnp.where(dn_g, -gx, -jnp.inf), initial=-jnp.inf),
        )
        d_inf = (
            ~d_ok
            & (inf_norm(Px) <= tol_inf * x_norm)
            & (inf_norm(Ax) <= tol_inf * x_norm)
            & (rise <= tol_inf * x_norm)
            & (q @ x < -tol_inf * x_norm)
        )
        status = jnp.where(
            converged,
            Status.SOLVED,
            jnp.where(p_inf, Status.PRIMAL_INFEASIBLE, jnp.where(d_inf, Status.DUAL_INFEASIBLE, Status.MAX_ITER)),
        ).astype(jnp.int32)
        return Residuals(r_d=r_d, r_e=r_e, r_u=r_u, r_l=r_l, gap=gap, status=status, r_f=r_f)

    def newton(self, it: Iterate, res: Residuals, solve, rc_u, rc_l):
        """Newton step (an ``Iterate`` of increments) for residuals res and complementarity
        targets rc_u, rc_l (m + N,) (Z dt + T dz = rc), and its largest feasible length. A
        fixed row's multiplier takes dy_g = (G dx + r_f)/δ (regularised as A x = b is)."""
        up, dn, fix = self.up, self.dn, self.fix
        zu, zl, tu, tl = it.z_u, it.z_l, it.t_u, it.t_l
        r_d, r_e, r_u, r_l = res.r_d, res.r_e, res.r_u, res.r_l
        w = jnp.where(up, (rc_u + zu * r_u) / tu, 0) - jnp.where(dn, (rc_l - zl * r_l) / tl, 0)
        if fix is not None:
            w = w + jnp.where(fix, res.r_f / self.delta, 0)
        dx, dy, dg = solve(-r_d, w, -r_e)
        dtu = jnp.where(up, -r_u - dg, 0)
        dtl = jnp.where(dn, r_l + dg, 0)
        dzu = jnp.where(up, (rc_u - zu * dtu) / tu, 0)
        dzl = jnp.where(dn, (rc_l - zl * dtl) / tl, 0)
        dyg = None if fix is None else jnp.where(fix, (dg + res.r_f) / self.delta, 0)
        step = Iterate(dx, dy, dzu, dzl, dtu, dtl, dyg)
        return step, self.max_step(it, step)

    def max_step(self, it: Iterate, step: Iterate):
        """Largest α keeping t, z ≥ 0 along a step (inf if nothing binds)."""
        up, dn = self.up, self.dn
        return jnp.minimum(
            jnp.minimum(max_step(it.t_u, step.t_u, up), max_step(it.t_l, step.t_l, dn)),
            jnp.minimum(max_step(it.z_u, step.z_u, up), max_step(it.z_l, step.z_l, dn)),
        )

    def refined(self, it: Iterate, res: Residuals, solve, step: Iterate):
        """The step plus one round of iterative refinement on the dual equation
        P dx + Aᵀdy + Gᵀdz = −r_d (its other equations hold exactly by construction):
        the multipliers of active rows, dz = (r_c − z dt)/t, carry the rounding of G dx
        times z/t ≈ 1e14 (docs/qp.md, "The slow tail")."""
        m = self.m
        dzc = step.signed()
        r = self.kkt.Px(step.x) + self.A.T @ step.y + self.kkt.CTz(dzc[:m]) + dzc[m:] + res.r_d
        zero_g, zero_e = jnp.zeros_like(res.r_u), jnp.zeros_like(res.r_e)
        zero_f = None if res.r_f is None else zero_g
        res1 = dataclasses.replace(res, r_d=r, r_e=zero_e, r_u=zero_g, r_l=zero_g, r_f=zero_f)
        fix, _ = self.newton(it, res1, solve, zero_g, zero_g)
        step = _add(step, fix)
        return step, self.max_step(it, step)

    def centred(self, it: Iterate, res: Residuals, solve, step: Iterate, a_max, target):
        """The step plus one Gondzio multiple-centrality corrector (Gondzio 1996): aim at
        α̃ = min(1, 1.5α + 0.2) and pull the complementarity products of the trial point
        into [0.1, 10]·σμ (σμ = ``target``); kept only if it lengthens the step by 1 %."""
        up, dn = self.up, self.dn
        a_try = jnp.minimum(1.0, 1.5 * jnp.minimum(1.0, a_max) + 0.2)
        lo, hi = 0.1 * target, 10.0 * target

        def pull(t, dt, z, dz, mask):
            v = (t + a_try * dt) * (z + a_try * dz)
            push = jnp.where(v < lo, lo - v, jnp.where(v > hi, jnp.maximum(hi - v, -hi), 0.0))
            return jnp.where(mask, push, 0.0)

        zero_g, zero_e = jnp.zeros_like(it.t_u), jnp.zeros_like(self.b)
        zero_f = None if res.r_f is None else zero_g
        res0 = dataclasses.replace(res, r_d=jnp.zeros_like(self.q), r_e=zero_e, r_u=zero_g, r_l=zero_g, r_f=zero_f)
        fix, _ = self.newton(it, res0, solve, pull(it.t_u, step.t_u, it.z_u, step.z_u, up),
                             pull(it.t_l, step.t_l, it.z_l, step.z_l, dn))
        new = _add(step, fix)
        a_new = self.max_step(it, new)
        keep = jnp.minimum(1.0, a_new) >= 1.01 * jnp.minimum(1.0, a_max)
        return select(keep, new, step), jnp.where(keep, a_new, a_max)

    def start(self, x0) -> IPMState:
        """The first state: x minimises ½xᵀ(P + GᵀG)x + qᵀx on Ax = b (x0 None: cold) or is
        x0 (N,) (warm); slacks at least θ, multipliers θ²/t (a fixed row's multiplier 0)."""
        up, dn, fix, dtype = self.up, self.dn, self.fix, self.dtype
        if x0 is None:
            ones = up.astype(dtype) + dn.astype(dtype)
            solve = self.factor(ones if fix is None else ones + 2 * fix.astype(dtype))
            x, _, _ = solve(-self.q, jnp.zeros(up.shape, dtype), self.b)
        else:
            x = x0
        theta = self.settings.theta(x0 is not None)
        gx = self.g(x)
        tu = jnp.where(up, jnp.maximum(self.hi0 - gx, theta), 1)
        tl = jnp.where(dn, jnp.maximum(gx - self.lo0, theta), 1)
        zu = jnp.where(up, theta**2 / tu, 0)
        zl = jnp.where(dn, theta**2 / tl, 0)
        y_g = None if fix is None else jnp.zeros(up.shape, dtype)
        it = Iterate(x, jnp.zeros(self.b.shape, dtype), zu, zl, tu, tl, y_g)
        res = self.residuals(it)
        return IPMState(iterate=it, residuals=res, iterations=jnp.int32(0), done=res.status != Status.MAX_ITER,
                        shift=jnp.zeros((), dtype), saved=it, failed=jnp.zeros((), bool))

    def active(self, state: IPMState):
        """() bool: the state's status is not final and the cap is not reached."""
        assert self.settings.max_iter is not None  # resolved settings
        return (~state.done) & (state.iterations < self.settings.max_iter)

    def step(self, state: IPMState) -> IPMState:
        """One iteration (of an ``active`` state)."""
        it, res, shift, settings = state.iterate, state.residuals, state.shift, self.settings
        up, dn, eps = self.up, self.dn, self.eps
        zu, zl, tu, tl = it.z_u, it.z_l, it.t_u, it.t_l
        solve = self.factor(self.weights(it), shift)
        mu = res.gap / self.n_act
        # predictor (affine scaling), then Mehrotra's centring σ = (μ_aff / μ)³
        aff, a_aff = self.newton(it, res, solve, -tu * zu, -tl * zl)
        a_aff = jnp.minimum(1.0, a_aff)
        mu_aff = (
            jnp.sum((tu + a_aff * aff.t_u) * (zu + a_aff * aff.z_u))
            + jnp.sum((tl + a_aff * aff.t_l) * (zl + a_aff * aff.z_l))
        ) / self.n_act
        sigma = jnp.clip(mu_aff / jnp.maximum(mu, jnp.finfo(self.dtype).tiny), 0, 1) ** 3
        # corrector: centring plus the second-order term of the complementarity
        rc_u = jnp.where(up, -tu * zu + sigma * mu - aff.t_u * aff.z_u, 0)
        rc_l = jnp.where(dn, -tl * zl + sigma * mu - aff.t_l * aff.z_l, 0)
        step, a_max = self.newton(it, res, solve, rc_u, rc_l)
        if self.robust or settings.refine:  # the restart's steps (``restart``), or ``refine``
            step, a_max = self.refined(it, res, solve, step)
        if self.robust:
            step, a_max = self.centred(it, res, solve, step, a_max, sigma * mu)
        alpha = jnp.minimum(1.0, settings.step_fraction * a_max)
        new = _add(it, step, alpha)
        new_res = self.residuals(new)
        # a non-finite step (NaN or inf anywhere makes a sum non-finite) is discarded and
        # the iteration repeated with the Newton matrix's diagonal raised by a relative
        # shift, 100× larger at each failure (dynamic regularisation: the residuals stay
        # exact, so only the step is inexact); past max_shift the lane gives up. A retry
        # counts as an iteration. After a finite step the shift falls 100× (to 0 below its
        # first value): a shift kept on slows convergence (measured: a relative shift of
        # 2e-11 in every step stalls a 6-variable QP at MAX_ITER that solves in 9 without).
        # The retries are speculative: the iterate before the first failure is kept
        # (``saved``) and returned by ``finish`` unless they end with a final status.
        finite = jnp.isfinite(sum(jnp.sum(v) for v in jax.tree_util.tree_leaves(new)) + jnp.sum(new_res.r_d))
        first_failure = ~finite & ~state.failed
        saved = select(first_failure, it, state.saved)
        failed = jnp.where(first_failure, jnp.ones((), bool), state.failed)
        first = settings.first_shift(eps)
        growth = settings.shift_growth
        new_shift = jnp.where(finite, jnp.where(shift > first, shift / growth, 0.0),
                              jnp.maximum(growth * shift, first))
        status = jnp.where(finite, new_res.status,
                           jnp.where(new_shift > settings.max_shift(self.dtype), Status.NUMERICAL_ERROR, res.status))
        new_it = select(finite, new, it)
        new_res = dataclasses.replace(select(finite, new_res, res), status=status.astype(jnp.int32))
        return IPMState(iterate=new_it, residuals=new_res, iterations=state.iterations + 1,
                        done=status != Status.MAX_ITER, shift=new_shift, saved=saved, failed=failed)

    def finish(self, state: IPMState) -> Solution:
        """The ``Solution`` of a final state. A lane whose shifted retries (``step``) ended
        at the iteration cap or gave up returns the iterate before its first non-finite
        step, with ``NUMERICAL_ERROR`` — what it would have returned without retries; a start
        that is already non-finite (its factorisation broke) returns zeros."""
        status = state.residuals.status
        unfinished = (status == Status.MAX_ITER) | (status == Status.NUMERICAL_ERROR)
        revert = state.failed & unfinished
        it = select(revert, state.saved, state.iterate)
        x, y, zu, zl = it.x, it.y, it.z_u, it.z_l
        if it.y_g is not None:  # a fixed row's multiplier is one side's
            zu, zl = zu + jnp.maximum(it.y_g, 0), zl + jnp.maximum(-it.y_g, 0)
        finite = all_finite(x, y, zu, zl)
        status = jnp.where(finite & ~revert, status, Status.NUMERICAL_ERROR).astype(jnp.int32)
        x, y, zu, zl = (jnp.where(finite, v, 0) for v in (x, y, zu, zl))
        return Solution(x=x, y=y, z_u=zu, z_l=zl, iterations=state.iterations, status=status)


def loop(ipm: IPM, state: IPMState, compact: bool = True) -> IPMState:
    """Step ``state`` while it is ``active``. With ``compact`` the iterations run in
    ``vfi_jax.batching.while_loop``: vmapped, the unfinished lanes are gathered into smaller
    batches as the others finish (same results; docs/qp.md, "Compaction")."""
    if compact:
        return batching.while_loop(IPM.active, IPM.step, ipm, state)
    return jax.lax.while_loop(ipm.active, ipm.step, state)


def solve(kkt, problem: Problem, settings: IPMSettings) -> Solution:
    """Solve one problem (shapes of ``kkt.Problem``; x0 None starts cold) with resolved
    ``settings``: tol, max_iter, compact, restart.

    With ``restart`` a problem stopped by the cap (``MAX_ITER``; also one whose shifted
    retries ran into it, which ``IPM.finish`` reports ``NUMERICAL_ERROR``) is solved once more,
    warm from its last iterate, by the robust steps (``IPM.refined`` and ``IPM.centred``) for
    up to max_iter more iterations; its iterations count both runs. The others are
    untouched, bit for bit (docs/qp.md, "The restart")."""
    ipm = IPM.create(kkt, problem, settings)
    state = loop(ipm, ipm.start(problem.x0), settings.compact)
    if settings.restart:
        again = state.residuals.status == Status.MAX_ITER
        robust = ipm.robust_copy()
        warm = robust.start(state.iterate.x)
        warm = dataclasses.replace(warm, iterations=jnp.int32(0), done=warm.done | ~again)
        warm = loop(robust, warm, settings.compact)
        warm = dataclasses.replace(warm, iterations=state.iterations + warm.iterations, done=state.done)
        state = select(again, warm, state)
    return ipm.finish(state)
