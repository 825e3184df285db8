"""Physics replay of a saved plan in MuJoCo (part of ``vfi-jax validate``; docs/validation.md).

The torso is free under gravity; the 18 position servos of the scene
(``vfi_jax.sim.scene``: MX-64-like gain and torque limit) drive the joints; friction is the
scenario's. Nothing else holds the robot up, so the replay passes only if the planned
stances really carry it.

Timing: the plan is a path, not a trajectory, so the replay gives sample i a duration
max(max_j |Δθ_j| / ``joint_speed``, ‖Δp_torso‖ / ``torso_speed``, one timestep) — a slow,
quasi-static execution, which is what the planner's static balance assumes. Targets are
interpolated linearly in time. The robot first holds the start posture for ``settle_s``
and at the end the final one for ``hold_s``.

Two controllers (``control.mode``; docs/validation.md measures both):

- ``force`` (default): the balance controller of ``vfi_jax.sim.control`` — the holding
  legs are torque-controlled so that the contact forces return the torso to the plan,
  within the friction pyramids and the servo torque limit, feet on walls pressed with at
  least ``min_normal`` · weight; a holding foot the distribution leaves (almost) unloaded,
  below ``hold_below`` · weight, would hang from a limp leg and wander, so its servos hold
  it instead; the other legs' servos track the plan, a swinging foot lifted up to
  ``swing_height`` off the surface it slides along (``swing_offsets``).
- ``servo``: every servo tracks the planned angles, with a joint torque feedforward from a
  least-friction static force distribution of each sample (``feedforward``) and a 100 Hz
  loop that keeps feet on steep surfaces pressed ``preload`` into them (``keep_contacts``
  in ``replay_checks``).

Checks (each with its worst value and where):

- ``torso_position`` / ``torso_orientation``: the simulated torso pose against the plan at
  every sample (and at the end of the hold), within ``torso_position_tol`` (m) and
  ``torso_angle_tol`` (rad).
- ``contact_slip``: a foot that the plan keeps in contact slides at most ``slip_tol`` (m)
  over its surface since that contact began (the start, or the end of the step that
  placed it): the integral of the tangential velocity of the foot sphere's material point
  at the contact (``slip_velocity``), so a foot sphere rolling as its tibia turns does not
  count (its centre moves r · Δφ without sliding; 8 mm on flat_ground seed 1).
- ``simulation``: the replay ran to its end without diverging: the state stays finite,
  MuJoCo raised no instability warning (bad qpos / qvel / qacc, on which it resets the
  state and goes on), and the torso never moved faster than ``max_speed`` (m/s; a
  quasi-static replay moves it at ``torso_speed``, a fall from the scene's height at a few
  m/s). Worst value: the torso's highest speed; ``where`` says why (``cause``: speed, a
  MuJoCo warning or a non-finite state) and when (``stopped_at``) a diverged replay stopped.
"""

from __future__ import annotations

import mujoco
import numpy as np

from vfi_jax.sim.control import balance_torques, distribute_wrench
from vfi_jax.sim.validate import Check, holding_contacts, qpos_of, support_steps


def sample_times(plan, sim) -> np.ndarray:
    """(T,) time (s) of each plan sample in the replay, the first at 0."""
    q = np.asarray(plan.q, float)
    dth = np.abs(np.diff(q[:, 7:], axis=0)).max(axis=1) / sim.replay["joint_speed"]
    dp = np.linalg.norm(np.diff(q[:, 4:7], axis=0), axis=1) / sim.replay["torso_speed"]
    dt = np.maximum(np.maximum(dth, dp), sim.scene["timestep"])
    return np.r_[0.0, np.cumsum(dt)]


