"""Offscreen rendering of a saved plan with MuJoCo (``vfi-jax render``; docs/validation.md).

MuJoCo renders offscreen through the OpenGL backend named by ``MUJOCO_GL``: ``egl``
(the default ``vfi_jax.sim`` sets when the variable is unset; needs libEGL, e.g. Debian's
``libegl1`` with Mesa for CPU rendering, or an NVIDIA driver) or ``osmesa``
(``libosmesa6``, slower). The variable is read when ``mujoco`` is first imported, so
set it before anything imports MuJoCo if you want another backend.

Output: ``keyframe_<k>.png`` — the start and each executed step's witness posture —
and ``plan.mp4`` (H.264 through the ffmpeg binary of ``imageio-ffmpeg``) of the whole
trajectory, timed like the physics replay (``vfi_jax.sim.replay.sample_times``) and sped
up by ``speed``. With ``overlay`` the stance's contact points (red) and support region
(blue, at the lowest contact's height; ``vfi_jax.sim.validate.support_region``) are drawn.
"""

from __future__ import annotations

import mujoco
import numpy as np

from vfi_jax.sim.replay import sample_times
from vfi_jax.sim.validate import qpos_of, support_region, support_steps


def _camera(lookat, distance, azimuth, elevation):
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def _add_geom(scene, kind, size, pos, rgba, mat=None):
    """Append a geom (``mat`` (3, 3) its rotation, default none) to ``scene``; None if it is full."""
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mat = np.eye(3) if mat is None else np.asarray(mat, float)
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), mat.ravel(),
                        np.asarray(rgba, np.float32))
    scene.ngeom += 1
    return g


def _draw_overlay(scene, points, polygon, z):
    for p in points:
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.02, 0, 0], p, [0.9, 0.1, 0.1, 0.7])
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        g = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, [0.004, 0, 0], np.zeros(3), [0.1, 0.3, 0.9, 1])
        if g is not None:
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, np.r_[a, z], np.r_[b, z])


def render_plan(plan, model, scenario, sim, out_dir, width=640, height=480, fps=30, speed=4.0,
                overlay=False, distance=1.4, azimuth=135.0, elevation=-30.0, video=True):
    """Render ``plan`` on the scene ``model`` into ``out_dir``: keyframe PNGs (height,
    width, RGB) and, if ``video``, ``plan.mp4`` at ``fps``, ``speed`` times the replay's
    pace. Width and height (px) must be even (H.264). Returns the list of files written."""
    import imageio_ffmpeg
    from matplotlib.image import imsave

    if width % 2 or height % 2:
        raise ValueError(f"width and height must be even for H.264, got {width}x{height}")
    out_dir.mkdir(parents=True, exist_ok=True)
    data = mujoco.MjData(model)
    qpos = qpos_of(plan.q)
    renderer = mujoco.Renderer(model, height=height, width=width)
    cap = float(scenario.params.support.max_normal_force)
    mu = np.asarray(plan.meta["friction"], float)
    stance_of_step = [before for _, before in support_steps(plan)]  # the stance each step holds
    overlays = {}

    def overlay_of(stance):
        if stance not in overlays:
            c = plan.stance_in_contact[stance]
            pts, nrm = plan.stance_points[stance, c], plan.stance_normals[stance, c]
            poly = support_region(pts, nrm, mu[plan.stance_surface[stance, c]], cap)
            overlays[stance] = (pts, poly, float(pts[:, 2].min()) + 0.002)
        return overlays[stance]

    def frame(i, stance):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera=_camera(data.qpos[:3], distance, azimuth, elevation))
        if overlay:
            _draw_overlay(renderer.scene, *overlay_of(stance))
        return renderer.render()

    files = []
    ends = [0] + [int(np.where(plan.step == k)[0][-1]) for k in range(len(plan.witness_q))]
    for k, i in enumerate(ends):
        path = out_dir / f"keyframe_{k:03d}.png"
        imsave(path, frame(i, k))
        files.append(path)
    if video:
        times = sample_times(plan, sim) / speed
        frames = np.searchsorted(times, np.arange(0.0, times[-1] + 1e-9, 1.0 / fps), side="left")
        path = out_dir / "plan.mp4"
        writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                             pix_fmt_out="yuv420p", macro_block_size=2, quality=7)
        writer.send(None)
        try:
            for i in frames:
                stance = stance_of_step[plan.step[i]] if len(stance_of_step) else 0
                writer.send(np.ascontiguousarray(frame(int(i), stance)))
        finally:
            writer.close()
        files.append(path)
    renderer.close()
    return files
