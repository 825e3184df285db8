"""The edge of the library: what ``vfi_jax.plan`` is. Names and paths become a loaded
:class:`~vfi_jax.scenario.Scenario` here, so the planner itself (:func:`vfi_jax.planner.plan`)
works on loaded scenarios only."""

from __future__ import annotations

from vfi_jax import planner
from vfi_jax.config.scenario import DEFAULT_SCENARIO, load_scenario
from vfi_jax.plan import Plan
from vfi_jax.scenario import Scenario


def plan(scenario=DEFAULT_SCENARIO, seed: int = 0, horizon: int | None = None, progress=None, **overrides) -> Plan:
    """Plan a scenario — a loaded :class:`Scenario`, a built-in name (``vfi_jax.builtin_scenarios()``)
    or a YAML path — from the start drawn with ``seed``. ``horizon`` and other
    ``SearchSettings`` fields given as keywords override the scenario's; ``progress(info:
    dict)`` is called after every executed step (:func:`vfi_jax.planner.plan`). Returns a
    :class:`~vfi_jax.plan.Plan` (its ``status`` says how it ended; planning never raises on
    failure to plan). A name or path that does not load raises ``ConfigError`` or ``OSError``."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return planner.plan(sc, seed=seed, horizon=horizon, progress=progress, **overrides)
