"""The legged robot: the ``Robot`` pytree, its kinematics and Jacobians (no YAML: a robot
file becomes a ``Robot`` in ``vfi_jax.config.robot``, ``load_robot``).

Configuration (paper §2, ``configs/robots/corin.yaml``)
-------------------------------------------------------
``q = [qw qx qy qz, x y z, θ]`` of shape ``(*batch, 7 + 3·n_legs)`` (25 for Corin): the
torso quaternion r, the torso position p in the world (m), then the joint angles (rad)
leg by leg in ``robot.leg_names`` order, each leg (coxa, femur, tibia). The torso pose is
x_T = r + ε ½ p r. Slices: ``q[ROT]``, ``q[POS]``, ``q[JOINTS]``.

Frames
------
Each leg is a standard-DH chain from its hip frame o_k (fixed in the torso):
link i = rot_z(θ_i + θ0_i) · trans_z(d_i) · trans_x(a_i) · rot_x(α_i). The *body frame* of
coxa, femur and tibia is the frame in which the body's joint turns, after the rotation:
x_T o_k ∏_{j<i} link_j · rot_z(θ_i + θ0_i). Its origin lies on the joint axis, its z is
the axis and the link runs from 0 to (a_i, 0, d_i) in it (URDF link frames, MuJoCo body
frames). The *foot frame* is the DH frame after the tibia; its origin is the *foot point*,
the centre of the foot sphere. Bodies are numbered torso, then per leg coxa, femur, tibia,
foot (``robot.body_names``).

Jacobians and the quaternion columns (constraint (12), ``shared/reference/vfi_math.md`` §4)
-----------------------------------------------------------------------------------------
``kinematics_and_jacobians`` returns ∂f/∂q for every field f of ``Kinematics``, with a
trailing axis of size 25 (forward-mode autodiff, structured by leg; equal to
``jax.jacfwd(forward_kinematics)``). Columns 0–3 are the *ambient*
partials ∂f/∂vec4(r) of the polynomial extension of f off S³ (FK does not normalise r:
points scale like |r|²). So ``J q̇`` is the rate of f only for quaternion rates tangent to
S³, ⟨ṙ, r⟩ = 0, which is exactly the equality (12) every QP of the posture generator
keeps. Under (12) the extension does not matter. Equivalently, with the world angular
velocity ω as variable, vec4(ṙ) = ½ R(r) [0; ω] (``dq.haminus4``), so the ω-columns are
``J[..., :4] @ (½ haminus4(r)[:, 1:])``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import dq

ROT = slice(0, 4)
POS = slice(4, 7)
JOINTS = slice(7, None)

JOINT_KINDS = ("coxa", "femur", "tibia")
LEG_BODIES = ("coxa", "femur", "tibia", "foot")

_EX = np.array([1.0, 0.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])

# ----------------------------------------------------------------------------------
# Pytrees
# ----------------------------------------------------------------------------------


def _static(**kw):
    return field(metadata={"static": True}, **kw)


TORSO_BOX = -1  # in Robot.self_collision_pairs: the trunk box (``torso_box``, centred on the torso frame)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Robot:
    """A legged robot with 3-joint legs (n_legs legs, n_b = 1 + 4·n_legs bodies).

    Array fields (pytree leaves, float64; lengths m, angles rad, masses kg):
      hip_position (n_legs, 3), hip_yaw (n_legs,): hip frames o_k in the torso frame
        (position, rotation about the torso z).
      dh_theta, dh_d, dh_a, dh_alpha (n_legs, 3): standard DH θ offsets, d, a, α.
      joint_lower, joint_upper, home_joints (n_joints,): limits and home posture of θ.
      body_mass (n_b,), body_com (n_b, 3) in body frames, body_inertia (n_b, 3):
        principal moments about the CoM in body axes (kg m², MJCF only).
      torso_box (3,): trunk box extents (MJCF geom only).
      foot_radius (n_legs,): foot sphere radii.
      point_position (n_p, 3), point_radius (n_p,): collision spheres in body frames.
      segment_endpoints (n_s, 2, 3), segment_radius (n_s,): collision capsules.
    Static fields: names, the body index of every collision primitive, and
    ``torque_limit`` (N m), the largest torque of every joint's actuator (inf: none given).
    """

    hip_position: jax.Array
    hip_yaw: jax.Array
    dh_theta: jax.Array
    dh_d: jax.Array
    dh_a: jax.Array
    dh_alpha: jax.Array
    joint_lower: jax.Array
    joint_upper: jax.Array
    home_joints: jax.Array
    body_mass: jax.Array
    body_com: jax.Array
    body_inertia: jax.Array
    torso_box: jax.Array
    foot_radius: jax.Array
    point_position: jax.Array
    point_radius: jax.Array
    segment_endpoints: jax.Array
    segment_radius: jax.Array
    name: str = _static()
    torque_limit: float = _static()
    leg_names: tuple[str, ...] = _static()
    body_names: tuple[str, ...] = _static()
    point_names: tuple[str, ...] = _static()
    point_body: tuple[int, ...] = _static()
    segment_names: tuple[str, ...] = _static()
    segment_body: tuple[int, ...] = _static()
    # (a, b) pairs of capsule indices (``capsule_names``; TORSO_BOX: the trunk box) kept apart by (9)
    self_collision_pairs: tuple[tuple[int, int], ...] = _static(default=())

    @property
    def n_legs(self) -> int:
        return len(self.leg_names)

    @property
    def n_joints(self) -> int:
        return 3 * self.n_legs

    @property
    def n_q(self) -> int:
        """Length of q: 4 (quaternion) + 3 (position) + n_joints."""
        return 7 + self.n_joints

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``<leg>_coxa``, ``<leg>_femur``, ``<leg>_tibia`` in q order."""
        return tuple(f"{leg}_{kind}" for leg in self.leg_names for kind in JOINT_KINDS)

    def body_index(self, leg: str, body: str) -> int:
        """Index in ``body_names`` of ``body`` (coxa, femur, tibia, foot) of ``leg``."""
        return 1 + 4 * self.leg_names.index(leg) + LEG_BODIES.index(body)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Kinematics:
    """Forward kinematics at q (world frame; positions in m). From
    ``kinematics_jacobians`` every field carries an extra trailing axis of size n_q.

      torso (*batch, 8): torso pose x_T.
      joints (*batch, n_legs, 3, 8): body frames of coxa, femur, tibia (origin on the
        joint axis, z = axis; = MuJoCo body xpos/xquat).
      foot_poses (*batch, n_legs, 8): foot frames.
      feet (*batch, n_legs, 3): foot points (foot sphere centres).
      links (*batch, n_legs, 3, 2, 3): coxa, femur, tibia as segments from their joint to
        the next joint (the tibia to the foot point).
      points (*batch, n_p, 3): collision sphere centres (``robot.point_names``).
      segments (*batch, n_s, 2, 3): collision capsule endpoints (``robot.segment_names``).
      com (*batch, 3): whole-body centre of mass.
    """

    torso: jax.Array
    joints: jax.Array
    foot_poses: jax.Array
    feet: jax.Array
    links: jax.Array
    points: jax.Array
    segments: jax.Array
    com: jax.Array


