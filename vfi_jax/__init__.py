"""vfi_jax — multi-contact posture generation with vector-field inequalities, in JAX.

Importing the package turns on JAX's float64 support (``jax_enable_x64``): the tight
no-sliding constraint and the τ back-off loop need double precision, and users should
not have to remember a flag. float32 stays available by passing float32 arrays.

It also gives JAX's CPU one device per usable core (``vfi_jax.devices.configure``; the
environment variable ``VFI_JAX_CPU_DEVICES`` sets the count, 1 turns it off), so batched
QP solves and posture calls are split over the cores (docs/qp.md, "Devices").
"""

import jax

from vfi_jax import devices as _devices

jax.config.update("jax_enable_x64", True)
_devices.configure()

__version__ = "0.1.0"

_LAZY = {"plan": ("vfi_jax.planner", "plan"), "Plan": ("vfi_jax.planner", "Plan"),
         "load_plan": ("vfi_jax.io", "load_plan"), "save_plan": ("vfi_jax.io", "save_plan"),
         "load_scenario": ("vfi_jax.config.scenario", "load_scenario")}


def __getattr__(name):  # the library API, imported on first use (keeps `import vfi_jax` light)
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'vfi_jax' has no attribute {name!r}")
