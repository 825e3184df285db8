"""Planning scenarios as values: the :class:`Scenario` (environment, guide path, start
distribution, goal, search settings) and :class:`SearchSettings`, and the functions on a
loaded scenario. No YAML: a scenario file becomes a ``Scenario`` in
``vfi_jax.config.scenario`` (``load_scenario``; the file format: docs/scenarios.md).

Conventions: metres, radians; the start places Corin's home posture (torso level, every
foot sphere touching z = 0) at (x, y, yaw) drawn from a normal distribution with the given
standard deviations and ``numpy.random.default_rng(seed)`` — the same seed gives the same
start (:func:`start_configuration`). Every start foot must rest on a contact surface
(within ``contact_height`` of its plane, inside its boundary), else :func:`start_stance`
raises a ``ConfigError`` (the loader checks the mean start).

``MAX_HORIZON`` (from :mod:`vfi_jax.search`, where it is written once) is the deepest RHCP search
(horizon plus deepening layers).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from vfi_jax import environment as envm
from vfi_jax import guide as gm
from vfi_jax import posture as pm
from vfi_jax.config import ConfigError
from vfi_jax.robot import Robot, forward_kinematics_jit, home_configuration
from vfi_jax.search import MAX_HORIZON  # noqa: F401  (scenario.MAX_HORIZON: the bound of SearchSettings.horizon)


@dataclass(frozen=True)
class SearchSettings:
    """RHCP settings (``search:`` of a scenario; docs/planner.md).

    horizon: depth k of the local search (1 to ``MAX_HORIZON``). max_steps: executed steps
    before giving up. timeout_s: wall-clock limit (s) on planning, compile time excluded.
    max_posture_calls: posture calls before giving up (None: no limit; checked between
    layers). reach: a (foot, surface) pair is expanded only if
    the patch is within this distance of the foot (m). progress_tol: a branch counts as
    progress if it lowers the potential by at least this (m). torso_weight: weight of the
    torso's remaining path length in the potential. max_backups: backing-up moves allowed
    in a row before the plan fails. deepening: layers searched beyond the horizon where
    no branch to the horizon makes progress (0: none; never deeper than ``MAX_HORIZON``
    layers in all).
    target: the node a branch is scored by, ``"horizon"`` (its leaf, the paper's rule)
    or ``"tree"`` (its lowest-Φ node at any depth; a goal node first, the shallowest).
    balance_weight: w_b of Φ's term w_b · (how far, m, the witness CoM lies outside the
    support of the stance's other feet than its slowest one; 0: off).
    batch_size: posture calls per compiled ``expand``.
    """

    horizon: int = 1
    max_steps: int = 80
    timeout_s: float = 1800.0
    max_posture_calls: int | None = None
    reach: float = 0.3
    progress_tol: float = 0.005
    torso_weight: float = 2.0
    max_backups: int = 8
    deepening: int = 0
    target: str = "horizon"
    balance_weight: float = 0.0
    batch_size: int = 8


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. ``surfaces`` and ``faces`` keep the environment's source
    objects (for plots and MJCF export); ``preset`` names the planner file of its ``params``
    and ``search``; ``problem`` is what the posture generator takes."""

    name: str
    description: str
    source: str
    robot: Robot
    params: pm.PostureParams
    surfaces: tuple
    faces: tuple
    surface_names: tuple
    env: envm.Environment
    guide: gm.GuidePath
    start_xy: np.ndarray
    start_yaw: float
    start_std_xy: float
    start_std_yaw: float
    goal: np.ndarray
    goal_tolerance: float
    goal_height_tolerance: float | None
    search: SearchSettings
    friction: float
    preset: str = "default"  # the planner file it is planned with (configs/planner/<preset>.yaml)
    preset_source: str = ""  # that file's path, so that a plan made with a file of one's own can be reloaded
    problem: pm.Problem | None = field(repr=False, default=None)


def yaw_quaternion(yaw):
    """Unit quaternion (4,) of a rotation by ``yaw`` (rad, a scalar) about the world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _inside_patch(x, surf: envm.Surface, tol: float = 0.0) -> bool:
    """Whether x (3,) lies within ``tol`` of the patch's boundary planes Π_bound."""
    bn, bp = envm.boundary_planes(surf)
    return bool(np.all(np.einsum("kj,kj->k", bn, x - bp) <= tol))


_PATCHES: dict[int, tuple] = {}  # id(surfaces) → (surfaces, their arrays): see _patch_arrays


def _patch_arrays(surfaces: tuple):
    """NumPy arrays of a tuple of patches, cached while the tuple lives (a scenario's
    ``surfaces``): normals (S, 3), first vertices (S, 3), boundary planes (S, V, 3) and
    edges a → b (S, V, 3) each, a patch with fewer vertices repeating its last edge."""
    hit = _PATCHES.get(id(surfaces))
    if hit is None or hit[0] is not surfaces:
        if len(_PATCHES) >= 256:  # scenarios come and go in a long run
            _PATCHES.clear()
        V = max(len(s.vertices) for s in surfaces)
        rows = []
        for s in surfaces:
            v = np.asarray(s.vertices, float)
            bn, bp = envm.boundary_planes(s)
            pad = np.r_[np.arange(len(v)), np.full(V - len(v), len(v) - 1)]
            rows.append((s.normal, v[0], bn[pad], bp[pad], v[pad], np.roll(v, -1, axis=0)[pad]))
        hit = (surfaces, tuple(np.stack(a).astype(float) for a in zip(*rows)))
        _PATCHES[id(surfaces)] = hit
    return hit[1]


def closest_on_patches(p, surfaces: tuple):
    """Closest point (S, 3) of each convex patch of ``surfaces`` to p (3,): the projection
    onto its plane where that lies inside, else the nearest point of its edges."""
    n, v0, bn, bp, a, b = _patch_arrays(surfaces)
    x = p - np.einsum("sj,sj->s", p - v0, n)[:, None] * n
    inside = np.all(np.einsum("skj,skj->sk", bn, x[:, None] - bp) <= 0.0, axis=-1)
    e = b - a
    t = np.clip(np.einsum("skj,skj->sk", x[:, None] - a, e) / np.einsum("skj,skj->sk", e, e), 0.0, 1.0)
    c = a + t[..., None] * e
    k = np.argmin(np.linalg.norm(c - p, axis=-1), axis=-1)
    return np.where(inside[:, None], x, c[np.arange(len(c)), k])


def _closest_on_patch(p, surf: envm.Surface):
    """Closest point of the convex patch to p (3,) (projection, then clamped to edges)."""
    return closest_on_patches(p, (surf,))[0]


def foot_on_nearest_surface(p, surfaces, radius, inset=None):
    """(foot centre (3,), surface index): p (3,) projected onto the nearest patch, one foot
    radius (m) off it along its normal. ``inset``: the patches shrunk by a margin
    (``environment.inset_surface``), same order; the nearest patch is chosen as before,
    and p is projected onto its shrunk copy."""
    cands = closest_on_patches(p, tuple(surfaces))
    k = int(np.argmin(np.linalg.norm(cands - p, axis=-1)))
    c = cands[k] if inset is None else _closest_on_patch(p, inset[k])
    return c + radius * surfaces[k].normal, k


def with_problem(sc: Scenario) -> Scenario:
    """``sc`` with its ``problem`` (robot, environment, guide, parameters) built from its fields."""
    return dataclasses.replace(sc, problem=pm.make_problem(sc.robot, sc.env, sc.guide, sc.params))


def start_configuration(sc: Scenario, seed: int | None) -> np.ndarray:
    """The start q (25,): home posture at (x, y, yaw) ~ N(mean, std²) drawn with
    ``default_rng(seed)`` (``seed=None``: the mean)."""
    xy, yaw = np.array(sc.start_xy, float), float(sc.start_yaw)
    if seed is not None:
        rng = np.random.default_rng(seed)
        xy = xy + sc.start_std_xy * rng.standard_normal(2)
        yaw = yaw + sc.start_std_yaw * rng.standard_normal()
    q = np.array(home_configuration(sc.robot))
    q[0:4] = yaw_quaternion(yaw)
    q[4:6] = xy
    return q


def start_stance(sc: Scenario, q) -> pm.Stance:
    """The stance (feet (6, 3), ...) of start configuration q (25,): each foot on the surface it rests on.
    Raises ``ConfigError`` (field ``start``) if a foot rests on none."""
    feet = np.asarray(forward_kinematics_jit(sc.robot, jnp.asarray(q)).feet)
    radius = np.asarray(sc.robot.foot_radius)
    tol = sc.params.contact_height
    pts, normals, surf = [], [], []
    for i, p in enumerate(feet):
        found = None
        for k, s in enumerate(sc.surfaces):
            d = (p - s.vertices[0]) @ s.normal - radius[i]
            c = p - (d + radius[i]) * s.normal
            if abs(d) <= tol and _inside_patch(c, s, 1e-9):
                found = (p - d * s.normal, s.normal, k)
                break
        if found is None:
            raise ConfigError(
                sc.source, "start",
                f"foot {sc.robot.leg_names[i]} at {np.round(p, 4).tolist()} rests on no contact surface "
                f"(within {tol} m of a surface plane and inside its boundary)",
            )
        pts.append(found[0])
        normals.append(found[1])
        surf.append(found[2])
    return pm.Stance(
        feet=jnp.asarray(np.stack(pts)), normals=jnp.asarray(np.stack(normals)),
        in_contact=jnp.ones(len(feet), bool), surface=jnp.asarray(surf, jnp.int32),
    )


def with_search(sc: Scenario, **changes) -> Scenario:
    """A copy of ``sc`` with search settings changed (e.g. ``horizon=2``)."""
    return dataclasses.replace(sc, search=dataclasses.replace(sc.search, **changes))


def with_params(sc: Scenario, **changes) -> Scenario:
    """A copy of ``sc`` with posture-generator parameters changed (e.g. ``qp_backend="cuda"``)."""
    return with_problem(dataclasses.replace(sc, params=dataclasses.replace(sc.params, **changes)))



@dataclass(frozen=True)
class Shape:
    """The padded sizes of a scenario's problem (its compiled shapes): obstacle faces P,
    activation planes per face A, contact patches S, boundary planes per patch V, guide
    waypoints W, box obstacles K (``environment.make_environment``, ``guide.make_guide``)."""

    P: int
    A: int
    S: int
    V: int
    W: int
    K: int = 1

    def join(self, other: Shape) -> Shape:
        """The smallest shape that holds both."""
        return Shape(*(max(a, b) for a, b in zip(dataclasses.astuple(self), dataclasses.astuple(other))))


def shape(sc: Scenario) -> Shape:
    """The padded sizes of ``sc``'s environment and guide."""
    e = sc.env
    return Shape(e.obstacles.shape[0], e.activation.shape[1], e.surfaces.shape[0], e.bounds.shape[1],
                 sc.guide.n_waypoints, e.boxes.shape[0])


def pad_to(sc: Scenario, size: Shape) -> Scenario:
    """``sc`` with its environment and guide padded to ``size`` (masked planes, repeated
    last waypoints), so that scenarios of one size share compiled posture calls. The
    planning problem is the same, but the QPs get more (inactive) rows, which the
    interior-point method's centring sees: plans move by round-off (1.6e-7 m on flat_ground,
    seed 0, padded to chimney_walking's size; the same steps). Raises ``ValueError`` if
    ``size`` is smaller than the scenario's own."""
    own = shape(sc)
    if own.join(size) != size:
        raise ValueError(f"pad_to: {sc.name} has shape {own}, larger than {size} somewhere")
    if own == size:
        return sc
    env = envm.make_environment(sc.faces, sc.surfaces, size.P, size.A, size.S, size.V, size.K)
    g = sc.guide
    n_feet, n_torso = np.asarray(g.n_feet_waypoints), int(g.n_torso_waypoints)
    guide = gm.make_guide([np.asarray(g.feet)[i, :n_feet[i]] for i in range(len(n_feet))],
                          np.asarray(g.torso)[:n_torso], np.asarray(g.orientation)[:n_torso], n_waypoints=size.W)
    return with_problem(dataclasses.replace(sc, env=env, guide=guide))


def pad_to_common(scenarios) -> list[Scenario]:
    """``scenarios`` padded (:func:`pad_to`) so that those with equal compiled posture
    parameters (``posture.compiled_params``: all but the balance margin, which a Problem
    carries as data) and equal robots share one shape, each group its largest; the order
    is kept."""
    groups: dict = {}
    key = lambda sc: (pm.compiled_params(sc.params), _robot_key(sc.robot))  # noqa: E731
    for sc in scenarios:
        groups[key(sc)] = shape(sc) if key(sc) not in groups else groups[key(sc)].join(shape(sc))
    return [pad_to(sc, groups[key(sc)]) for sc in scenarios]


def _robot_key(robot: Robot):
    """A hashable identity of a robot's values."""
    import jax

    return tuple((leaf.shape, np.asarray(leaf).tobytes()) for leaf in jax.tree.leaves(robot))
