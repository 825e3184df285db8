"""The paper's experiment (§6): scenarios × planners × horizons × N start draws, one JSON line
per plan, resumable (``vfi-jax experiment``; docs/experiment.md).

Planners (:data:`PLANNERS`): ``rhcp-paper`` (RHCP with the ``paper`` preset: the paper's
method), ``rhcp`` (RHCP as each scenario configures it: ours) and ``cvbfp`` (the baseline,
:mod:`vfi_jax.baselines.cvbfp`; it has no horizon). Every planner plans the same start
draws: draw d of an experiment with seed S starts from the pose drawn with
:func:`draw_seeds` (S)[d], numbers of at least ``SEED_FLOOR`` that no tuning run used (tuning
and tests use seeds below 100).

RHCP plans of every scenario, preset and horizon go through one pool of many plans
(:func:`vfi_jax.pool.pooled`); CVBFP plans run one after another on the CPU. Each plan's
line (:func:`row`) is appended the moment it ends (:func:`vfi_jax.runs.append_line`: one
write, flushed), so an interrupted run — Ctrl-C, a killed job — keeps every finished plan
and no broken line, and a rerun with the same arguments skips what the file holds
(:func:`done`). With a Ray address (:func:`run`'s ``ray``), the same work runs as Ray tasks
on an existing cluster, and their lines land in the same file.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfi_jax import machine as vm
from vfi_jax import pool
from vfi_jax.config.scenario import load_scenario
from vfi_jax.runs import append_line, record

# planner name → the planner file RHCP loads each scenario with (None: the scenario's own); cvbfp: the baseline
PLANNERS: dict[str, str | None] = {"rhcp-paper": "paper", "rhcp": None, "cvbfp": None}
SEED_FLOOR = 1_000_000  # start-draw seeds of experiments; tuning and tests use seeds below 100
PAPER_SCENARIOS = ("paper_chimney_walking", "paper_wall_walking", "paper_chimney_climbing", "paper_stepping_stones")


@dataclass(frozen=True)
class Task:
    """One plan of an experiment: ``scenario`` (a name or path), ``planner`` (a key of
    :data:`PLANNERS`), ``horizon`` (None for CVBFP), ``draw`` (0 … N − 1) and the start-draw
    ``seed`` of that draw."""

    scenario: str
    planner: str
    horizon: int | None
    draw: int
    seed: int

    @property
    def key(self) -> tuple:
        return (self.scenario, self.planner, self.horizon, self.draw)


def _name(scenario: str) -> str:
    """A scenario's name in the lines: a path's file stem, else the built-in name."""
    return Path(scenario).stem if scenario.endswith((".yaml", ".yml")) else scenario


def draw_seeds(seed: int, n: int) -> list[int]:
    """The start-draw seeds (n,) of an experiment seeded with ``seed``: distinct, at least
    ``SEED_FLOOR``, the first k the same for every n ≥ k."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out: list[int] = []
    while len(out) < n:
        s = int(rng.integers(SEED_FLOOR, 2**31 - 1))
        if s not in out:
            out.append(s)
    return out


def tasks(scenarios: Iterable[str], planners: Iterable[str], horizons: Iterable[int], n: int,
          seed: int) -> list[Task]:
    """Every (scenario, planner, horizon, draw) of the experiment, scenarios outermost; CVBFP
    once per draw (no horizon). Raises ValueError on an unknown planner or a bad n."""
    planners, horizons = list(planners), list(horizons)
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise ValueError(f"unknown planner {unknown[0]!r} (planners: {', '.join(PLANNERS)})")
    if n < 1:
        raise ValueError(f"expected at least 1 start draw, got {n}")
    seeds = draw_seeds(seed, n)
    out = []
    for sc in scenarios:
        for p in planners:
            for k in ([None] if p == "cvbfp" else horizons):
                out += [Task(str(sc), p, k, d, s) for d, s in enumerate(seeds)]
    return out


def row(task: Task, plan, experiment_seed: int, commit: str | None) -> dict:
    """The JSON line of a finished plan (a Plan or a PlanError) of ``task``: the
    experiment's keys (``experiment_seed``, ``planner``, ``draw``, ``commit``) and the plan's
    :func:`vfi_jax.runs.record` (scenario, preset, horizon, seed, status, stance changes,
    planning time, ``pool_share_s`` for pooled RHCP plans, posture calls, QP solves, budgets,
    machine, versions, dtype)."""
    rec = record(plan)
    rec.pop("label", None)
    return {"experiment_seed": experiment_seed, "planner": task.planner, "draw": task.draw, **rec,
            "scenario": _name(task.scenario),
            "horizon": task.horizon, "commit": commit}


def done(jsonl) -> set[tuple]:
    """The (scenario, planner, horizon, draw) of every plan the experiment file holds (none
    if it does not exist). Raises ``OSError`` on a file that is not an experiment's lines."""
    from vfi_jax.stats import load_runs

    if not Path(jsonl).exists():
        return set()
    try:
        return {(r["scenario"], r["planner"], r["horizon"], int(r["draw"])) for r in load_runs(jsonl)}
    except (ValueError, KeyError, TypeError) as err:
        raise OSError(f"{jsonl}: not the lines of an experiment, cannot resume it ({type(err).__name__}: {err})") \
            from None


