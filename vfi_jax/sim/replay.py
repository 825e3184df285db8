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

Two controllers (``control.mode``; docs/validation.md measures both), the objects of
``vfi_jax.sim.control``: ``force`` (default), the balance controller — the holding legs
torque-controlled so that the contact forces return the torso to the plan — and
``servo``, every servo tracking the planned angles with a static torque feedforward and
a loop that keeps feet on steep surfaces pressed into them.

The parts: ``Reference``, what the plan fixes beforehand (sample times, interpolated
servo targets, feedforward torques, the torso's planned pose; pure); ``Replay``, the run
(its mutable part: MuJoCo's state, the step count, the slip integrals, the torso's top
speed and why the run stopped, besides the controller's own); ``Trace``, what a run
records; and the checks, pure functions of the trace.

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

from dataclasses import dataclass

import mujoco
import numpy as np

from vfi_jax.sim.control import foot_sites, make_controller
from vfi_jax.sim.validate import Check, by_step, holding_contacts, qpos_of

UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)


def sample_times(plan, sim) -> np.ndarray:
    """(T,) time (s) of each plan sample in the replay, the first at 0."""
    q = np.asarray(plan.q, float)
    dth = np.abs(np.diff(q[:, 7:], axis=0)).max(axis=1) / sim.replay["joint_speed"]
    dp = np.linalg.norm(np.diff(q[:, 4:7], axis=0), axis=1) / sim.replay["torso_speed"]
    dt = np.maximum(np.maximum(dth, dp), sim.scene["timestep"])
    return np.r_[0.0, np.cumsum(dt)]


def slip_velocity(model, data, site, radius, normal) -> np.ndarray:
    """(3,) m/s: the tangential velocity of the material point of a foot sphere (centre
    at ``site``, ``radius`` m) where it touches a surface of outward unit ``normal`` (3,) —
    what slides over the surface. A sphere rolling on a still contact point has none,
    though its centre moves. Needs MuJoCo's velocities (``mj_forward`` / ``mj_step``)."""
    vel = np.zeros(6)  # [angular; linear], world frame
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
    (wx, wy, wz), (nx, ny, nz) = vel[:3], normal  # v + ω × (−r n), spelled out: np.cross is slow here
    v = vel[3:] - radius * np.array([wy * nz - wz * ny, wz * nx - wx * nz, wx * ny - wy * nx])
    return v - (v @ normal) * normal


@dataclass(frozen=True, eq=False)
class Reference:
    """The plan as the replay executes it: ``times`` (T,) s (``sample_times``), ``qpos``
    (T, 25) MuJoCo's [p, r, θ] of each sample, ``theta`` (T, 18) rad the servo targets (the
    planned angles plus the controller's offsets), ``tau`` (T, 18) N m the controller's
    feedforward torques."""

    times: np.ndarray
    qpos: np.ndarray
    theta: np.ndarray
    tau: np.ndarray

    def command(self, s) -> tuple[int, np.ndarray, np.ndarray]:
        """Sample index, servo target (18,) and feedforward torque (18,) at plan time s
        (linear in time; s clamped to the plan)."""
        times, theta, tau = self.times, self.theta, self.tau
        s = min(max(s, 0.0), times[-1])
        i = min(int(np.searchsorted(times, s, side="right")), len(times) - 1)
        if i == 0:
            return 0, theta[0], tau[0]
        w = (s - times[i - 1]) / (times[i] - times[i - 1])
        return i, (1 - w) * theta[i - 1] + w * theta[i], (1 - w) * tau[i - 1] + w * tau[i]

    def torso_target(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Planned torso position (3,), orientation (4,) (unit quaternion, linear then
        renormalised) and velocity (3,) (zero before and after the plan) at plan time s."""
        times, qpos = self.times, self.qpos
        i = min(max(int(np.searchsorted(times, s, side="right")), 1), len(times) - 1)
        h = times[i] - times[i - 1]
        w = min(max((s - times[i - 1]) / h, 0.0), 1.0)
        r = (1 - w) * qpos[i - 1, 3:7] + w * qpos[i, 3:7] * (1 if qpos[i - 1, 3:7] @ qpos[i, 3:7] >= 0 else -1)
        return ((1 - w) * qpos[i - 1, :3] + w * qpos[i, :3], r / np.linalg.norm(r),
                (qpos[i, :3] - qpos[i - 1, :3]) / h if 0.0 < s < times[-1] else np.zeros(3))


@dataclass(frozen=True, eq=False)
class Trace:
    """What a replay recorded: at each sample's time (NaN from where a diverged run
    stopped) the torso ``torso`` (T, 7) [p, r], the feet ``feet`` (T, 6, 3) m and each
    foot's slip since its contact began ``slip`` (T, 6) m; ``completed``, whether it ran
    through the final hold, and the torso there ``end_torso`` (7,) (NaN if not);
    ``top_speed`` (m/s) the torso's highest finite speed and ``top_speed_time`` (s) when;
    ``stopped`` why and when a diverged run stopped (empty if it did not); ``warnings``
    MuJoCo's warning counts at the end (name → count, the non-zero ones)."""

    time: np.ndarray
    torso: np.ndarray
    feet: np.ndarray
    slip: np.ndarray
    completed: bool
    end_torso: np.ndarray
    top_speed: float
    top_speed_time: float
    stopped: dict
    warnings: dict


class Replay:
    """One physics replay of ``plan`` on the scene ``model`` with the controller
    ``sim.control["mode"]`` names (``vfi_jax.sim.control``); ``run`` executes it once.

    Mutable: ``data`` (MuJoCo's state), ``steps`` (physics steps so far: the controllers'
    loops run every so many of them), ``slipped`` (6, 3) m each holding foot's slip since
    its contact began, ``top_speed`` (the torso's highest finite speed m/s, when s),
    ``stopped`` (why and when the run diverged; empty while it has not), and the
    controller's own state."""

    top_speed: tuple[float, float]

    def __init__(self, plan, model, scenario, sim):
        self.plan, self.model, self.settings = plan, model, sim.replay
        self.sites = foot_sites(model, plan)
        self.radius = np.array([model.geom(f"{leg}_foot").size[0] for leg in plan.meta["leg_names"]])
        self.holding = holding_contacts(plan)
        qpos, times = qpos_of(plan.q), sample_times(plan, sim)
        self.controller = make_controller(plan, model, scenario, sim, times)
        self.reference = Reference(times, qpos, qpos[:, 7:] + self.controller.offsets, self.controller.feedforward)
        self.data = mujoco.MjData(model)
        self.data.qpos[:] = qpos[0]
        mujoco.mj_forward(model, self.data)
        self.steps = 0
        self.slipped = np.zeros((len(self.sites), 3))
        self.top_speed = (0.0, 0.0)
        self.stopped = {}

    def run(self) -> Trace:
        """Settle on the start posture, track the plan, hold the final posture; stops
        where the simulation diverges."""
        rp, data, times = self.settings, self.data, self.reference.times
        T = len(times)
        torso = np.full((T, 7), np.nan)
        feet = np.full((T, len(self.sites), 3), np.nan)
        slip = np.zeros((T, len(self.sites)))
        ok = self.run_until(rp["settle_s"], lambda _t: 0.0)
        t0 = data.time
        for i in range(T):
            if ok:
                ok = self.run_until(t0 + times[i], lambda t: t - t0)
            if not ok:
                break
            torso[i] = data.qpos[:7]
            feet[i] = data.site_xpos[self.sites]
            slip[i] = np.linalg.norm(self.slipped, axis=1)
        held = ok and self.run_until(data.time + rp["hold_s"], lambda _t: times[-1])
        end_torso = data.qpos[:7].copy() if held else np.full(7, np.nan)
        warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}
        return Trace(times, torso, feet, slip, bool(held), end_torso, *self.top_speed, dict(self.stopped), warnings)

    def run_until(self, t_end, plan_time) -> bool:
        """Step to simulation time ``t_end`` (s), the plan time of each step
        ``plan_time(t)``; False as soon as the simulation diverges."""
        dt = self.model.opt.timestep
        while self.data.time < t_end - 0.5 * dt:
            if not self.step(plan_time(self.data.time)):
                return False
        return True

    def step(self, s) -> bool:
        """One physics step at plan time s: the controller's servo targets and torques,
        ``mj_step``, the slip integrals; False if the simulation diverged."""
        data, ref = self.data, self.reference
        i, theta, tau = ref.command(s)
        data.ctrl[:], data.qfrc_applied[6:] = self.controller.act(data, self.steps, i, s, theta, tau, ref.torso_target)
        t = data.time  # MuJoCo resets the state (time 0) on a bad qpos / qvel / qacc
        mujoco.mj_step(self.model, data)
        self.steps += 1
        self.track_slip(i)
        return self.watch(i, t)

    def track_slip(self, i):
        """Integrate each holding foot's slip velocity over the step just taken (sample i);
        a foot being moved starts afresh."""
        plan, dt = self.plan, self.model.opt.timestep
        use, before, moving = self.holding[i]
        if moving >= 0:
            self.slipped[moving] = 0.0
        for f in use:
            if f != moving:
                v = slip_velocity(self.model, self.data, self.sites[f], self.radius[f], plan.stance_normals[before, f])
                self.slipped[f] += v * dt

    def watch(self, i, t) -> bool:
        """After the step begun at time t (s) executing sample i: note the torso's top
        speed; False, with ``stopped`` saying why, where and when, if the simulation
        diverged (a MuJoCo instability warning, a non-finite state, a torso faster than
        ``max_speed``)."""
        data, dt = self.data, self.model.opt.timestep
        speed = float(np.linalg.norm(data.qvel[:3]))
        if np.isfinite(speed) and speed > self.top_speed[0]:
            self.top_speed = (speed, data.time)
        bad = [mujoco.mjtWarning(w).name for w in UNSTABLE if data.warning[w].number]
        if bad:
            stopped = {"cause": "warning " + ", ".join(bad), "stopped_at": round(t + dt, 3)}
        elif not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            stopped = {"cause": "non-finite state", "stopped_at": round(t + dt, 3)}
        elif speed > self.settings["max_speed"]:
            stopped = {"cause": "speed", "stopped_at": round(data.time, 3)}
        else:
            return True
        # where in the plan: the sample being executed, its step and stage
        self.stopped = {**stopped, "sample": i, "step": int(self.plan.step[i]), "stage": int(self.plan.stage[i])}
        return False


