"""The edge of the library: what ``vfi_jax.plan`` and ``vfi_jax.plan_many`` are. Names and
paths become a loaded :class:`~vfi_jax.scenario.Scenario` here, so the planner and the pool
(the planner's :func:`~vfi_jax.planner.plan`, :mod:`vfi_jax.pool`) work on loaded scenarios only."""

from __future__ import annotations

from vfi_jax import planner as rhcp
from vfi_jax import pool
from vfi_jax.config.scenario import DEFAULT_SCENARIO, load_scenario
from vfi_jax.plan import Plan
from vfi_jax.pool import Job, PlanError
from vfi_jax.scenario import Scenario, pad_to_common


def plan(scenario=DEFAULT_SCENARIO, seed: int = 0, horizon: int | None = None, progress=None,
         planner: str | None = None, **overrides) -> Plan:
    """Plan a scenario — a loaded :class:`Scenario`, a built-in name (``vfi_jax.builtin_scenarios()``)
    or a YAML path — from the start drawn with ``seed``. ``horizon`` and other
    ``SearchSettings`` fields given as keywords override the scenario's; ``progress(info:
    dict)`` is called after every executed step (:func:`vfi_jax.planner.plan`). Returns a
    :class:`~vfi_jax.plan.Plan` (its ``status`` says how it ended; planning never raises on
    failure to plan). ``planner``: a planner file (``"paper"``, ``"default"`` or a path) in
    place of the scenario's own (:func:`vfi_jax.load_scenario`; a name or path only). A name
    or path that does not load raises ``ConfigError`` or ``OSError``."""
    sc = _load(scenario, planner)
    return rhcp.plan(sc, seed=seed, horizon=horizon, progress=progress, **overrides)


def _load(scenario, planner: str | None) -> Scenario:
    if isinstance(scenario, Scenario):
        if planner is not None:
            raise TypeError(f"planner={planner!r} applies to a scenario name or path, not a loaded Scenario "
                            "(load it with vfi_jax.load_scenario(name, planner=...))")
        return scenario
    return load_scenario(scenario, planner=planner)


def jobs(scenarios=DEFAULT_SCENARIO, seeds=(0,), horizons=None, pad: bool = False, planner: str | None = None,
         **overrides) -> list[Job]:
    """The :class:`~vfi_jax.pool.Job` s of an experiment: every scenario (a loaded
    :class:`Scenario`, a built-in name or a YAML path, or a list of them) × every horizon
    (an int, a list, or None for each scenario's own) × every seed, in that order, with the
    ``SearchSettings`` ``overrides``; with ``pad``, the scenarios padded to common shapes
    (:func:`vfi_jax.scenario.pad_to_common`: fewer compiles, larger QPs); ``planner`` as
    :func:`plan`'s. Raises as :func:`plan` does on a bad scenario, horizon or setting."""
    if isinstance(scenarios, (str, Scenario)) or hasattr(scenarios, "__fspath__"):
        scenarios = [scenarios]
    horizons = [horizons] if horizons is None or isinstance(horizons, int) else list(horizons)
    seeds = list(seeds)
    loaded = [_load(s, planner) for s in scenarios]
    out = []
    for sc in pad_to_common(loaded) if pad else loaded:
        for k in horizons:
            settled = rhcp.settle(sc, k, overrides)
            out += [Job(settled, int(seed)) for seed in seeds]
    return out


def plan_many(scenarios=DEFAULT_SCENARIO, seeds=(0,), horizons=None, progress=None, slots: int = pool.SLOTS,
              sizes: pool.Buckets | None = None, pad: bool = False, planner: str | None = None,
              **overrides) -> list[Plan | PlanError]:
    """Plan every scenario × horizon × seed of :func:`jobs`, all searches together in one
    pool (:mod:`vfi_jax.pool`: at most ``slots`` at once, posture calls in batches of
    ``sizes``). Returns the plans in the order of :func:`jobs`: each a
    :class:`~vfi_jax.plan.Plan`, the plan :func:`plan` makes alone, or a
    :class:`~vfi_jax.pool.PlanError` where planning raised (the others go on).
    ``progress(info)`` is called after every executed step of any plan (``info["seed"]``
    and ``info["scenario"]`` name it). With ``pad``, the scenarios are padded alike and share
    batches (:func:`vfi_jax.scenario.pad_to_common`; such plans equal the padded scenarios'
    plans made alone to round-off). To write each plan as it ends, drive
    :func:`vfi_jax.pool.pooled` with a :class:`vfi_jax.runs.RunWriter` (as ``vfi-jax plan
    --seeds`` does). ``planner`` as :func:`plan`'s."""
    return pool.plan_many(jobs(scenarios, seeds, horizons, pad=pad, planner=planner, **overrides), progress=progress,
                          slots=slots, sizes=sizes, mix=pad)
