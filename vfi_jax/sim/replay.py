"""Physics replay of a saved plan in MuJoCo (part of ``vfi-jax validate``; docs/validation.md).

The torso is free under gravity; the 18 position servos of the scene
(``vfi_jax.sim.scene``: MX-64-like gain and torque limit) track the planned joint angles;
friction is the scenario's. Nothing else holds the robot up, so the replay passes only if
the planned stances really carry it.

Timing: the plan is a path, not a trajectory, so the replay gives sample i a duration
max(max_j |Δθ_j| / ``joint_speed``, ‖Δp_torso‖ / ``torso_speed``, one timestep) — a slow,
quasi-static execution, which is what the planner's static balance assumes. The servo
targets are the planned angles interpolated linearly in time. The robot first holds the
start posture for ``settle_s`` and at the end the final one for ``hold_s``.

Two additions make it a test of the plan rather than of a naive controller (each measured,
docs/validation.md): joint torque feedforward from a least-friction static force
distribution of each sample (``feedforward``), and a 100 Hz loop that keeps feet on steep
surfaces pressed ``preload`` into them (``keep_contacts`` in ``replay_checks``).

Checks (each with its worst value and where):

- ``torso_position`` / ``torso_orientation``: the simulated torso pose against the plan at
  every sample (and at the end of the hold), within ``torso_position_tol`` (m) and
  ``torso_angle_tol`` (rad).
- ``contact_slip``: a foot that the plan keeps in contact moves at most ``slip_tol`` (m)
  more than the plan moves it (the plan lets it roll within R_sphere), measured from
  when that contact began (the start, or the end of the step that placed it).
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
from scipy.optimize import linprog

from vfi_jax.sim.validate import PYRAMID_EDGES, Check, holding_contacts, pyramid_wrenches, qpos_of, support_steps


def sample_times(plan, sim) -> np.ndarray:
    """(T,) time (s) of each plan sample in the replay, the first at 0."""
    q = np.asarray(plan.q, float)
    dth = np.abs(np.diff(q[:, 7:], axis=0)).max(axis=1) / sim.replay["joint_speed"]
    dp = np.linalg.norm(np.diff(q[:, 4:7], axis=0), axis=1) / sim.replay["torso_speed"]
    dt = np.maximum(np.maximum(dth, dp), sim.scene["timestep"])
    return np.r_[0.0, np.cumsum(dt)]


def contact_forces(points, normals, mu, com_xy, weight, cap=np.inf):
    """A static force distribution (N, 3) (N) holding ``weight`` (N) with its CoM at
    ``com_xy``, or None if there is none: each force a non-negative combination of its
    contact normal and the 16 edges of its inscribed friction pyramid (the validator's
    cone), each normal force ≤ ``cap`` · weight, the edge weights (the friction used)
    as small as possible in sum. An LP (SciPy HiGHS)."""
    W = pyramid_wrenches(points, normals, mu)  # (6, N·E) edges
    E = PYRAMID_EDGES
    N = len(points)
    normal_cols = np.array([np.r_[n, np.cross(p, n)] for p, n in zip(points, normals)]).T
    A_eq = np.c_[normal_cols, W]
    b_eq = weight * np.array([0.0, 0.0, 1.0, com_xy[1], -com_xy[0], 0.0])
    A_ub = b_ub = None
    if np.isfinite(cap):  # the normal force of contact i: its normal weight + its edge weights
        A_ub = np.c_[np.eye(N), np.kron(np.eye(N), np.ones(E))]
        b_ub = np.full(N, cap * weight)
    r = linprog(np.r_[np.zeros(N), np.ones(N * E)], A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                bounds=(0, None), method="highs")
    if r.status != 0:
        return None
    lam = r.x[N:].reshape(N, E)
    g = A_eq[:3, N:].T.reshape(N, E, 3)
    return r.x[:N, None] * np.asarray(normals) + np.einsum("ie,iej->ij", lam, g)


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
    tau, missing = feedforward(plan, model, sim, float(scenario.params.support.max_normal_force))
    holding = holding_contacts(plan)
    radius = np.array([model.geom(f"{leg}_foot").size[0] for leg in legs])
    theta = qpos[:, 7:]
    offset = np.zeros_like(theta[0])  # the contact-keeping loop's joint offsets
    jac = np.zeros((3, model.nv))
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
            mujoco.mj_jacSite(model, data, jac, None, sites[f])
            J = jac[:, 6 + 3 * f:9 + 3 * f]  # damped least squares: stretched legs are singular
            d = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), -rp["keep_gain"] * (gap + rp["preload"]) * n)
            offset[3 * f:3 * f + 3] = np.clip(offset[3 * f:3 * f + 3] + d, -0.1, 0.1)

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

    def run_until(t_end, s_of_t):
        """Step to time t_end; False as soon as the simulation diverges."""
        n = 0
        while data.time < t_end - 0.5 * dt:
            i, th, tq = command(s_of_t(data.time))
            if n % every == 0:
                keep_contacts(i)
            data.ctrl[:], data.qfrc_applied[6:] = th + offset, tq
            t = data.time  # MuJoCo resets the state (time 0) on a bad qpos / qvel / qacc
            mujoco.mj_step(model, data)
            n += 1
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
            if diverged:
                return False
        return True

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

    # slip: each contact's simulated displacement since its contact began, less the
    # displacement the plan itself gives it (within R_sphere) over the same interval
    anchor_sim, anchor_plan = feet[0].copy(), plan.foot_positions[0].copy()
    worst, where = 0.0, {}
    for k, (rows, before) in enumerate(support_steps(plan)):
        moving = plan.foot_of_interest[k]
        for f in range(len(legs)):
            if f == moving or not plan.stance_in_contact[before, f] or len(rows) == 0:
                continue
            d = np.linalg.norm((feet[rows, f] - anchor_sim[f]) - (plan.foot_positions[rows, f] - anchor_plan[f]), axis=1)
            j = int(np.argmax(d))
            if d[j] > worst:
                worst, where = float(d[j]), {"sample": int(rows[j]), "step": k, "foot": legs[f]}
        if len(rows):
            anchor_sim[moving], anchor_plan[moving] = feet[rows[-1], moving], plan.foot_positions[rows[-1], moving]
    checks.append(Check("contact_slip", worst <= rp["slip_tol"], worst, rp["slip_tol"], "m", where,
                        "a planned contact's simulated motion since its contact began, beyond the plan's"))
    return checks, {"time": times, "torso": torso, "feet": feet}
