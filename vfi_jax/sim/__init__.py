"""MuJoCo side of vfi_jax: MJCF export of robots and scenes, validation, physics replay
and rendering.

Importing this package sets ``MUJOCO_GL=egl`` unless the variable is already set, since
MuJoCo picks its offscreen OpenGL backend when it is first imported (docs/validation.md).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