# ---------------------------------------------------------------------------------
# The checks: pure functions of a trace
# ---------------------------------------------------------------------------------


def _angle(qa, qb):
    """Rotation angle (rad) between unit quaternions (w, x, y, z)."""
    return 2.0 * np.arccos(np.clip(abs(float(np.dot(qa, qb))), 0.0, 1.0))


def simulation_check(trace: Trace, settings, missing) -> Check:
    """The ``simulation`` check of a run (``settings``: the ``replay`` section; ``missing``
    the samples the controller found no static force distribution for)."""
    return Check("simulation", trace.completed, trace.top_speed, settings["max_speed"], "m/s",
                 {"time": round(trace.top_speed_time, 3), **trace.stopped, "warnings": trace.warnings,
                  "samples_without_static_forces": int(missing)},
                 "the replay ran to its end without diverging (finite state, no MuJoCo "
                 "instability warning); worst: the torso's highest speed")


def _worst(err, end, plan):
    """(worst value, where) of per-sample errors ``err`` (T,) and the error after the hold."""
    i = int(np.argmax(err))
    return (end, {"after_hold": True}) if end > err[i] else (float(err[i]), {"sample": i, "step": int(plan.step[i])})


def tracking_checks(plan, trace: Trace, qpos, settings) -> list[Check]:
    """``torso_position`` and ``torso_orientation`` of a completed run: the simulated torso
    against the planned ``qpos`` (T, 25) at every sample and after the hold."""
    torso, end = trace.torso, trace.end_torso
    perr = np.linalg.norm(torso[:, :3] - qpos[:, :3], axis=1)
    aerr = np.array([_angle(torso[i, 3:7], qpos[i, 3:7]) for i in range(len(qpos))])
    worst_p, where_p = _worst(perr, float(np.linalg.norm(end[:3] - qpos[-1, :3])), plan)
    worst_a, where_a = _worst(aerr, _angle(end[3:7], qpos[-1, 3:7]), plan)
    return [Check("torso_position", worst_p <= settings["torso_position_tol"], worst_p,
                  settings["torso_position_tol"], "m", where_p, "simulated torso position to the plan's",
                  by_step(plan, perr)),
            Check("torso_orientation", worst_a <= settings["torso_angle_tol"], worst_a, settings["torso_angle_tol"],
                  "rad", where_a, "simulated torso orientation to the plan's", by_step(plan, aerr))]


