"""CVBFP's posture generator: the non-linear program in q ∈ R²⁵ of a lift or a place call, and
its solution with a real NLP solver (SciPy's SLSQP by default, on jitted JAX values and
Jacobians), accepted only where our own check of every constraint passes.

The search that calls it is :mod:`vfi_jax.baselines.cvbfp`; docs/cvbfp.md has the
formulation, the solver measurements and why SLSQP.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize as so

from vfi_jax import dq
from vfi_jax import posture as pm
from vfi_jax import scenario as scm
from vfi_jax.environment import active_obstacles, plane_distance
from vfi_jax.guide import desired_orientation
from vfi_jax.robot import POS, ROT, Robot, forward_kinematics

SOLVERS = ("slsqp", "trust-constr", "ipopt")


@dataclass(frozen=True)
class CvbfpSettings:
    """CVBFP's own settings (the rest — margins, reach, budgets — come from the scenario).

    lift_height: the lifted foot centre at least this far (m) above its foot plane.
    patch_margin: a placed foot centre at least this far (m) inside its patch.
    reg_weight: w_reg of the NLP's regulariser ‖q − q_ref‖² (1/m; q in m and rad).
    sibling_spacing: s, a sibling placement at least this far (m) from the earlier ones.
    max_siblings: placements per (lift node, surface), the first included.
    blocking: keep a placed foot behind its blocking foot (eq. 16, as our generator does).
    solver: one of ``SOLVERS``. max_iter: NLP iterations per call. tol: the solver's tolerance.
    feasibility_tol: largest constraint violation (m, m², 1) our check accepts.
    """

    lift_height: float = 0.01
    patch_margin: float = 0.01
    reg_weight: float = 0.05
    sibling_spacing: float = 0.03
    max_siblings: int = 3
    blocking: bool = True
    solver: str = "slsqp"
    max_iter: int = 200
    tol: float = 1e-8
    feasibility_tol: float = 1e-6


DEFAULT_SETTINGS = CvbfpSettings()


# ----------------------------------------------------------------------------------
# The NLP
# ----------------------------------------------------------------------------------

MAX_SIBLINGS = 8  # rows reserved for the sibling constraint (fixed shapes: one compile)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class NlpData:
    """One posture-generator call, as arrays (one compiled evaluation serves every call of a
    scenario's shapes). Units m.

    q_ref (25,): the parent witness (regulariser target, initial guess). targets (6, 3):
    stance foot centres p_d. foot () int: the FOI. place () bool: place (else lift).
    foot_plane (8,): π of foot centres on the target surface (place) or on the FOI's current
    surface (lift). bounds (V, 8): Π_bound of the target patch. polygon (M, 8): support
    prism planes without the FOI (outward normals). guide_foot (W, 3), n_foot (): the FOI's
    guide; guide_torso (W, 3), n_torso (): the torso's.
    blocker (3,): the blocking foot's centre. avoid (MAX_SIBLINGS, 3): earlier placements.
    """

    q_ref: jax.Array
    targets: jax.Array
    foot: jax.Array
    place: jax.Array
    foot_plane: jax.Array
    bounds: jax.Array
    polygon: jax.Array
    guide_foot: jax.Array
    n_foot: jax.Array
    guide_torso: jax.Array
    n_torso: jax.Array
    blocker: jax.Array
    avoid: jax.Array


@dataclass(frozen=True)
class Nlp:
    """An NLP ready to solve: its data and the NumPy masks of the rows that apply.

    eq_mask (20,): ‖r‖² − 1, 18 foot coordinates, the place row. in_mask: the inequality rows
    of :func:`_constraints` (balance M, collision N·P, feet pairs 15, tilt 3, boundary V,
    lift 1, blocking 1, siblings MAX_SIBLINGS). lower, upper (25,): bounds on q.
    """

    data: NlpData
    eq_mask: np.ndarray
    in_mask: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class NlpResult:
    """One NLP call: ``success`` (our check passed), ``q`` (25,) the (renormalised)
    solution, ``iterations``, ``violation`` the largest constraint violation at q (m, m²
    or 1), ``message`` the solver's, ``time_s`` the solve's wall time."""

    success: bool
    q: np.ndarray
    iterations: int
    violation: float
    message: str
    time_s: float


def _safe_norm(v):
    """‖v‖ along the last axis with a finite gradient at 0."""
    return jnp.sqrt(jnp.maximum(jnp.sum(v**2, axis=-1), 1e-24))


def remaining_length(p, waypoints, n_real):
    """Remaining guide length (m) from p (3,) along a padded polyline ``waypoints`` (W, 3)
    with ``n_real`` real waypoints: the distance to its closest point plus the arc length
    from there to the end (ties → the later segment) — :func:`vfi_jax.planner.remaining_length`
    in JAX, differentiable in p (the segment choice is discrete)."""
    if waypoints.shape[0] == 1:
        return _safe_norm(p - waypoints[0])
    a, b = waypoints[:-1], waypoints[1:]
    ab = b - a
    L2 = jnp.sum(ab**2, axis=-1)
    L = jnp.sqrt(L2)
    t = jnp.clip(jnp.sum((p - a) * ab, axis=-1) / jnp.maximum(L2, 1e-300), 0.0, 1.0)
    d = _safe_norm(a + t[:, None] * ab - p)
    k_all = jnp.arange(L.shape[0])
    valid = k_all < jnp.maximum(n_real - 1, 1)
    k = jax.lax.stop_gradient((L.shape[0] - 1) - jnp.argmin(jnp.where(valid, d, jnp.inf)[::-1]))
    rest = jnp.sum(jnp.where(valid & (k_all > k), L, 0.0))
    return d[k] + (1.0 - t[k]) * L[k] + rest


def _collision_points(robot: Robot, kin, params: pm.PostureParams):
    """Robot points of (8) as in the posture generator: collision points (not the feet's),
    both ends of every collision segment, the feet. Returns points (N, 3), radii (N,) and
    clearances (N,) (feet: ``foot_d_safe``, they may sink R_sphere into a surface)."""
    non_foot = np.array([i for i, b in enumerate(robot.point_body) if not (b > 0 and (b - 1) % 4 == 3)], int)
    pts = jnp.concatenate([kin.points[non_foot], kin.segments.reshape(-1, 3), kin.feet])
    rad = jnp.concatenate([robot.point_radius[non_foot], jnp.repeat(robot.segment_radius, 2), robot.foot_radius])
    n_body = len(non_foot) + 2 * len(robot.segment_names)
    dsafe = jnp.concatenate([jnp.full(n_body, params.d_safe), jnp.full(robot.n_legs, params.foot_d_safe)])
    return pts, rad, dsafe


def _segment_ends_at_feet(robot: Robot, kin):
    """(2 n_s,) bool: segment ends at their leg's foot point with a radius no larger than
    the foot's (covered by the foot sphere: masked, as in the posture generator)."""
    ends = kin.segments.reshape(-1, 3)
    leg = np.repeat([max((b - 1) // 4, 0) for b in robot.segment_body], 2)
    rad = jnp.repeat(robot.segment_radius, 2)
    at = jnp.sum((ends - kin.feet[leg]) ** 2, -1) < 1e-18
    return at & (rad <= robot.foot_radius[leg])


@jax.jit
def _applying_faces(problem: pm.Problem, q):
    """(N, P) bool: the obstacle faces Π_obj(q) that apply to each robot point of
    :func:`_collision_points` at q (25,) (``environment.active_obstacles``; segment ends
    covered by a foot sphere: none)."""
    robot = problem.robot
    kin = forward_kinematics(robot, q)
    pts, _, _ = _collision_points(robot, kin, problem.params)
    n_non_foot = pts.shape[0] - 2 * len(robot.segment_names) - robot.n_legs
    point_ok = jnp.concatenate([jnp.ones(n_non_foot, bool), ~_segment_ends_at_feet(robot, kin),
                                jnp.ones(robot.n_legs, bool)])
    return active_obstacles(problem.env, pts) & point_ok[:, None]


def _objective(problem: pm.Problem, x, data: NlpData, torso_weight, reg_weight):
    """Φ_var(q) + w_reg ‖q − q_ref‖² (m), the NLP's objective (module docstring)."""
    kin = forward_kinematics(problem.robot, x)
    foot_left = remaining_length(kin.feet[data.foot], data.guide_foot, data.n_foot)
    torso_left = remaining_length(x[POS], data.guide_torso, data.n_torso)
    return (jnp.where(data.place, foot_left, 0.0) + torso_weight * torso_left
            + reg_weight * jnp.sum((x - data.q_ref) ** 2))


def _constraints(problem: pm.Problem, x, data: NlpData, patch_margin, lift_height, spacing):
    """(equalities (20,) = 0, inequalities (K,) ≥ 0) of the NLP at x (25,), every row; the
    masks of :class:`Nlp` pick the ones that apply."""
    p, robot, env = problem.params, problem.robot, problem.env
    kin = forward_kinematics(robot, x)
    r = x[ROT]
    p_F = kin.feet[data.foot]
    d_F = plane_distance(p_F, data.foot_plane)
    eq = jnp.concatenate([jnp.sum(r**2, keepdims=True) - 1.0, (kin.feet - data.targets).ravel(), d_F[None]])

    b = p.b_d  # every inequality keeps the VFI generator's buffer: its witnesses pass that generator's check
    balance = -(plane_distance(kin.com[None], data.polygon) + problem.balance_margin + b)  # (M,) eq. (10)
    pts, rad, dsafe = _collision_points(robot, kin, p)
    collision = (plane_distance(pts[:, None, :], env.obstacles[None]) - rad[:, None] - dsafe[:, None] - b).ravel()
    ia, ib = np.triu_indices(robot.n_legs, 1)
    rho = 2.0 * jnp.max(robot.foot_radius) + p.foot_clearance + b
    feet_apart = jnp.sum((kin.feet[ia] - kin.feet[ib]) ** 2, -1) - rho**2  # eq. (9)
    axes = jnp.eye(3, dtype=x.dtype)
    r_des = desired_orientation(problem.guide, x[POS])  # at the torso's position (no gradient), as eq. (14)
    cos_tilt = jnp.sum(dq.rotate(r[None], axes) * dq.rotate(r_des[None], axes), -1) / jnp.sum(r**2)
    tilt = cos_tilt - jnp.cos(p.tilt_max - p.tilt_buffer)  # eq. (14)
    boundary = -(plane_distance(p_F[None], data.bounds) + patch_margin)  # eq. (15)
    lift = (d_F - lift_height)[None]
    x_axis = dq.rotate(r, jnp.array([1.0, 0.0, 0.0], x.dtype)) / jnp.sum(r**2)
    blocking = -jnp.sum((p_F - data.blocker) * x_axis)[None]  # eq. (16)
    avoid = jnp.sum((p_F - data.avoid) ** 2, -1) - spacing**2
    ineq = jnp.concatenate([balance, collision, feet_apart, tilt, boundary, lift, blocking, avoid])
    return eq, ineq


def _coefficients(sc: scm.Scenario, settings: CvbfpSettings) -> jax.Array:
    """The numbers of the NLP that are not per call, as a traced array (changing them
    compiles nothing): [w_reg, m_patch, h_lift, s, torso weight]."""
    return jnp.array([settings.reg_weight, settings.patch_margin, settings.lift_height, settings.sibling_spacing,
                      sc.search.torso_weight], float)


@jax.jit
def _evaluate(problem: pm.Problem, x, data: NlpData, coefficients):
    """Objective, gradient (25,), equalities (20,) and their Jacobian (20, 25), inequalities
    (K,) and their Jacobian (K, 25) at x — the solver's one evaluation; ``coefficients``
    from :func:`_coefficients`."""
    reg_weight, patch_margin, lift_height, spacing, torso_weight = coefficients
    f, g = jax.value_and_grad(_objective, argnums=1)(problem, x, data, torso_weight, reg_weight)

    def cons(y):
        return _constraints(problem, y, data, patch_margin, lift_height, spacing)

    (eq, ineq), (J_eq, J_in) = cons(x), jax.jacfwd(cons)(x)
    return f, g, eq, J_eq, ineq, J_in


def _row_masks(sc: scm.Scenario, data: NlpData, polygon_mask, contact, blocker_ok: bool, n_avoid: int,
               bounds_mask, q=None):
    """(eq_mask (20,), in_mask) of an NLP (see :class:`Nlp`): ``contact`` (6,) the feet held
    besides the FOI, the obstacle faces applying to each robot point at ``q`` (default q_ref)."""
    robot = sc.robot
    place = bool(data.place)
    active = np.asarray(_applying_faces(sc.problem, jnp.asarray(data.q_ref if q is None else q)))
    eq_mask = np.concatenate([[True], np.repeat(np.asarray(contact, bool), 3), [place]])
    n_pairs = robot.n_legs * (robot.n_legs - 1) // 2
    in_mask = np.concatenate([
        np.asarray(polygon_mask, bool), active.ravel(), np.ones(n_pairs, bool), np.ones(3, bool),
        np.asarray(bounds_mask, bool) & place, [not place], [place and blocker_ok],
        (np.arange(MAX_SIBLINGS) < n_avoid) & place,
    ])
    return eq_mask, in_mask


def foot_plane(sc: scm.Scenario, surface: int, foot: int) -> np.ndarray:
    """π (8,) of the foot centres touching ``surface``: the contact plane shifted by the foot radius."""
    pi = np.array(sc.env.surfaces[surface])
    pi[4] += float(sc.robot.foot_radius[foot])
    return pi


def make_nlp(sc: scm.Scenario, q_ref, stance: dict, foot: int, polygon, surface: int | None = None,
             avoid=(), settings: CvbfpSettings = DEFAULT_SETTINGS) -> Nlp:
    """The NLP of lifting (``surface`` None) or placing (on ``surface``) ``foot`` of the
    stance dict ``stance`` from the witness ``q_ref`` (25,); ``polygon`` the
    ``SupportPolygon`` of the stance without the foot (one stance, no batch axis); ``avoid``
    earlier placements (k, 3) of the foot (siblings, at most ``MAX_SIBLINGS``)."""
    place = surface is not None
    here = int(stance["surface"][foot]) if surface is None else int(surface)
    if here < 0:
        raise ValueError(f"make_nlp: foot {foot} has no surface to lift from")
    g = sc.guide
    blocker = int(sc.params.blocking[foot])
    in_contact = np.asarray(stance["in_contact"], bool)
    blocker_ok = settings.blocking and blocker >= 0 and bool(in_contact[blocker])
    avoid = np.asarray(avoid, float).reshape(-1, 3)
    if len(avoid) > MAX_SIBLINGS:
        raise ValueError(f"make_nlp: at most {MAX_SIBLINGS} earlier placements, got {len(avoid)}")
    data = NlpData(
        q_ref=jnp.asarray(q_ref, float), targets=jnp.asarray(stance["feet"], float), foot=jnp.asarray(foot),
        place=jnp.asarray(place), foot_plane=jnp.asarray(foot_plane(sc, here, foot)),
        bounds=sc.env.bounds[here], polygon=jnp.asarray(polygon.planes),
        guide_foot=g.feet[foot], n_foot=g.n_feet_waypoints[foot], guide_torso=g.torso, n_torso=g.n_torso_waypoints,
        blocker=jnp.asarray(stance["feet"][max(blocker, 0)], float),
        avoid=jnp.asarray(np.concatenate([avoid, np.zeros((MAX_SIBLINGS - len(avoid), 3))])),
    )
    held = in_contact & (np.arange(len(in_contact)) != foot)
    eq_mask, in_mask = _row_masks(sc, data, np.asarray(polygon.mask), held, blocker_ok, len(avoid),
                                  np.asarray(sc.env.bounds_mask[here]))
    lo, hi = (np.asarray(v) for v in pm.configuration_limits(sc.robot))
    b = sc.params.b_d
    lower = np.where(np.isfinite(lo), lo + b, -np.inf)
    upper = np.where(np.isfinite(hi), hi - b, np.inf)
    return Nlp(data, eq_mask, in_mask, lower, upper)


class Evaluator:
    """The NumPy face of :func:`_evaluate` for one NLP: the rows that apply, the last
    point's values cached (scipy asks for the objective and each constraint separately)."""

    def __init__(self, sc: scm.Scenario, nlp: Nlp, settings: CvbfpSettings):
        self.sc, self.nlp, self.coefficients = sc, nlp, _coefficients(sc, settings)
        self.x: np.ndarray | None = None
        self.calls = 0

    def __call__(self, x):
        x = np.asarray(x, float)
        if self.x is None or not np.array_equal(x, self.x):
            out = _evaluate(self.sc.problem, jnp.asarray(x), self.nlp.data, self.coefficients)
            f, g, eq, J_eq, ineq, J_in = (np.asarray(v) for v in out)
            m, k = self.nlp.eq_mask, self.nlp.in_mask
            self.values = (float(f), g, eq[m], J_eq[m], ineq[k], J_in[k])
            self.x = x.copy()
            self.calls += 1
        return self.values

    def violation(self, x) -> float:
        """Largest violation at x: |equality|, negative part of an inequality, bound excess."""
        _, _, eq, _, ineq, _ = self(x)
        bound = np.maximum(self.nlp.lower - x, x - self.nlp.upper)
        return float(max(np.max(np.abs(eq), initial=0.0), np.max(-ineq, initial=0.0), np.max(bound, initial=0.0)))


def _run_solver(ev: Evaluator, x0, settings: CvbfpSettings):
    """Run the chosen solver from x0; returns (x, iterations, message)."""
    nlp = ev.nlp
    bounds = so.Bounds(nlp.lower, nlp.upper)
    fun = lambda x: ev(x)[0]  # noqa: E731
    jac = lambda x: ev(x)[1]  # noqa: E731
    c_eq, j_eq = (lambda x: ev(x)[2]), (lambda x: ev(x)[3])
    c_in, j_in = (lambda x: ev(x)[4]), (lambda x: ev(x)[5])
    if settings.solver == "slsqp":
        r = so.minimize(fun, x0, jac=jac, method="SLSQP", bounds=bounds,
                        constraints=[{"type": "eq", "fun": c_eq, "jac": j_eq},
                                     {"type": "ineq", "fun": c_in, "jac": j_in}],
                        options={"maxiter": settings.max_iter, "ftol": settings.tol})
        return r.x, int(r.nit), str(r.message)
    if settings.solver == "trust-constr":
        cons = [so.NonlinearConstraint(c_eq, 0.0, 0.0, jac=j_eq), so.NonlinearConstraint(c_in, 0.0, np.inf, jac=j_in)]
        r = so.minimize(fun, x0, jac=jac, method="trust-constr", bounds=bounds, constraints=cons,
                        hess=so.BFGS(), options={"maxiter": settings.max_iter * 5, "gtol": settings.tol,
                                                 "xtol": settings.tol})
        return r.x, int(r.nit), str(r.message)
    import cyipopt  # optional: only for solver="ipopt"

    r = cyipopt.minimize_ipopt(fun, x0, jac=jac, bounds=list(zip(nlp.lower, nlp.upper)),
                               constraints=[{"type": "eq", "fun": c_eq, "jac": j_eq},
                                            {"type": "ineq", "fun": c_in, "jac": j_in}],
                               options={"max_iter": settings.max_iter, "tol": settings.tol, "print_level": 0,
                                        "sb": "yes"})
    return r.x, int(r.nit), str(r.message)


def solve_nlp(sc: scm.Scenario, nlp: Nlp, settings: CvbfpSettings = DEFAULT_SETTINGS) -> NlpResult:
    """Solve ``nlp`` from its q_ref and check the solution ourselves: the torso quaternion
    renormalised, every row within ``feasibility_tol``, re-evaluated with the obstacle faces
    that apply at the solution."""
    t = time.perf_counter()
    ev = Evaluator(sc, nlp, settings)
    x0 = np.asarray(nlp.data.q_ref, float)
    try:
        x, nit, message = _run_solver(ev, x0, settings)
    except (ValueError, np.linalg.LinAlgError) as e:  # a failed LSQ subproblem: no witness
        return NlpResult(False, x0, 0, float("inf"), f"{type(e).__name__}: {e}", time.perf_counter() - t)
    x = np.asarray(x, float).copy()
    x[ROT] /= np.linalg.norm(x[ROT])
    recheck = dataclasses.replace(nlp, in_mask=_recheck_mask(sc, nlp, x))
    violation = Evaluator(sc, recheck, settings).violation(x) if np.all(np.isfinite(x)) else float("inf")
    return NlpResult(bool(violation <= settings.feasibility_tol), x, nit, violation, message, time.perf_counter() - t)


def _recheck_mask(sc: scm.Scenario, nlp: Nlp, x) -> np.ndarray:
    """``nlp.in_mask`` with its collision rows re-selected at x (the faces applying there)."""
    active = np.asarray(_applying_faces(sc.problem, jnp.asarray(x))).ravel()
    n_bal = int(nlp.data.polygon.shape[0])  # the balance rows come first (_constraints)
    mask = nlp.in_mask.copy()
    mask[n_bal:n_bal + active.size] = active
    return mask