def contact_forces(points, normals, mu, com_xy, weight, cap=np.inf):
    """A static force distribution (N, 3) (N) holding ``weight`` (N) with its CoM at
    ``com_xy``, or None if there is none: the least-friction distribution of
    ``vfi_jax.sim.control.distribute_wrench``, each normal force ≤ ``cap`` · weight."""
    pts = np.asarray(points, float) - np.r_[com_xy, 0.0]
    f, _ = distribute_wrench(pts, normals, mu, np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], max_normal=cap)
    return None if f is None else weight * f


def feedforward(plan, model, sim, cap=np.inf) -> tuple[np.ndarray, int]:
    """(T, 18) joint torques (N m) that hold each planned sample statically — gravity
    minus the joint torques of the least-friction contact force distribution
    (``contact_forces``) on its holding contacts, clipped to the servo limit — and the
    number of samples with no static force distribution (gravity only there)."""
    data = mujoco.MjData(model)
    legs = plan.meta["leg_names"]
    sites = [model.site(f"foot_{leg}").id for leg in legs]
    weight = float(np.sum(model.body_mass)) * -model.opt.gravity[2]
    torso = model.body("torso").id
    qpos = qpos_of(plan.q)
    tau = np.zeros((len(qpos), model.nv - 6))
    missing = 0
    jac = np.zeros((3, model.nv))
    for i, (use, before, _) in enumerate(holding_contacts(plan)):
        data.qpos[:] = qpos[i]
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mu = [float(plan.meta["friction"][s]) for s in plan.stance_surface[before, use]]
        f = contact_forces(data.site_xpos[[sites[u] for u in use]], plan.stance_normals[before, use], mu,
                           data.subtree_com[torso][:2], weight, cap)
        t = data.qfrc_bias.copy()
        missing += f is None
        for a, u in enumerate(use if f is not None else ()):
            mujoco.mj_jacSite(model, data, jac, None, sites[u])
            t -= jac.T @ f[a]
        tau[i] = t[6:]
    lim = sim.actuator["force_limit"]
    return np.clip(tau, -lim, lim), missing


def slip_velocity(model, data, site, radius, normal) -> np.ndarray:
    """(3,) m/s: the tangential velocity of the material point of a foot sphere (centre
    at ``site``, ``radius`` m) where it touches a surface of outward unit ``normal`` —
    what slides over the surface. A sphere rolling on a still contact point has none,
    though its centre moves. Needs MuJoCo's velocities (``mj_forward`` / ``mj_step``)."""
    vel = np.zeros(6)  # [angular; linear], world frame
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
    (wx, wy, wz), (nx, ny, nz) = vel[:3], normal  # v + ω × (−r n), spelled out: np.cross is slow here
    v = vel[3:] - radius * np.array([wy * nz - wz * ny, wz * nx - wx * nz, wx * ny - wy * nx])
    return v - (v @ normal) * normal


def leg_step(model, data, site, f, move) -> np.ndarray:
    """(3,) rad: the joint change of leg ``f`` that moves its foot ``site`` by ``move`` (3,)
    m, through the leg's damped-least-squares Jacobian (stretched legs are singular).
    Needs ``data``'s kinematics for the posture."""
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, site)
    J = jac[:, 6 + 3 * f:9 + 3 * f]
    return J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), move)


def swing_offsets(plan, model, times, height) -> np.ndarray:
    """(T, 18) joint offsets (rad) that lift each swinging foot of interest ``height`` · sin(π u)
    (m) along its target surface's normal, u going 0 → 1 over the samples where it is free
    (transition and placement): the plan slides a foot along its surface within h of it
    (sometimes 1 mm into it), which a real foot does with clearance, not by dragging.
    Through each leg's damped-least-squares Jacobian at the planned posture."""
    data = mujoco.MjData(model)
    qpos = qpos_of(plan.q)
    out = np.zeros((len(qpos), model.nv - 6))
    for k, (rows, _before) in enumerate(support_steps(plan)):
        f = int(plan.foot_of_interest[k])
        free = rows[plan.stage[rows] >= 2]
        if len(free) == 0 or height <= 0:
            continue
        site = model.site(f"foot_{plan.meta['leg_names'][f]}").id
        t0 = times[free[0] - 1] if free[0] > 0 else times[free[0]]
        u = (times[free] - t0) / max(times[free[-1]] - t0, 1e-9)
        for i, ui in zip(free, u):
            data.qpos[:] = qpos[i]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            out[i, 3 * f:3 * f + 3] = leg_step(model, data, site, f, height * np.sin(np.pi * ui) * plan.stance_normals[k + 1, f])
    return out


