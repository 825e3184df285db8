"""Many plans of one scenario searched together, with one batched posture call per round.

Each plan (a seed) runs its own search machine (:func:`vfi_jax.search.searching`), the rule
:func:`vfi_jax.planner.plan` runs through :func:`~vfi_jax.search.search`. A *round* gathers
the request of every plan still searching (the nodes of one layer: every active machine has
exactly one), turns the nodes into posture calls (:func:`~vfi_jax.planner.layer_pairs`),
solves all of them with one :func:`~vfi_jax.planner.expand_layer` call in fixed-size batches
(so the batches are full where one plan's layers would leave them mostly padding), gives
each plan its nodes' children (:func:`~vfi_jax.planner.attach_children` over the plan's own
nodes, so the balance term is batched as when planned alone) and resumes the machines. The
rows of a batched posture call do not depend on each other, so a pooled plan is the plan
:func:`~vfi_jax.planner.plan` makes alone (tests/test_pool.py).

Clocks. A plan's ``timeout_s`` runs on a clock of its own: the rounds it took part in (every
round from its start to its end, without compile time, as for a plan alone) and the time its
own machine ran between them, not the time spent advancing the other plans' machines.
Unlike a plan alone, a round is not cut between batches at one plan's deadline (the others
go on): a plan past its timeout ends with ``TIMEOUT`` after the round, its last layer
complete. ``max_posture_calls`` counts each plan's own calls, as alone.

The plans share one scenario, so one compiled expand call serves them all.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from vfi_jax import planner
from vfi_jax import scenario as scm
from vfi_jax.plan import Plan
from vfi_jax.search import SearchTrace, advance, searching


class _OwnClock:
    """A pooled plan's planning time (s): the rounds it took part in plus its machine's own
    running time; ``clock()`` reads it, also while the machine runs."""

    def __init__(self) -> None:
        self.spent = 0.0
        self.since: float | None = None  # perf_counter at which the machine was resumed, while it runs

    def __call__(self) -> float:
        return self.spent + (0.0 if self.since is None else time.perf_counter() - self.since)

    def resume(self, machine, reply=None):
        """Advance ``machine`` (:func:`vfi_jax.search.advance`), counting the time it runs."""
        self.since = time.perf_counter()
        try:
            return advance(machine, reply)
        finally:
            self.spent += time.perf_counter() - self.since
            self.since = None


def plan_many(sc: scm.Scenario, seeds, horizon: int | None = None, progress=None, **overrides) -> list[Plan]:
    """Plan the loaded scenario ``sc`` from the start of every seed in ``seeds``, all
    searches together (module docstring). ``horizon``, ``overrides`` and the returned
    :class:`Plan` s (in the order of ``seeds``) are those of :func:`vfi_jax.planner.plan`;
    ``progress(info)`` is called after every executed step of any plan, ``info["seed"]``
    naming it. ``planning_time_s`` of a plan is the wall time from the pool's start to the
    plan's end. Raises as :func:`vfi_jax.planner.plan` does."""
    if not isinstance(sc, scm.Scenario):
        raise TypeError(f"pool.plan_many: expected a loaded Scenario, got {type(sc).__name__}")
    sc = planner.settle(sc, horizon, overrides)
    s = sc.search
    seeds = list(seeds)
    starts = [planner.start(sc, seed, progress, {"seed": seed}) for seed in seeds]
    t0 = min((st[4] for st in starts), default=time.perf_counter())
    clocks = [_OwnClock() for _ in seeds]
    machines = [searching(root, planner.goal_test(sc), s.horizon, s.progress_tol, s.max_backups, s.max_steps,
                          s.timeout_s, on_move, budget, s.deepening, clock, s.target)
                for (root, _, on_move, budget, _), clock in zip(starts, clocks)]
    out = [clock.resume(m) for clock, m in zip(clocks, machines)]
    walls = [time.perf_counter() - t0 if isinstance(o, SearchTrace) else 0.0 for o in out]
    while True:
        active = [i for i, o in enumerate(out) if not isinstance(o, SearchTrace)]
        if not active:
            break
        took = _round(sc, [out[i] for i in active], [starts[i][1] for i in active])
        for i in active:
            clocks[i].spent += took
            out[i] = clocks[i].resume(machines[i])
            if isinstance(out[i], SearchTrace):
                walls[i] = time.perf_counter() - t0
    return [planner.assemble(sc, seed, st[0], trace, st[1], wall)
            for seed, st, trace, wall in zip(seeds, starts, out, walls)]


def _round(sc: scm.Scenario, requests: list, counters: list) -> float:
    """Expand every request (a list of nodes) of a round with one posture call, setting the
    nodes' children; counts each plan's calls, QP solves and the round's compile time in its
    ``counters``. Returns the round's time (s) without compiling."""
    t = time.perf_counter()
    pairs: list[tuple[int, int, int]] = []
    nodes: list = []  # of Nodes whose data are the planner's steps
    spans = []
    for request in requests:
        own = planner.layer_pairs(sc, request)
        spans.append((len(pairs), len(pairs) + len(own)))
        pairs += [(i + len(nodes), f, surf) for i, f, surf in own]
        nodes += request
    res, spent = None, planner.Counters()
    if pairs:
        res = planner.expand_layer(sc, np.stack([n.data.q for n in nodes]), [n.data.stance for n in nodes], pairs,
                                   spent)
    at = 0
    for request, (a, b), c in zip(requests, spans, counters):
        if a == b:  # no posture call: the plan's nodes have no children
            for n in request:
                n.children = []
        else:
            share = jax.tree.map(lambda x, a=a, b=b: x[a:b], res)
            planner.attach_children(sc, request, [(i - at, f, surf) for i, f, surf in pairs[a:b]], share)
            c.posture_calls += b - a
            c.qp_solves += int(share.qp_solves.sum())
        c.compile_s += spent.compile_s
        at += len(request)
    return time.perf_counter() - t - spent.compile_s
