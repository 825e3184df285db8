"""vfi_jax — multi-contact posture generation with vector-field inequalities, in JAX.

The public API is ``__all__``: planning (``plan``, ``plan_many``, ``PlanError``, ``Plan``,
``PlanStatus``, ``save_plan``, ``load_plan``), scenarios (``Scenario``, ``load_scenario``,
``builtin_scenarios``), the robot (``Robot``, ``load_robot``, ``forward_kinematics``,
``home_configuration``), the posture generator (``load_posture_params``,
``generate_posture``, ``expand``), the QP solver (``solve_qp``, ``solve_posture_qp``) and
``ConfigError``. Each name is imported from its module on first use (``_LAZY``), so ``import
vfi_jax`` stays light; every module stays importable by its own path (``from
vfi_jax.config.robot import load_robot``).

``vfi_jax.plan`` is the planning function (``vfi_jax/api.py``); the module of the Plan schema,
``vfi_jax/plan.py``, is reached with ``from vfi_jax.plan import Plan, save_plan, load_plan``.

Importing the package turns on JAX's float64 support (``jax_enable_x64``): the tight
no-sliding constraint and the τ back-off loop need double precision, and users should
not have to remember a flag. float32 stays available by passing float32 arrays.

It also gives JAX's CPU one device per usable core (``vfi_jax.devices.configure``; the
environment variable ``VFI_JAX_CPU_DEVICES`` sets the count, 1 turns it off), so batched
QP solves and posture calls are split over the cores (docs/qp.md, "Devices").
"""

import importlib
from typing import TYPE_CHECKING

import jax

from vfi_jax import devices as _devices

jax.config.update("jax_enable_x64", True)
_devices.configure()

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "Plan",
    "PlanError",
    "PlanStatus",
    "Robot",
    "Scenario",
    "builtin_scenarios",
    "expand",
    "forward_kinematics",
    "generate_posture",
    "home_configuration",
    "load_plan",
    "load_posture_params",
    "load_robot",
    "load_scenario",
    "plan",
    "plan_many",
    "save_plan",
    "solve_posture_qp",
    "solve_qp",
]

_LAZY = {  # public name → the module that defines it
    "plan": "vfi_jax.api", "plan_many": "vfi_jax.api", "PlanError": "vfi_jax.pool",
    "Plan": "vfi_jax.plan", "save_plan": "vfi_jax.plan", "load_plan": "vfi_jax.plan",
    "PlanStatus": "vfi_jax.search",
    "Scenario": "vfi_jax.scenario",
    "load_scenario": "vfi_jax.config.scenario", "builtin_scenarios": "vfi_jax.config.scenario",
    "Robot": "vfi_jax.robot", "load_robot": "vfi_jax.config.robot", "load_posture_params": "vfi_jax.config.planner",
    "forward_kinematics": "vfi_jax.robot", "home_configuration": "vfi_jax.robot",
    "generate_posture": "vfi_jax.posture", "expand": "vfi_jax.posture",
    "solve_qp": "vfi_jax.qp", "solve_posture_qp": "vfi_jax.qp",
    "ConfigError": "vfi_jax.config",
}

# Importing a submodule sets it as an attribute of its package, so a first `import
# vfi_jax.plan` anywhere would hide the function `vfi_jax.plan` behind the module of the same
# name. The module (NumPy only) is therefore imported here, once, and its attribute dropped:
# `vfi_jax.plan` then resolves through __getattr__ to the function, while `from vfi_jax.plan
# import Plan` finds the module in sys.modules.
importlib.import_module("vfi_jax.plan")
del globals()["plan"]


def __getattr__(name):  # the public API, imported on first use (keeps `import vfi_jax` light)
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vfi_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # the names for static analysis; at run time they come from __getattr__
    from vfi_jax.api import plan, plan_many
    from vfi_jax.config import ConfigError
    from vfi_jax.config.planner import load_posture_params
    from vfi_jax.config.robot import load_robot
    from vfi_jax.config.scenario import builtin_scenarios, load_scenario
    from vfi_jax.plan import Plan, load_plan, save_plan
    from vfi_jax.pool import PlanError
    from vfi_jax.posture import expand, generate_posture
    from vfi_jax.qp import solve_posture_qp, solve_qp
    from vfi_jax.robot import Robot, forward_kinematics, home_configuration
    from vfi_jax.scenario import Scenario
    from vfi_jax.search import PlanStatus
