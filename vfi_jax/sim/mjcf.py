"""Export a ``Robot`` as a MuJoCo MJCF model.

Mapping (docs/robot.md)
-----------------------
- Body ``torso`` with a free joint ``root``; bodies ``<leg>_coxa``, ``<leg>_femur``,
  ``<leg>_tibia`` (each with a hinge joint of the same name about its local z, range =
  the YAML limits) and ``<leg>_foot`` (welded to the tibia). MuJoCo body frames are our
  body frames (``Kinematics.joints``, ``Kinematics.foot_poses``).
- The DH convention is written out in MuJoCo's own terms, independently of our FK, so
  that MuJoCo is a true oracle for it: the coxa body sits at the hip position with
  ``euler="0 0 yaw+θ0₁"``; each next body at ``pos="a 0 d"`` with ``euler="α 0 θ0"``
  (intrinsic x-y-z: rot_x(α) then rot_z(θ0), i.e. trans_z(d) trans_x(a) rot_x(α) of the
  DH link followed by the next joint's θ offset), so a hinge's qpos equals our θ.
- Explicit ``<inertial>`` per body (mass, CoM, principal moments from the YAML), so
  MuJoCo's CoM is ours; geoms carry no mass.
- Geoms: a box for the trunk, a capsule per collision segment and a sphere per collision
  point with a positive radius (the feet); radius-0 primitives (the trunk corners) have
  no geom. Sites ``torso`` and ``foot_<leg>`` (at the
  foot points).
- qpos = [x y z, qw qx qy qz, θ] (``qpos_from_q``), qvel has 6 + n_joints entries.
- Keyframe ``home``: ``vfi_jax.robot.home_configuration``; the torso body is placed at
  that height, so at qpos0 the straight legs are clear of z = 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax.robot import JOINTS, LEG_BODIES, POS, ROT, Robot, home_configuration


def qpos_from_q(q):
    """Our q ``(..., n_q)`` → MuJoCo qpos ``(..., n_q)``: [p, r, θ]."""
    q = jnp.asarray(q)
    return jnp.concatenate([q[..., POS], q[..., ROT], q[..., JOINTS]], axis=-1)


def q_from_qpos(qpos):
    """MuJoCo qpos ``(..., n_q)`` → our q: [r, p, θ]."""
    qpos = jnp.asarray(qpos)
    return jnp.concatenate([qpos[..., 3:7], qpos[..., 0:3], qpos[..., JOINTS]], axis=-1)


def _f(x) -> str:
    """Numbers at full float64 precision, space-separated."""
    return " ".join(repr(float(v)) for v in np.ravel(x))


def _inertial(robot: Robot, b: int) -> str:
    return (
        f'<inertial pos="{_f(robot.body_com[b])}" mass="{_f(robot.body_mass[b])}" '
        f'diaginertia="{_f(robot.body_inertia[b])}"/>'
    )


def _geoms(robot: Robot, b: int) -> list[str]:
    name = robot.body_names[b]
    out = []
    for i in (i for i, body in enumerate(robot.segment_body) if body == b):
        if float(robot.segment_radius[i]) > 0:
            out.append(
                f'<geom name="{robot.segment_names[i]}" type="capsule" '
                f'fromto="{_f(robot.segment_endpoints[i])}" size="{_f(robot.segment_radius[i])}"/>'
            )
    for i in (i for i, body in enumerate(robot.point_body) if body == b):
        if float(robot.point_radius[i]) > 0:
            out.append(
                f'<geom name="{robot.point_names[i]}" type="sphere" '
                f'pos="{_f(robot.point_position[i])}" size="{_f(robot.point_radius[i])}"/>'
            )
    if name == "torso":
        out.append(f'<geom name="torso" type="box" size="{_f(0.5 * robot.torso_box)}"/>')
    return out


def robot_to_mjcf(robot: Robot, *, head=(), world=(), tail=()) -> str:
    """The MJCF XML text of ``robot`` (see the module docstring for the mapping).

    ``head``, ``world`` and ``tail`` are extra XML lines (for scenes, ``vfi_jax.sim.scene``):
    after ``<compiler>`` (options, defaults, assets), in ``<worldbody>`` before the torso
    (lights, environment geoms), and after ``</worldbody>`` (actuators)."""
    home = np.asarray(home_configuration(robot))
    dh = {k: np.asarray(getattr(robot, f"dh_{k}")) for k in ("theta", "d", "a", "alpha")}
    lines = [
        f'<mujoco model="{robot.name}">',
        '  <compiler angle="radian" eulerseq="xyz" autolimits="true"/>',
        *(f"  {h}" for h in head),
        "  <worldbody>",
        *(f"    {w}" for w in world),
        f'    <body name="torso" pos="{_f(home[POS])}">',
        '      <freejoint name="root"/>',
        f"      {_inertial(robot, 0)}",
        *(f"      {g}" for g in _geoms(robot, 0)),
        '      <site name="torso" pos="0 0 0" size="0.01"/>',
    ]
    for k, leg in enumerate(robot.leg_names):
        indent = "      "
        for i, body in enumerate(LEG_BODIES):
            b = robot.body_index(leg, body)
            offset = dh["theta"][k, i] if i < 3 else 0.0  # the θ offset of this body's joint
            if i == 0:
                pos: jax.Array | list[float] = robot.hip_position[k]
                euler = [0.0, 0.0, float(robot.hip_yaw[k]) + offset]
            else:
                pos = [dh["a"][k, i - 1], 0.0, dh["d"][k, i - 1]]
                euler = [dh["alpha"][k, i - 1], 0.0, offset]
            lines.append(
                f'{indent}<body name="{robot.body_names[b]}" pos="{_f(pos)}" euler="{_f(euler)}">'
            )
            indent += "  "
            if body != "foot":
                j = 3 * k + i
                lines.append(
                    f'{indent}<joint name="{robot.joint_names[j]}" type="hinge" axis="0 0 1" '
                    f'range="{_f(robot.joint_lower[j])} {_f(robot.joint_upper[j])}"/>'
                )
            lines.append(f"{indent}{_inertial(robot, b)}")
            lines += [f"{indent}{g}" for g in _geoms(robot, b)]
            if body == "foot":
                lines.append(f'{indent}<site name="foot_{leg}" pos="0 0 0" size="0.005"/>')
        for _ in LEG_BODIES:
            indent = indent[:-2]
            lines.append(f"{indent}</body>")
    lines += [
        "    </body>",
        "  </worldbody>",
        *(f"  {t}" for t in tail),
        "  <keyframe>",
        f'    <key name="home" qpos="{_f(qpos_from_q(home))}"/>',
        "  </keyframe>",
        "</mujoco>",
        "",
    ]
    return "\n".join(lines)