# ----------------------------------------------------------------------------------
# Kinematics
# ----------------------------------------------------------------------------------

def _mul(a, b):
    """``dq.mul`` behind an optimisation barrier. Without it XLA:CPU fuses the whole DH
    chain into one loop that recomputes shared factors for every output element (FK of
    1024 configurations: 40 ms without, 5 ms with)."""
    return jax.lax.optimization_barrier(dq.mul(a, b))


def _rotation(axis, angle):
    """Unit quaternion ``(..., 4)`` of a rotation by ``angle`` (...,) about a fixed unit
    ``axis``, in the dtype of ``angle``."""
    return dq.rotation_quaternion(jnp.asarray(axis, angle.dtype), angle)


def _rotation_pose(axis, angle):
    """Pose ``(..., 8)`` of a rotation by ``angle`` (...,) about a fixed unit ``axis``."""
    r = _rotation(axis, angle)
    return dq.from_parts(r, jnp.zeros_like(r))


def _push(fn, x, dx):
    """Directional derivatives of ``fn`` at ``x`` along the columns of ``dx`` (tangent
    index last): a pytree like ``fn(x)`` with a trailing axis of ``dx.shape[-1]``."""
    return jax.vmap(lambda t: jax.jvp(fn, (x,), (t,))[1], in_axes=-1, out_axes=-1)(dx)