def slip_check(plan, trace: Trace, settings) -> Check:
    """``contact_slip`` of a completed run: how far each contact's material point slid
    since the contact began (rolling excluded), at every sample it holds."""
    worst, where = 0.0, {}
    slid = np.zeros(len(plan.q))
    for i, (use, _before, moving) in enumerate(holding_contacts(plan)):
        for f in use:
            if f == moving:
                continue
            slid[i] = max(slid[i], float(trace.slip[i, f]))
            if slid[i] > worst:
                worst = float(slid[i])
                where = {"sample": i, "step": int(plan.step[i]), "foot": plan.meta["leg_names"][f]}
    return Check("contact_slip", worst <= settings["slip_tol"], worst, settings["slip_tol"], "m", where,
                 "how far a planned contact slid over its surface since its contact began", by_step(plan, slid))


def replay_checks(plan, model, scenario, sim) -> tuple[list[Check], dict]:
    """Replay ``plan`` on the scene ``model``; returns the checks and a trace dict
    (``time`` (T,), ``torso`` (T, 7) simulated [p, r], ``feet`` (T, 6, 3))."""
    replay = Replay(plan, model, scenario, sim)
    trace = replay.run()
    checks = [simulation_check(trace, sim.replay, replay.controller.missing)]
    if trace.completed:
        checks += tracking_checks(plan, trace, replay.reference.qpos, sim.replay)
        checks.append(slip_check(plan, trace, sim.replay))
    return checks, {"time": trace.time, "torso": trace.torso, "feet": trace.feet}