def _angle(qa, qb):
    """Rotation angle (rad) between unit quaternions (w, x, y, z)."""
    return 2.0 * np.arccos(np.clip(abs(float(np.dot(qa, qb))), 0.0, 1.0))


def replay_checks(plan, model, scenario, sim) -> tuple[list[Check], dict]:
    """Replay ``plan`` on the scene ``model``; returns the checks and a trace dict
    (``time`` (T,), ``torso`` (T, 7) simulated [p, r], ``feet`` (T, 6, 3))."""
    rp = sim.replay
    data = mujoco.MjData(model)
    legs = plan.meta["leg_names"]
    sites = [model.site(f"foot_{leg}").id for leg in legs]
    qpos = qpos_of(plan.q)
    times = sample_times(plan, sim)
    T = len(qpos)
    dt = model.opt.timestep
    cap = float(scenario.params.support.max_normal_force)
    ctl = sim.control
    force_mode = ctl["mode"] == "force"
    tau, missing = (np.zeros((T, model.nv - 6)), 0) if force_mode else feedforward(plan, model, sim, cap)
    holding = holding_contacts(plan)
    radius = np.array([model.geom(f"{leg}_foot").size[0] for leg in legs])
    theta = qpos[:, 7:] + (swing_offsets(plan, model, times, ctl["swing_height"]) if force_mode else 0.0)
    offset = np.zeros_like(theta[0])  # the contact-keeping loop's joint offsets
    every = max(1, round(rp["keep_period"] / dt))
    data.qpos[:] = qpos[0]
    mujoco.mj_forward(model, data)

    def keep_contacts(i):
        """Press each holding foot on a steep surface (n_z ≤ ``keep_max_nz``; gravity
        loads the others) and not being lifted ``preload`` into its surface: integral
        action on its measured gap, through its leg's Jacobian."""
        use, before, moving = holding[i]
        for f in range(len(legs)):
            n = plan.stance_normals[before, f]
            if f not in use or f == moving or n[2] > rp["keep_max_nz"]:
                offset[3 * f:3 * f + 3] = 0.0
                continue
            gap = (data.site_xpos[sites[f]] - plan.stance_points[before, f]) @ n - radius[f]
            d = leg_step(model, data, sites[f], f, -rp["keep_gain"] * (gap + rp["preload"]) * n)
            offset[3 * f:3 * f + 3] = np.clip(offset[3 * f:3 * f + 3] + d, -0.1, 0.1)

    friction = np.array([[float(plan.meta["friction"][k]) if k >= 0 else 0.0 for k in row] for row in plan.stance_surface])
    period = max(1, round(ctl["period"] / dt))
    force_tau = np.zeros_like(theta[0])
    active = list(holding[0][0])  # the holding feet of the last control update
    servo_held = []  # those it gave less than ``hold_below`` · weight: servo-held, not limp
    anchor = {}  # each servo-held foot's site position when it went light (m)
    hold = np.zeros_like(theta[0])  # their servo targets (rad)
    lim = sim.actuator["force_limit"]

    def torso_target(s):
        """Planned torso position, orientation and velocity at plan time s."""
        i = min(max(int(np.searchsorted(times, s, side="right")), 1), T - 1)
        h = times[i] - times[i - 1]
        w = min(max((s - times[i - 1]) / h, 0.0), 1.0)
        r = (1 - w) * qpos[i - 1, 3:7] + w * qpos[i, 3:7] * (1 if qpos[i - 1, 3:7] @ qpos[i, 3:7] >= 0 else -1)
        return ((1 - w) * qpos[i - 1, :3] + w * qpos[i, :3], r / np.linalg.norm(r),
                (qpos[i, :3] - qpos[i - 1, :3]) / h if 0.0 < s < times[-1] else np.zeros(3))

    def feet_of(i):
        """The feet the force controller holds the robot with at sample i: the holding
        contacts, and the foot of interest while lifting and shifting keep it on its
        surface (eq. 11), to be unloaded."""
        use, before, moving = holding[i]
        if moving >= 0 and plan.stage[i] <= 1 and plan.stance_in_contact[before, moving] and moving not in use:
            return [*use, moving]
        return list(use)

    def control(i, s):
        """The force controller's update (``vfi_jax.sim.control``): joint torques for the
        feet holding at sample i."""
        _, before, moving = holding[i]
        use = feet_of(i)
        active[:] = use
        force_tau[:], _, normal = balance_torques(model, data, sites, use, torso_target(s), plan.stance_normals[before],
                                                  friction[before], ctl, cap, lim,
                                                  unload=moving if moving in use else -1)
        servo_held[:] = [f for f, n in zip(use, normal) if n < ctl["hold_below"]]
        for f in [f for f in anchor if f not in servo_held]:
            del anchor[f]
        for f in servo_held:  # servo targets that keep the foot where it was when it went light
            anchor.setdefault(f, data.site_xpos[sites[f]].copy())
            d = anchor[f] - data.site_xpos[sites[f]] - rp["preload"] * plan.stance_normals[before, f]
            hold[3 * f:3 * f + 3] = data.qpos[7 + 3 * f:10 + 3 * f] + leg_step(model, data, sites[f], f, d)

    def command(s):
        """Sample index, servo target and feedforward torque at plan time s (linear)."""
        s = min(max(s, 0.0), times[-1])
        i = min(int(np.searchsorted(times, s, side="right")), T - 1)
        if i == 0:
            return 0, theta[0], tau[0]
        w = (s - times[i - 1]) / (times[i] - times[i - 1])
        return i, (1 - w) * theta[i - 1] + w * theta[i], (1 - w) * tau[i - 1] + w * tau[i]

    unstable = [mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC]
    top_speed = [0.0, 0.0]  # the torso's highest finite speed (m/s) and when (s)
    diverged = {}  # why and when the replay stopped, if it did

    stepped = [0]  # physics steps so far: the control loops run every `period` / `every` of them

    def run_until(t_end, s_of_t):
        """Step to time t_end; False as soon as the simulation diverges."""
        while data.time < t_end - 0.5 * dt:
            n = stepped[0]
            s = s_of_t(data.time)
            i, th, tq = command(s)
            if force_mode:  # loaded holding legs torque-controlled: their servos hold where they are
                if n % period == 0 or feet_of(i) != active:  # and at once when a foot lifts or lands
                    control(i, s)
                th = th.copy()
                for f in active:  # a leg with (almost) no load would be limp: its servo holds the foot
                    th[3 * f:3 * f + 3] = hold[3 * f:3 * f + 3] if f in servo_held else data.qpos[7 + 3 * f:10 + 3 * f]
                tq = np.clip(force_tau, -lim, lim)
            elif n % every == 0:
                keep_contacts(i)
            data.ctrl[:], data.qfrc_applied[6:] = th + offset, tq
            t = data.time  # MuJoCo resets the state (time 0) on a bad qpos / qvel / qacc
            mujoco.mj_step(model, data)
            stepped[0] += 1
            track_slip(i)
            speed = float(np.linalg.norm(data.qvel[:3]))
            if np.isfinite(speed) and speed > top_speed[0]:
                top_speed[:] = speed, data.time
            bad = [mujoco.mjtWarning(w).name for w in unstable if data.warning[w].number]
            if bad:
                diverged.update(cause="warning " + ", ".join(bad), stopped_at=round(t + dt, 3))
            elif not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
                diverged.update(cause="non-finite state", stopped_at=round(t + dt, 3))
            elif speed > rp["max_speed"]:
                diverged.update(cause="speed", stopped_at=round(data.time, 3))
            if diverged:  # where in the plan: the sample being executed, its step and stage
                diverged.update(sample=i, step=int(plan.step[i]), stage=int(plan.stage[i]))
                return False
        return True

    slipped = np.zeros((len(legs), 3))  # each holding foot's slip since its contact began (m)
    slip_at = np.zeros((T, len(legs)))

    def track_slip(i):
        """Integrate each holding foot's slip velocity; a foot being moved starts afresh."""
        use, before, moving = holding[i]
        if moving >= 0:
            slipped[moving] = 0.0
        for f in use:
            if f != moving:
                slipped[f] += slip_velocity(model, data, sites[f], radius[f], plan.stance_normals[before, f]) * dt

    torso = np.full((T, 7), np.nan)
    feet = np.full((T, len(legs), 3), np.nan)
    ok = run_until(rp["settle_s"], lambda _t: 0.0)
    t0 = data.time
    for i in range(T):
        if ok:
            ok = run_until(t0 + times[i], lambda t: t - t0)
        if not ok:
            break
        torso[i] = data.qpos[:7]
        feet[i] = data.site_xpos[sites]
        slip_at[i] = np.linalg.norm(slipped, axis=1)
    held = ok and run_until(data.time + rp["hold_s"], lambda _t: times[-1])
    end_torso = data.qpos[:7].copy() if held else np.full(7, np.nan)

    checks = [Check("simulation", bool(held), top_speed[0], rp["max_speed"], "m/s",
                    {"time": round(top_speed[1], 3), **diverged,
                     "warnings": {mujoco.mjtWarning(i).name: int(w.number)
                                  for i, w in enumerate(data.warning) if w.number},
                     "samples_without_static_forces": int(missing)},
                    "the replay ran to its end without diverging (finite state, no MuJoCo "
                    "instability warning); worst: the torso's highest speed")]
    if not held:
        return checks, {"time": times, "torso": torso, "feet": feet}

    perr = np.linalg.norm(torso[:, :3] - qpos[:, :3], axis=1)
    aerr = np.array([_angle(torso[i, 3:7], qpos[i, 3:7]) for i in range(T)])
    end_p = float(np.linalg.norm(end_torso[:3] - qpos[-1, :3]))
    end_a = _angle(end_torso[3:7], qpos[-1, 3:7])
    i = int(np.argmax(perr))
    worst_p, where_p = (end_p, {"after_hold": True}) if end_p > perr[i] else (float(perr[i]), {"sample": i, "step": int(plan.step[i])})
    i = int(np.argmax(aerr))
    worst_a, where_a = (end_a, {"after_hold": True}) if end_a > aerr[i] else (float(aerr[i]), {"sample": i, "step": int(plan.step[i])})
    checks.append(Check("torso_position", worst_p <= rp["torso_position_tol"], worst_p, rp["torso_position_tol"], "m",
                        where_p, "simulated torso position to the plan's"))
    checks.append(Check("torso_orientation", worst_a <= rp["torso_angle_tol"], worst_a, rp["torso_angle_tol"], "rad",
                        where_a, "simulated torso orientation to the plan's"))

    # slip: how far each contact's material point slid since the contact began (rolling excluded)
    worst, where = 0.0, {}
    for i, (use, _before, moving) in enumerate(holding):
        for f in use:
            if f != moving and slip_at[i, f] > worst:
                worst, where = float(slip_at[i, f]), {"sample": i, "step": int(plan.step[i]), "foot": legs[f]}
    checks.append(Check("contact_slip", worst <= rp["slip_tol"], worst, rp["slip_tol"], "m", where,
                        "how far a planned contact slid over its surface since its contact began"))
    return checks, {"time": times, "torso": torso, "feet": feet}
