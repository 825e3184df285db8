"""Small built-in scenes for tests, benchmarks and parameter sweeps of the posture
generator (the full scenarios of the planner live in ``configs/scenarios``).

``wall_scene(robot)``: Corin at its home posture on flat ground, a vertical wall on its left
(face at y = 0.36 m, normal −y), a floor patch up to 2 cm from the wall, a wall patch
beside the left feet and a small floor patch 3 m ahead, out of reach. Guide paths move
every foot 0.2 m forward; L1's continues onto the wall patch.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from vfi_jax import environment as envm
from vfi_jax import guide as gm
from vfi_jax import posture as pm
from vfi_jax.robot import Robot, forward_kinematics_jit, home_configuration

FLOOR, WALL, FAR = 0, 1, 2
# (foot, surface) calls of the benchmarks on the wall scene: six floor steps, L1 onto the wall, R1 out of reach
WALL_SCENE_PAIRS = [(f, FLOOR) for f in range(6)] + [(0, WALL), (3, FAR)]
WALL_Y = 0.36


def wall_scene(robot: Robot, params: pm.PostureParams | None = None):
    """(problem, q0 (25,), stance) of the wall scene (module docstring) for ``robot``
    (Corin: ``vfi_jax.config.robot.load_robot()``); ``params`` default to ``PostureParams()``."""
    q0 = home_configuration(robot)
    feet = np.asarray(forward_kinematics_jit(robot, q0).feet)
    faces = [
        envm.Face(np.array([0, 0, 1.0]), np.zeros(3), (), "floor"),
        envm.Face(np.array([0, -1.0, 0]), np.array([0, WALL_Y, 0]), (), "wall"),
    ]
    surfaces = [
        envm.rectangle_surface([0.4, 0, 0], [0, 0, 1], [1, 0, 0], (1.0, WALL_Y - 0.02), 1.0, "floor"),
        envm.rectangle_surface([0.2, WALL_Y, 0.12], [0, -1, 0], [1, 0, 0], (0.3, 0.1), 1.0, "wall"),
        envm.rectangle_surface([3.0, 0, 0], [0, 0, 1], [1, 0, 0], (0.2, 0.2), 1.0, "far"),
    ]
    env = envm.make_environment(faces, surfaces)
    step = np.array([0.2, 0.0, 0.0])
    paths = [np.stack([f, f + step]) for f in feet]
    paths[0] = np.stack([feet[0], feet[0] + step, [0.3, WALL_Y - float(robot.foot_radius[0]), 0.12]])
    height = float(q0[6])
    guide = gm.make_guide(paths, np.array([[0, 0, height], [0.2, 0, height]]), np.array([[1.0, 0, 0, 0]] * 2))
    stance = pm.Stance(
        feet=jnp.asarray(feet),
        normals=jnp.tile(jnp.array([0, 0, 1.0]), (6, 1)),
        in_contact=jnp.ones(6, bool),
        surface=jnp.zeros(6, jnp.int32),
    )
    return pm.make_problem(robot, env, guide, params), q0, stance