def _on_columns(fn, d):
    """Apply a map of the last axis (8 or 3 entries) to every column of ``d`` (..., k, c)."""
    return jnp.moveaxis(fn(jnp.moveaxis(d, -1, -2)), -2, -1)


def _expand(x, n):
    """``x`` (*batch, k) → (*batch, 1 × n, k), to broadcast against n more axes."""
    return x.reshape(x.shape[:-1] + (1,) * n + x.shape[-1:])


def _hips(robot: Robot) -> jax.Array:
    """Hip frames o_k in the torso frame ``(n_legs, 8)``."""
    return dq.pose(_rotation(_EZ, robot.hip_yaw), robot.hip_position)


def _links(robot: Robot) -> jax.Array:
    """Fixed part of each DH link, trans_z(d) · trans_x(a) · rot_x(α): the pose of the
    next joint's frame (before its rotation) in a body frame ``(n_legs, 3, 8)``."""
    offset = jnp.stack([robot.dh_a, jnp.zeros_like(robot.dh_a), robot.dh_d], axis=-1)
    return dq.pose(_rotation(_EX, robot.dh_alpha), offset)


def _leg_chain(hip, dh_theta, link, theta):
    """Body frames of coxa, femur, tibia and foot in the torso frame ``(..., 4, 8)``, from
    hip frames (..., 8), θ offsets (..., 3), link transforms (..., 3, 8), θ (..., 3)."""
    frame = hip
    bodies = []
    for i in range(3):
        body = _mul(frame, _rotation_pose(_EZ, theta[..., i] + dh_theta[..., i]))
        bodies.append(body)
        frame = _mul(body, link[..., i, :])
    bodies.append(frame)
    return jnp.stack(bodies, axis=-2)


def _all_bodies(legs):
    """Poses of all bodies in the torso frame ``(*batch, n_b, 8)`` (torso = identity) from
    the leg bodies (*batch, n_legs, 4, 8)."""
    batch = legs.shape[:-3]
    torso = jnp.broadcast_to(dq.identity(legs.dtype), batch + (1, 8))
    return jnp.concatenate([torso, legs.reshape(batch + (-1, 8))], axis=-2)


def _local_points(robot: Robot, bodies):
    """Point-valued kinematics in the torso frame from the body poses (*batch, n_b, 8):
    feet, links, collision points and segments, and every body's CoM (n_b, 3)."""
    batch = bodies.shape[:-2]
    legs = bodies[..., 1:, :].reshape(batch + (robot.n_legs, 4, 8))
    origins = dq.translation(legs)
    point_body = np.asarray(robot.point_body, dtype=int)
    segment_body = np.asarray(robot.segment_body, dtype=int)
    return {
        "feet": origins[..., 3, :],
        "links": jnp.stack([origins[..., :3, :], origins[..., 1:, :]], axis=-2),
        "points": dq.transform_point(bodies[..., point_body, :], robot.point_position),
        "segments": dq.transform_point(
            bodies[..., segment_body, None, :], robot.segment_endpoints
        ),
        "body_com": dq.transform_point(bodies, robot.body_com),
    }


