"""The public API of ``vfi_jax`` (``__all__``, lazy): every name resolves to its module's
object, ``dir`` lists them, ``import vfi_jax`` stays light, and the function
``vfi_jax.plan`` is not hidden by the module ``vfi_jax/plan.py``. Planning through the
API is tested in test_planner.py."""

from __future__ import annotations

import importlib
import subprocess
import sys

import vfi_jax

API = ["plan", "plan_many", "Plan", "PlanError", "PlanStatus",
       "save_plan", "load_plan", "Scenario", "load_scenario", "builtin_scenarios",
       "Robot", "load_robot", "load_posture_params", "forward_kinematics", "home_configuration",
       "generate_posture", "expand", "solve_qp", "solve_posture_qp", "ConfigError"]


def _python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout


def test_all_is_the_public_api_and_each_name_is_its_modules_object():
    assert sorted(vfi_jax.__all__) == sorted(API)
    assert set(vfi_jax._LAZY) == set(API)
    for name in API:
        assert getattr(vfi_jax, name) is getattr(importlib.import_module(vfi_jax._LAZY[name]), name), name
    assert set(API) <= set(dir(vfi_jax))
    assert callable(vfi_jax.plan) and vfi_jax.plan.__module__ == "vfi_jax.api"
    assert vfi_jax.ConfigError.__name__ == "ConfigError" and issubclass(vfi_jax.ConfigError, ValueError)


def test_import_is_light_and_turns_on_float64():
    """`import vfi_jax` imports none of the planner, posture generator or QP solver."""
    out = _python("import sys, jax, vfi_jax; "
                  "print(jax.config.jax_enable_x64, sorted(m for m in sys.modules if m.startswith('vfi_jax')))")
    x64, mods = out.split(" ", 1)
    assert x64 == "True"
    heavy = {"vfi_jax.api", "vfi_jax.planner", "vfi_jax.scenario", "vfi_jax.posture", "vfi_jax.qp", "vfi_jax.robot"}
    assert not heavy & set(eval(mods)), mods


def test_the_plan_module_does_not_hide_the_plan_function():
    """Importing the module vfi_jax.plan (first thing, or after the function was used)
    leaves ``vfi_jax.plan`` the planning function; its names import from the module."""
    out = _python("import vfi_jax.plan\nfrom vfi_jax.plan import Plan, SCHEMA_VERSION, load_plan, save_plan\n"
                  "import vfi_jax\nfrom vfi_jax import plan\n"
                  "print(vfi_jax.plan.__module__, plan.__module__, Plan.__module__, SCHEMA_VERSION)")
    assert out.split() == ["vfi_jax.api", "vfi_jax.api", "vfi_jax.plan", "1"]
    from vfi_jax.plan import Plan

    assert vfi_jax.Plan is Plan and vfi_jax.plan.__module__ == "vfi_jax.api"
