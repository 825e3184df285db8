"""Backend ``"pallas"``: the posture QP's interior-point method as one fused Pallas kernel
per problem.

The interior-point method (``vfi_jax.qp.ipm.IPM`` with the ``kkt.Posture`` structure) is,
on the XLA backend, written in XLA operations: under ``vmap`` each of its operations is one kernel over the
whole batch, so an iteration is some thirty kernels and library calls that each read and
write the whole batch's state from memory (docs/qp.md, "Where the time goes"). Here the
same iteration runs inside one kernel, one program per problem, from the first iterate to
the status: the problem's data and iterate stay on chip, and each program stops at its own
convergence, so no lane waits for the slowest one (no compaction needed).

The algorithm is ``ipm.IPM``'s step for step — the same start, Mehrotra predictor-corrector,
stopping and infeasibility tests, shifted retries of a non-finite step and the saved iterate
— with two differences of form, not of method:

* the rows g(x) = [W q̇ − soft·s; q̇; s] are kept as three groups (VFI rows, velocity
  bounds, slack bounds) instead of one concatenated vector, and every size is padded to a
  power of two (Triton's blocks): n → N = 32 for Corin (padded velocities have H = 1 and no
  rows or bounds, so they stay 0), m → M, p → P (padded rows and equalities are zero and
  unbounded, so they change nothing);
* the reduced Newton matrix K (n × n) is factored by a loop over its columns with masked
  reductions (a Triton tile has no dynamic indexing), n steps, and its systems are solved
  by forward and back substitution, 2n more dependent steps per solve. (Solving by
  X = L⁻¹ instead, two tile products per solve, took the same steps but ran 4.4× slower
  in float64 on an H100: docs/qp.md, "The fused kernel".)

On a GPU the kernel is lowered by Pallas to Triton; on a CPU it runs in Pallas's interpret
mode (slow: for tests). Chosen in ``solve_posture_qp`` by ``backend="pallas"`` (the posture
QP only, no ``restart``); its constants come from ``IPMSettings`` as the XLA path's do;
measurements and the agreement with the XLA path are in docs/qp.md ("The fused kernel").
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from vfi_jax.qp.kkt import Posture, Problem, Solution, Status
from vfi_jax.qp.settings import IPMSettings

NUM_WARPS = 2  # warps per program (Triton): measured on an H100, docs/qp.md ("The fused kernel")


def _pow2(k: int, least: int = 1) -> int:
    return max(least, 1 << max(k - 1, 0).bit_length())


def _finite(v):
    """isfinite without the primitive (Triton has none): v − v is 0 only for finite v."""
    return (v - v) == 0


def _norm(*vs):
    """‖(v₁, v₂, …)‖∞ of a group of vectors."""
    out = jnp.zeros((), vs[0].dtype)
    for v in vs:
        out = jnp.maximum(out, jnp.max(jnp.abs(v)))
    return out


def _iotas(N):
    """Row and column indices of an (N, N) tile and indices of an (N,) vector."""
    ri = jax.lax.broadcasted_iota(jnp.int32, (N, N), 0)
    ci = jax.lax.broadcasted_iota(jnp.int32, (N, N), 1)
    return ri, ci, jax.lax.broadcasted_iota(jnp.int32, (N,), 0)


def _factor(K, n):
    """The lower Cholesky factor L of the leading n × n block of an SPD (N, N) tile (zero
    elsewhere). Right-looking, one column per step (masked reductions: a tile has no
    dynamic indexing). A K that is not numerically positive definite gives NaN entries."""
    ri, ci, vi = _iotas(K.shape[0])

    def column(j, carry):
        A, L = carry
        c = jnp.sum(jnp.where(ci == j, A, 0), axis=1)  # A[:, j]
        piv = jnp.sqrt(jnp.sum(jnp.where(vi == j, c, 0)))
        l = jnp.where(vi >= j, c / piv, 0)  # L[:, j]
        return A - l[:, None] * l[None, :], jnp.where(ci == j, l[:, None], L)

    return jax.lax.fori_loop(0, n, column, (K, jnp.zeros_like(K)))[1]


def _cho_solve(L, r, n):
    """K⁻¹ r from K's factor L (``_factor``) by forward and back substitution (backward
    stable, which the ill-conditioned Newton systems of the last iterations need: with an
    explicit K⁻¹ from Gauss–Jordan, 38 of 64 benchmark problems ended NUMERICAL_ERROR, their
    dual residual stuck near 1e-9)."""
    ri, ci, vi = _iotas(L.shape[0])
    d = jnp.sum(jnp.where(ri == ci, L, 0), axis=1)
    d = jnp.where(vi < n, d, 1)

    def forward(j, carry):  # L y = r, column j of L at step j
        r, y = carry
        yj = jnp.sum(jnp.where(vi == j, r / d, 0))
        return r - yj * jnp.sum(jnp.where(ci == j, L, 0), axis=1), jnp.where(vi == j, yj, y)

    def backward(i, carry):  # Lᵀ x = y, row j of L at step j = n − 1 − i
        j = n - 1 - i
        y, x = carry
        xj = jnp.sum(jnp.where(vi == j, y / d, 0))
        return y - xj * jnp.sum(jnp.where(ri == j, L, 0), axis=0), jnp.where(vi == j, xj, x)

    y = jax.lax.fori_loop(0, n, forward, (r, jnp.zeros_like(r)))[1]
    return jax.lax.fori_loop(0, n, backward, (y, jnp.zeros_like(y)))[1]


def _kernel(H_ref, q_ref, W_ref, soft_ref, ps_ref, A_ref, b_ref, lor_ref, hir_ref, lov_ref, hiv_ref,
            los_ref, his_ref, x0q_ref, x0s_ref, scal_ref,
            xq_ref, xs_ref, y_ref, zr_ref, zv_ref, zs_ref, info_ref, *, n, settings: IPMSettings, warm):
    """One problem (one program): refs hold its padded data (see ``solve``); writes the
    final iterate, its signed row multipliers per group and [iterations, status]."""
    SOLVED, MAX_ITER, P_INF, D_INF, NUM_ERR = (int(v) for v in (
        Status.SOLVED, Status.MAX_ITER, Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE, Status.NUMERICAL_ERROR))
    # loaded once and held for every iteration: loading W, H and A at each use instead (to
    # free registers) measured 4–7× slower relative to the XLA path (docs/qp.md, "The fused kernel")
    H, q, W, soft, p_s = H_ref[...], q_ref[...], W_ref[...], soft_ref[...], ps_ref[...]
    A, b = A_ref[...], b_ref[...]
    lo = (lor_ref[...], lov_ref[...], los_ref[...])
    hi = (hir_ref[...], hiv_ref[...], his_ref[...])
    obj0 = jnp.sum(jnp.where(jax.lax.broadcasted_iota(jnp.int32, scal_ref.shape, 0) == 0, scal_ref[...], 0))
    dtype = q.dtype
    zero = jnp.zeros((), dtype)
    eps = float(jnp.finfo(dtype).eps)
    reg, delta = settings.reg(eps), settings.delta(eps)
    max_shift = settings.max_shift(dtype)
    tol, max_iter = settings.tol, settings.max_iter  # a float and an int (``solve``)
    tol_inf = settings.tol_inf()
    inf = jnp.inf
    up = tuple(h < inf for h in hi)
    dn = tuple(v > -inf for v in lo)
    hi0 = tuple(jnp.where(u, h, 0) for u, h in zip(up, hi))
    lo0 = tuple(jnp.where(d, v, 0) for d, v in zip(dn, lo))
    n_act = jnp.maximum(sum(jnp.sum(u.astype(dtype)) + jnp.sum(d.astype(dtype)) for u, d in zip(up, dn)), 1)
    q_scale = jnp.maximum(eps, _norm(q))

    # products with the structure (kkt.Posture): x = (q̇, s), Cx = W q̇ − soft·s
    Wx = lambda v: jnp.sum(W * v[None, :], axis=1)  # noqa: E731  (M,)
    WTz = lambda z: jnp.sum(W * z[:, None], axis=0)  # noqa: E731  (N,)
    Hx = lambda v: jnp.sum(H * v[None, :], axis=1)  # noqa: E731
    Ax_ = lambda v: jnp.sum(A * v[None, :], axis=1)  # noqa: E731  (P,)
    ATy_ = lambda y: jnp.sum(A * y[:, None], axis=0)  # noqa: E731
    g = lambda xq, xs: (Wx(xq) - soft * xs, xq, xs)  # noqa: E731  the three row groups
    gmap = lambda f, *gs: tuple(f(*a) for a in zip(*gs))  # noqa: E731

    def factor(d, shift):
        """ipm.IPM.factor with kkt.Posture.factor: returns solve(r1q, r1s, w, r2) →
        (dq, ds, dy, dg) for the regularised Newton system (d: Z/T per row group)."""
        d_c, d_q, d_s = d[0], d[1], d[2] + reg
        sigma = p_s + soft * d_c + d_s
        omega = d_c * (p_s + d_s) / sigma
        K = H + jax.lax.dot((W * omega[:, None]).T, W, precision=jax.lax.Precision.HIGHEST)
        K = K + jnp.sum(A[:, :, None] * A[:, None, :], axis=0) / delta  # P rows: too few for a dot
        N = K.shape[0]
        eye = jax.lax.broadcasted_iota(jnp.int32, (N, N), 0) == jax.lax.broadcasted_iota(jnp.int32, (N, N), 1)
        K = K + jnp.where(eye, (d_q + reg)[None, :], 0)
        K = K + jnp.where(eye, shift * K, 0)
        L = _factor(K, n)
        couple = soft * d_c / sigma

        def solve(r1q, r1s, w, r2):
            rq = r1q - w[1] + ATy_(r2) / delta
            rs = r1s - w[2] + soft * w[0]
            dq = _cho_solve(L, rq + WTz(couple * rs - w[0]), n)
            Wdq = Wx(dq)
            ds = rs / sigma + couple * Wdq
            return dq, ds, (Ax_(dq) - r2) / delta, (Wdq - soft * ds, dq, ds)

        return solve

    def residuals(st):
        """ipm.IPM.residuals: (r_dq, r_ds, r_e, r_u, r_l, gap, status)."""
        xq, xs, y, zu, zl, tu, tl = st
        gx = g(xq, xs)
        Pq, Ps = Hx(xq), p_s * xs
        zc = gmap(lambda a, c: a - c, zu, zl)
        ATy, WTzr = ATy_(y), WTz(zc[0])
        CTs = -soft * zc[0]
        ray_q, ray_s = ATy + WTzr + zc[1], CTs + zc[2]
        r_dq, r_ds = Pq + q + ray_q, Ps + ray_s
        Ax = Ax_(xq)
        r_e = Ax - b
        r_u = gmap(lambda u, v, t, h: jnp.where(u, v + t - h, 0), up, gx, tu, hi0)
        r_l = gmap(lambda d, v, t, lw: jnp.where(d, v - t - lw, 0), dn, gx, tl, lo0)
        pres = jnp.maximum(_norm(r_e), _norm(*r_u, *r_l))
        dres = _norm(r_dq, r_ds)
        gap = sum(jnp.sum(t * z) for t, z in zip(tu + tl, zu + zl))
        obj = 0.5 * (jnp.sum(xq * Pq) + jnp.sum(xs * Ps)) + jnp.sum(q * xq) + obj0
        d_scale = jnp.maximum(jnp.maximum(q_scale, _norm(Pq, Ps)),
                              jnp.maximum(_norm(ATy), jnp.maximum(_norm(WTzr, CTs), _norm(zc[1], zc[2]))))
        d_ok = dres <= tol * d_scale
        converged = (pres <= tol) & d_ok & (gap <= tol * jnp.maximum(eps, jnp.abs(obj)))
        z_norm = jnp.maximum(_norm(y), _norm(*zu, *zl))
        support = jnp.sum(b * y) + sum(jnp.sum(h * z) for h, z in zip(hi0, zu)) \
            - sum(jnp.sum(lw * z) for lw, z in zip(lo0, zl))
        p_inf = (pres > tol) & (_norm(ray_q, ray_s) <= tol_inf * z_norm) & (support < -tol_inf * z_norm)
        x_norm = _norm(xq, xs)
        rise = -inf
        for u, d, v in zip(up, dn, gx):
            rise = jnp.maximum(rise, jnp.maximum(jnp.max(jnp.where(u, v, -inf)), jnp.max(jnp.where(d, -v, -inf))))
        d_inf = (~d_ok & (_norm(Pq, Ps) <= tol_inf * x_norm) & (_norm(Ax) <= tol_inf * x_norm)
                 & (rise <= tol_inf * x_norm) & (jnp.sum(q * xq) < -tol_inf * x_norm))
        status = jnp.where(converged, SOLVED, jnp.where(p_inf, P_INF,
                                                         jnp.where(d_inf, D_INF, MAX_ITER)))
        return r_dq, r_ds, r_e, r_u, r_l, gap, status.astype(jnp.int32)

    def newton(st, res, solve, rc_u, rc_l):
        """ipm.IPM.newton: the step and its largest feasible length."""
        xq, xs, y, zu, zl, tu, tl = st
        r_dq, r_ds, r_e, r_u, r_l = res[:5]
        w = gmap(lambda u, d, rcu, rcl, zu_, zl_, ru, rl, tu_, tl_:
                 jnp.where(u, (rcu + zu_ * ru) / tu_, 0) - jnp.where(d, (rcl - zl_ * rl) / tl_, 0),
                 up, dn, rc_u, rc_l, zu, zl, r_u, r_l, tu, tl)
        dq, ds, dy, dg = solve(-r_dq, -r_ds, w, -r_e)
        dtu = gmap(lambda u, ru, v: jnp.where(u, -ru - v, 0), up, r_u, dg)
        dtl = gmap(lambda d, rl, v: jnp.where(d, rl + v, 0), dn, r_l, dg)
        dzu = gmap(lambda u, rc, z, dt, t: jnp.where(u, (rc - z * dt) / t, 0), up, rc_u, zu, dtu, tu)
        dzl = gmap(lambda d, rc, z, dt, t: jnp.where(d, (rc - z * dt) / t, 0), dn, rc_l, zl, dtl, tl)
        step = (dq, ds, dy, dzu, dzl, dtu, dtl)
        return step, max_step(st, step)

    def max_step(st, step):
        a = jnp.asarray(inf, dtype)
        sides = zip(st[5] + st[6] + st[3] + st[4], step[5] + step[6] + step[3] + step[4], up + dn + up + dn)
        for v, dv, mask in sides:  # t_u, t_l, z_u, z_l of every group
            neg = mask & (dv < 0)
            a = jnp.minimum(a, jnp.min(jnp.where(neg, -v / jnp.where(dv < 0, dv, -1), inf)))
        return a

    def add(st, step, alpha):
        return jax.tree_util.tree_map(lambda v, dv: v + alpha * dv, st, step)

    def select(pred, new, old):
        return jax.tree_util.tree_map(lambda u, v: jnp.where(pred, u, v), new, old)

    def weights(st):
        _, _, _, zu, zl, tu, tl = st
        return gmap(lambda u, d, zu_, zl_, tu_, tl_: jnp.where(u, zu_ / tu_, 0) + jnp.where(d, zl_ / tl_, 0),
                    up, dn, zu, zl, tu, tl)

    # start (ipm.IPM.start)
    if warm:
        xq, xs = x0q_ref[...], x0s_ref[...]
    else:
        solve = factor(gmap(lambda u, d: u.astype(dtype) + d.astype(dtype), up, dn), zero)
        zeros = gmap(jnp.zeros_like, lo)
        xq, xs, _, _ = solve(-q, jnp.zeros_like(p_s), zeros, b)
    theta = settings.theta(warm)
    gx = g(xq, xs)
    tu = gmap(lambda u, h, v: jnp.where(u, jnp.maximum(h - v, theta), 1), up, hi0, gx)
    tl = gmap(lambda d, lw, v: jnp.where(d, jnp.maximum(v - lw, theta), 1), dn, lo0, gx)
    zu = gmap(lambda u, t: jnp.where(u, theta**2 / t, 0), up, tu)
    zl = gmap(lambda d, t: jnp.where(d, theta**2 / t, 0), dn, tl)
    st0 = (xq, xs, jnp.zeros_like(b), zu, zl, tu, tl)
    status0 = residuals(st0)[-1]
    # carry: (state, status, it, shift, saved state, saved flag). The residuals are not
    # carried but recomputed at the top of each step (ipm.IPMState carries them): fewer values
    # held across iterations for one more residual evaluation per step — not measured
    # against carrying them
    carry0 = (st0, status0, jnp.zeros((), jnp.int32), zero, st0, jnp.zeros((), jnp.int32))

    def active(carry):
        return (carry[1] == MAX_ITER) & (carry[2] < max_iter)

    def step(carry):
        st, status, it, shift, saved, failed = carry
        _, _, _, zu, zl, tu, tl = st
        res = residuals(st)
        solve = factor(weights(st), shift)
        mu = res[5] / n_act
        neg_tz = (gmap(lambda t, z: -t * z, tu, zu), gmap(lambda t, z: -t * z, tl, zl))
        aff, a_aff = newton(st, res, solve, *neg_tz)
        a_aff = jnp.minimum(1.0, a_aff)
        _, _, _, dzu, dzl, dtu, dtl = aff
        mu_aff = sum(jnp.sum((t + a_aff * dt) * (z + a_aff * dz))
                     for t, dt, z, dz in zip(tu + tl, dtu + dtl, zu + zl, dzu + dzl)) / n_act
        sigma = jnp.clip(mu_aff / jnp.maximum(mu, jnp.finfo(dtype).tiny), 0, 1) ** 3
        rc_u = gmap(lambda u, t, z, dt, dz: jnp.where(u, -t * z + sigma * mu - dt * dz, 0), up, tu, zu, dtu, dzu)
        rc_l = gmap(lambda d, t, z, dt, dz: jnp.where(d, -t * z + sigma * mu - dt * dz, 0), dn, tl, zl, dtl, dzl)
        stp, a_max = newton(st, res, solve, rc_u, rc_l)
        alpha = jnp.minimum(1.0, settings.step_fraction * a_max)
        new = add(st, stp, alpha)
        new_res = residuals(new)
        total = sum(jnp.sum(v) for v in jax.tree_util.tree_leaves(new)) + jnp.sum(new_res[0]) + jnp.sum(new_res[1])
        finite = _finite(total)
        keep = ~finite & (failed == 0)
        saved = select(keep, st, saved)
        failed = jnp.where(keep, 1, failed)
        first, growth = settings.first_shift(eps), settings.shift_growth
        new_shift = jnp.where(finite, jnp.where(shift > first, shift / growth, 0.0),
                              jnp.maximum(growth * shift, first))
        status = jnp.where(finite, new_res[-1], jnp.where(new_shift > max_shift, NUM_ERR, status))
        return select(finite, new, st), status.astype(jnp.int32), it + 1, new_shift.astype(dtype), saved, failed

    st, status, it, _, saved, failed = jax.lax.while_loop(active, step, carry0)
    # finish (ipm.IPM.finish)
    revert = (failed > 0) & ((status == MAX_ITER) | (status == NUM_ERR))
    xq, xs, y, zu, zl, _, _ = select(revert, saved, st)
    out = (xq, xs, y) + gmap(lambda a, c: a - c, zu, zl)
    total = sum(jnp.sum(v) for v in out) + sum(jnp.sum(v) for v in zu + zl)
    finite = _finite(total)
    status = jnp.where(finite & ~revert, status, NUM_ERR)
    for ref, v in zip((xq_ref, xs_ref, y_ref, zr_ref, zv_ref, zs_ref), out):
        ref[...] = jnp.where(finite, v, 0)
    slot = jax.lax.broadcasted_iota(jnp.int32, info_ref.shape, 0)
    info_ref[...] = jnp.where(slot == 0, it, status).astype(jnp.int32)


def _pad(v, size, value):
    """Pad the last axis of v to ``size`` with ``value``."""
    extra = size - v.shape[-1]
    return v if extra == 0 else jnp.pad(v, [(0, 0)] * (v.ndim - 1) + [(0, extra)], constant_values=value)


def check(kkt, settings: IPMSettings) -> None:
    """A ValueError unless the problem has the posture structure and no restart is asked
    for (this backend's limits)."""
    if not isinstance(kkt, Posture) or settings.restart:
        raise ValueError("backend 'pallas' solves solve_posture_qp's problems, without restart")


def solve(kkt: Posture, problem: Problem, settings: IPMSettings, *, interpret=None) -> Solution:
    """Solve one posture problem (a ``kkt.Posture``: H (n, n), W (m, n), soft, p_s (m,); the
    problem's q (n + m,), A (p, n + m), b (p,), lo, hi (m + n + m,), x0 (n + m,) or None;
    resolved ``settings``: tol, max_iter) by the fused kernel: the ``Solution`` of the XLA
    backend's ``solve``, up to round-off. Vmapped, the batch becomes the kernel's
    grid. interpret: None runs Pallas's interpret mode on a CPU. The warps per program
    (``NUM_WARPS``) are read when the call is traced."""
    check(kkt, settings)
    from jax.experimental import pallas as pl  # lazy: 0.5 s of import, only for this backend

    q, A, b, lo, hi = problem.q, problem.A, problem.b, problem.lo, problem.hi
    x0, obj0 = problem.x0, problem.obj0
    assert settings.tol is not None and settings.max_iter is not None, "solve takes resolved settings"
    settings = dataclasses.replace(settings, tol=float(settings.tol), max_iter=int(settings.max_iter))
    H, p_s, W, soft = kkt.H, kkt.p_s, kkt.W, kkt.soft
    n, m, p = H.shape[-1], W.shape[0], b.shape[0]
    dtype = q.dtype
    N, M, P = _pow2(n, 16), _pow2(m, 16), _pow2(p, 2)
    eye_pad = jnp.diag((jnp.arange(N) >= n).astype(dtype))
    Hp = jnp.pad(H, ((0, N - n), (0, N - n))) + eye_pad
    Wp = jnp.pad(W, ((0, M - m), (0, N - n)))
    Ap = jnp.pad(A[:, :n], ((0, P - p), (0, N - n)))
    groups_lo = (lo[:m], lo[m:m + n], lo[m + n:])
    groups_hi = (hi[:m], hi[m:m + n], hi[m + n:])
    sizes = (M, N, M)
    lo_p = [_pad(v, s, -jnp.inf) for v, s in zip(groups_lo, sizes)]
    hi_p = [_pad(v, s, jnp.inf) for v, s in zip(groups_hi, sizes)]
    x0q = _pad(jnp.zeros((n,), dtype) if x0 is None else x0[:n], N, 0)
    x0s = _pad(jnp.zeros((m,), dtype) if x0 is None else x0[n:], M, 0)
    scal = jnp.stack([jnp.asarray(obj0, dtype), jnp.zeros((), dtype)])
    args = (Hp, _pad(q[:n], N, 0), Wp, _pad(soft, M, 0), _pad(p_s, M, 1), Ap, _pad(b, P, 0),
            lo_p[0], hi_p[0], lo_p[1], hi_p[1], lo_p[2], hi_p[2], x0q, x0s, scal)
    out_shape = [jax.ShapeDtypeStruct((s,), dtype) for s in (N, M, P, M, N, M)]
    out_shape.append(jax.ShapeDtypeStruct((2,), jnp.int32))
    if interpret is None:
        interpret = jax.default_backend() == "cpu"
    params = {} if interpret else dict(compiler_params=_triton_params(NUM_WARPS))
    kernel = functools.partial(_kernel, n=n, settings=settings, warm=x0 is not None)
    xq, xs, y, zr, zv, zs, info = pl.pallas_call(kernel, out_shape=tuple(out_shape), interpret=interpret,
                                                 **params)(*args)
    x = jnp.concatenate([xq[:n], xs[:m]])
    zc = jnp.concatenate([zr[:m], zv[:n], zs[:m]])
    return Solution(x=x, y=y[:p], z_u=jnp.maximum(zc, 0), z_l=jnp.maximum(-zc, 0), iterations=info[0],
                    status=info[1])


def _triton_params(num_warps):
    from jax.experimental.pallas import triton as pltriton

    return pltriton.CompilerParams(num_warps=num_warps, num_stages=1)