def _world(robot: Robot, torso, legs, local) -> Kinematics:
    """Map torso-frame kinematics to the world through the torso pose (*batch, 8)."""
    weights = robot.body_mass / jnp.sum(robot.body_mass)
    com = jnp.einsum("...bi,b->...i", local["body_com"], weights)
    return Kinematics(
        torso=torso,
        joints=dq.mul(_expand(torso, 2), legs[..., :3, :]),
        foot_poses=dq.mul(_expand(torso, 1), legs[..., 3, :]),
        feet=dq.transform_point(_expand(torso, 1), local["feet"]),
        links=dq.transform_point(_expand(torso, 3), local["links"]),
        points=dq.transform_point(_expand(torso, 1), local["points"]),
        segments=dq.transform_point(_expand(torso, 2), local["segments"]),
        com=dq.transform_point(torso, com),
    )


def forward_kinematics(robot: Robot, q) -> Kinematics:
    """Kinematics of configurations ``q`` (*batch, n_q); see ``Kinematics`` for the
    fields. Pure, broadcasting over leading axes, jit/vmap friendly (also over robots).

    r is used as given (not normalised), so the result is polynomial in vec4(r); for a
    unit r it is the rigid-body kinematics.
    """
    q = jnp.asarray(q)
    theta = q[..., JOINTS].reshape(q.shape[:-1] + (robot.n_legs, 3))
    torso = dq.pose(q[..., ROT], q[..., POS])
    legs = _leg_chain(_hips(robot), robot.dh_theta, _links(robot), theta)
    return _world(robot, torso, legs, _local_points(robot, _all_bodies(legs)))


def _leg_onehot(robot: Robot, bodies) -> np.ndarray:
    """(len(bodies), n_legs) indicator of the leg each body belongs to (torso: none)."""
    leg = (np.asarray(bodies, dtype=int) - 1) // 4
    return (leg[:, None] == np.arange(robot.n_legs)).astype(np.float64)


def _spread(d, onehot):
    """Per-leg joint columns (n, ..., 3) → columns of all joints (n, ..., 3·n_legs)."""
    out = jnp.einsum("n...c,nk->n...kc", d, onehot.astype(d.dtype))
    return out.reshape(out.shape[:-2] + (-1,))


def _kinematics_and_jacobians_single(robot: Robot, q):
    """Values and Jacobians at one configuration ``(n_q,)``, using the structure
    f = W(x_T, f_local(θ)): torso columns by differentiating the world map W along the 7
    torso-coordinate tangents, joint columns by differentiating each leg's chain along
    its own 3 joints (forward mode) and mapping through the linear part of W."""
    legs_n = robot.n_legs

    def torso_pose(z):
        return dq.pose(z[:4], z[4:])

    def chain(hip, dh_theta, link, theta):
        legs = _leg_chain(hip, dh_theta, link, theta)
        return legs, legs

    torso, d_torso = torso_pose(q[:7]), jax.jacfwd(torso_pose)(q[:7])  # (8,), (8, 7)
    d_legs, legs = jax.vmap(jax.jacfwd(chain, argnums=3, has_aux=True))(
        _hips(robot), robot.dh_theta, _links(robot), q[JOINTS].reshape(legs_n, 3)
    )  # (n_legs, 4, 8, 3), (n_legs, 4, 8)
    bodies = _all_bodies(legs)
    d_bodies = jnp.concatenate([jnp.zeros((1, 8, 3), q.dtype), d_legs.reshape(-1, 8, 3)], axis=0)
    local = _local_points(robot, bodies)
    d_local = _push(lambda b: _local_points(robot, b), bodies, d_bodies)

    value = _world(robot, torso, legs, local)
    j_torso = _push(lambda x: _world(robot, x, legs, local), torso, d_torso)

    def to_world_pose(d):  # joint columns of poses: x_T · dL (linear in dL)
        return _on_columns(lambda t: dq.mul(torso, t), d)

    def to_world_point(d):  # joint columns of points: r du r* (linear in du)
        return _on_columns(lambda t: dq.rotate(torso[:4], t), d)

    per_leg = np.eye(legs_n)
    weights = robot.body_mass / jnp.sum(robot.body_mass)
    d_com = jnp.einsum(
        "bic,b->ic", _spread(d_local["body_com"], _leg_onehot(robot, range(len(weights)))), weights
    )
    j_joints = Kinematics(
        torso=jnp.zeros((8, robot.n_joints), q.dtype),
        joints=_spread(to_world_pose(d_legs[:, :3]), per_leg),
        foot_poses=_spread(to_world_pose(d_legs[:, 3]), per_leg),
        feet=_spread(to_world_point(d_local["feet"]), per_leg),
        links=_spread(to_world_point(d_local["links"]), per_leg),
        points=_spread(to_world_point(d_local["points"]), _leg_onehot(robot, robot.point_body)),
        segments=_spread(
            to_world_point(d_local["segments"]), _leg_onehot(robot, robot.segment_body)
        ),
        com=to_world_point(d_com),
    )
    jac = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=-1), j_torso, j_joints)
    return value, jac