def plans(todo: list[Task], budgets: dict, slots: int = pool.SLOTS, sizes: pool.Buckets | None = None,
          pad: bool = False) -> Iterator[tuple[Task, object]]:
    """Make the plans of ``todo`` and yield (task, Plan | PlanError) as each ends: the RHCP
    tasks in one pool first, then the CVBFP ones one after another. ``budgets``:
    ``timeout_s`` / ``max_posture_calls`` of every plan (None: the scenario's)."""
    from vfi_jax.api import jobs

    rhcp = [t for t in todo if t.planner != "cvbfp"]
    loaded: dict = {}
    js = []
    over = {k: v for k, v in budgets.items() if v is not None}
    for t in rhcp:
        key = (t.scenario, t.planner, t.horizon)
        if key not in loaded:
            loaded[key] = jobs([t.scenario], [0], t.horizon, planner=PLANNERS[t.planner], **over)[0].scenario
        js.append(pool.Job(loaded[key], t.seed))
    if pad and js:
        from vfi_jax.scenario import pad_to_common

        padded = dict(zip(list(loaded), pad_to_common(list(loaded.values()))))
        js = [pool.Job(padded[(t.scenario, t.planner, t.horizon)], t.seed) for t in rhcp]
    for i, p in pool.pooled(js, slots=slots, sizes=sizes, mix=pad):
        yield rhcp[i], p
    cv = [t for t in todo if t.planner == "cvbfp"]
    if cv:
        from vfi_jax.baselines import cvbfp

        scenarios = {t.scenario: load_scenario(t.scenario) for t in cv}
        for t in cv:
            yield t, _cvbfp_plan(cvbfp, scenarios[t.scenario], t.seed, budgets)


def _cvbfp_plan(cvbfp, sc, seed: int, budgets: dict):
    """A CVBFP plan, or a PlanError where it raised (so one bad plan does not end the run)."""
    import traceback

    try:
        return cvbfp.plan(sc, seed, timeout_s=budgets.get("timeout_s"), max_calls=budgets.get("max_posture_calls"))
    except Exception as err:  # noqa: BLE001 — recorded as the plan's ERROR line
        return pool.PlanError(sc.name, seed, 0, "cvbfp", f"{type(err).__name__}: {err}",
                              "".join(traceback.format_exception(err)))


def run(jsonl, scenarios: Iterable[str], planners: Iterable[str] = ("rhcp-paper", "rhcp", "cvbfp"),
        horizons: Iterable[int] = (2,), n: int = 130, seed: int = 0, timeout_s: float | None = None,
        max_calls: int | None = None, slots: int = pool.SLOTS, sizes: pool.Buckets | None = None,
        pad: bool = False, ray: str | None = None, on_row: Callable[[dict], None] | None = None,
        on_start: Callable[[int, int], None] | None = None) -> list[dict]:
    """Run the experiment into ``jsonl`` (module docstring): plans whose line the file holds
    already are skipped; each finished plan's line is appended as it ends and passed to
    ``on_row``. ``on_start(todo, skipped)`` is called once the work is known. ``ray``: the
    address of a Ray cluster (``"auto"``, ``"local"`` for a local instance, or
    ``host:port``) to run the work on. Returns the lines written by this call. Raises
    ValueError on bad arguments (nothing written), ``ConfigError``/``OSError`` on a scenario
    that does not load or a file that is not an experiment's."""
    all_tasks = tasks(scenarios, planners, horizons, n, seed)
    for name in {t.scenario for t in all_tasks}:  # every scenario loads before anything is planned
        load_scenario(name)
    have = done(jsonl)
    todo = [t for t in all_tasks if (_name(t.scenario), t.planner, t.horizon, t.draw) not in have]
    if on_start is not None:
        on_start(len(todo), len(all_tasks) - len(todo))
    Path(jsonl).parent.mkdir(parents=True, exist_ok=True)
    budgets = {"timeout_s": timeout_s, "max_posture_calls": max_calls}
    commit = vm.commit()
    written = []
    source = (_ray_plans(ray, todo, seed, budgets, slots, sizes, pad) if ray is not None
              else ((t, row(t, p, seed, commit)) for t, p in plans(todo, budgets, slots, sizes, pad)))
    for _, line in source:
        append_line(jsonl, json.dumps(line))
        written.append(line)
        if on_row is not None:
            on_row(line)
    return written


# ---- Ray: the same work as tasks on a cluster -------------------------------------------------

RAY_CHUNK = 32  # plans per Ray task: what an interrupted Ray run can lose


def _ray_chunk(chunk: list[Task], seed: int, budgets: dict, slots: int, sizes, pad: bool) -> list[tuple[Task, dict]]:
    """A Ray task: the plans of ``chunk`` (one scenario and planner), with their lines."""
    commit = vm.commit()
    return [(t, row(t, p, seed, commit)) for t, p in plans(chunk, budgets, slots, sizes, pad)]


def _ray_plans(address: str, todo: list[Task], seed: int, budgets: dict, slots: int, sizes, pad: bool):
    """Yield (task, line) from Ray tasks of at most ``RAY_CHUNK`` plans of one scenario and
    planner each (RHCP: a pool, on a GPU where the cluster has GPUs; CVBFP: on a CPU), as
    each task ends."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs Ray: pip install 'vfi_jax[ray]'") from None
    ray.init(address=None if address == "local" else address, ignore_reinit_error=True,
             include_dashboard=False, log_to_driver=False)
    gpus = ray.cluster_resources().get("GPU", 0) >= 1
    on_gpu = ray.remote(num_gpus=1 if gpus else 0, num_cpus=1)(_ray_chunk)
    on_cpu = ray.remote(num_cpus=1)(_ray_chunk)
    groups: dict = {}
    for t in todo:
        groups.setdefault((t.scenario, t.planner), []).append(t)
    pending = [(on_cpu if g[0].planner == "cvbfp" else on_gpu).remote(g[i:i + RAY_CHUNK], seed, budgets, slots,
                                                                       sizes, pad)
               for g in groups.values() for i in range(0, len(g), RAY_CHUNK)]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield from ray.get(ready[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
