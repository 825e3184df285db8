"""Helpers shared by the tests of ``vfi_jax.sim`` (tests/test_sim_*.py); their fixtures
``sim`` and ``short`` are in conftest.py."""

from __future__ import annotations

import mujoco

from vfi_jax.sim.scene import scene_to_mjcf
from vfi_jax.sim.validate import qpos_of

KINEMATIC_CHECKS = ["contact_drift", "contact_on_surface", "penetration", "self_collision", "joint_limits",
                    "unit_quaternion", "balance", "torques"]
# What today's plans fail: nothing, since the exact collision models are the default (issue 37).
# With the feet-only (9) of the `paper` preset, neighbouring femurs overlapped by up to ~33 mm on flat ground.
KNOWN_FAILURES: set[str] = set()


def failed(report):
    """The names of a validation report's failed checks."""
    return {c["name"] for c in report["checks"] if not c["passed"]}


def check(report, name):
    """A validation report's check ``name`` (its dict)."""
    return next(c for c in report["checks"] if c["name"] == name)


def start_posture(short, sim):
    """(scenario, plan, MuJoCo model, data after ``mj_forward`` at the plan's first sample,
    the six foot site ids) for the short plan."""
    sc, p = short
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(p.q[0])
    mujoco.mj_forward(model, data)
    return sc, p, model, data, [model.site(f"foot_{leg}").id for leg in sc.robot.leg_names]