# forward_kinematics compiled once per batch shape, for host code that asks for one
# configuration at a time: run eagerly it dispatches ~400 small operations (75 ms a call on
# the 2-core CPU against 0.5 ms compiled, and more on a GPU, where it was most of a pooled
# plan's start).
forward_kinematics_jit = jax.jit(forward_kinematics)


@jax.jit
def kinematics_and_jacobians(robot: Robot, q) -> tuple[Kinematics, Kinematics]:
    """``(forward_kinematics(robot, q), J)`` where every field of J is ∂field/∂q with a
    trailing axis of size n_q, e.g. ``J.feet`` (*batch, n_legs, 3, n_q) and ``J.com``
    (*batch, 3, n_q). Forward-mode autodiff exploiting that each leg depends only on the
    torso coordinates and its own joints; equal to ``jax.jacfwd`` of
    ``forward_kinematics`` (tested), several times cheaper. Vmapped over the batch.

    Jitted, so that the posture generator's several calls inside its loops, vmaps and
    compaction levels trace it once (``docs/robot.md``: tracing ``posture.expand`` took
    98 s without, 38 s with).

    Quaternion columns 0–3 are ambient partials: ``J q̇`` is meaningful only for
    ⟨ṙ, r⟩ = 0 (constraint (12)); see the module docstring.
    """
    q = jnp.asarray(q)
    batch = q.shape[:-1]
    value, jac = jax.vmap(lambda qi: _kinematics_and_jacobians_single(robot, qi))(
        q.reshape(-1, q.shape[-1])
    )
    unflatten = lambda a: a.reshape(batch + a.shape[1:])  # noqa: E731
    return jax.tree.map(unflatten, value), jax.tree.map(unflatten, jac)


def kinematics_jacobians(robot: Robot, q) -> Kinematics:
    """Only the Jacobians of ``kinematics_and_jacobians``: a ``Kinematics`` whose fields carry
    a trailing axis of size n_q, for ``q`` (*batch, n_q)."""
    return kinematics_and_jacobians(robot, q)[1]


# ----------------------------------------------------------------------------------
# Capsules: the collision segments and the foot spheres, as one list
# ----------------------------------------------------------------------------------


def capsule_names(robot: Robot) -> tuple[str, ...]:
    """Names of the capsules: the collision segments (``segment_names``), then each leg's
    foot sphere (``<leg>_foot``), a capsule of zero length."""
    return robot.segment_names + tuple(f"{leg}_foot" for leg in robot.leg_names)


def capsule_bodies(robot: Robot) -> tuple[int, ...]:
    """Body index (``body_names``) of each capsule of :func:`capsule_names`."""
    return robot.segment_body + tuple(robot.body_index(leg, "foot") for leg in robot.leg_names)


def capsule_radius(robot: Robot) -> jax.Array:
    """Radius (n_c,) of each capsule of :func:`capsule_names` (m)."""
    return jnp.concatenate([robot.segment_radius, robot.foot_radius])


def capsules(kin: Kinematics) -> jax.Array:
    """Endpoints (n_c, 2, 3) of the capsules of :func:`capsule_names` from ``kin`` (world, m);
    from a Jacobian ``Kinematics`` their Jacobians (n_c, 2, 3, n_q)."""
    return jnp.concatenate([kin.segments, jnp.stack([kin.feet, kin.feet], axis=1)], axis=0)


def _parent(body: int) -> int:
    """The body a joint joins ``body`` to: the torso for a coxa, else the previous link."""
    return 0 if (body - 1) % 4 == 0 else body - 1


def candidate_self_collision_pairs(robot: Robot) -> tuple[tuple[int, int], ...]:
    """Every capsule pair that (9) could keep apart: two capsules of bodies that are neither
    the same nor joined by a joint, and each capsule with the trunk box (``TORSO_BOX``)
    unless its body is a coxa (jointed to the torso). ``scripts/self_collision_pairs.py``
    sweeps the joint ranges to keep those that can meet (``Robot.self_collision_pairs``)."""
    bodies = capsule_bodies(robot)
    out = []
    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            b = bodies[j]
            if a != b and _parent(a) != b and _parent(b) != a:
                out.append((i, j))
        if _parent(a) != 0:
            out.append((i, TORSO_BOX))
    return tuple(out)


# ----------------------------------------------------------------------------------
# Configurations
# ----------------------------------------------------------------------------------


def integrate_configuration(q, q_dot, tau):
    """One step of paper eq. (18) on configurations ``(*batch, n_q)``.

    Torso: x(t + τ) = exp(τ ẋ x*) x with ẋ from (ṙ, ṗ) (``dq.integrate_pose``; r comes
    back unit, D ⊥ P); joints: θ + τ θ̇. ``tau`` (s) is a scalar or ``(*batch,)``.
    """
    q, q_dot = jnp.asarray(q), jnp.asarray(q_dot)
    tau = jnp.asarray(tau)
    r, p = q[..., ROT], q[..., POS]
    x = dq.pose(r, p)
    x_dot = dq.pose_velocity(r, p, q_dot[..., ROT], q_dot[..., POS])
    x_new = dq.integrate_pose(x, x_dot, tau)
    theta = q[..., JOINTS] + tau[..., None] * q_dot[..., JOINTS]
    return jnp.concatenate([dq.rotation(x_new), dq.translation(x_new), theta], axis=-1)


@jax.jit
def home_configuration(robot: Robot, ground: float = 0.0) -> jax.Array:
    """The home posture ``(n_q,)``: torso level at the origin of (x, y), joints at
    ``robot.home_joints``, torso height such that the lowest foot sphere *touches* the
    plane z = ``ground`` (its centre, the foot point, is one foot radius above it).
    For Corin (0, 0.34, −1.85) per leg this gives a torso height of 0.0997 m."""
    theta = robot.home_joints.reshape(robot.n_legs, 3)
    legs = _leg_chain(_hips(robot), robot.dh_theta, _links(robot), theta)
    feet = dq.translation(legs[:, 3])  # in the torso frame = world frame at height 0
    height = ground - jnp.min(feet[:, 2] - robot.foot_radius)
    q0 = jnp.concatenate([jnp.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), robot.home_joints])
    return q0.at[6].set(height)


def random_configuration(robot: Robot, key, shape=(), position_range: float = 1.0) -> jax.Array:
    """Random configurations ``(*shape, n_q)``: uniform unit quaternions, positions
    uniform in [−position_range, position_range]³ (m), joints uniform within limits."""
    k_r, k_p, k_t = jax.random.split(key, 3)
    r = jax.random.normal(k_r, tuple(shape) + (4,))
    r = r / jnp.linalg.norm(r, axis=-1, keepdims=True)
    p = jax.random.uniform(k_p, tuple(shape) + (3,), minval=-position_range, maxval=position_range)
    theta = jax.random.uniform(
        k_t, tuple(shape) + (robot.n_joints,), minval=robot.joint_lower, maxval=robot.joint_upper
    )
    return jnp.concatenate([r, p, theta], axis=-1)
