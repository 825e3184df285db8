"""The search as a resumable machine (``search.searching``) against the search as it was
before (``_reference_search`` below: ``search.search`` and its ``_grow`` copied from the tree
before the machine, the rule calling ``expand`` itself), on many random abstract graphs.

Each case is a small graph (node → child keys, which may lead back to visited nodes), its
potentials (few distinct values, so ties are met), a goal or none, and random limits:
horizon, deepening, backing up, steps, target, a timeout on a fake clock that advances with
the search's own expansions, an expansion budget, and an expander that, like the planner's,
leaves the rest of a layer unexpanded once past the deadline. Every call a search makes —
``clock()``, ``out_of_budget()``, ``is_goal``, each request, each move — is logged; the
machine must make the same calls in the same order and end with the same trace, driven
alone by ``search.search`` and driven by hand, interleaved with other searches, one round
being every active search's request expanded together in one call.

The helpers ``_frontier``, ``_leaves`` and ``_score`` are shared with the reference: the
machine changed only ``search`` and ``_grow``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from vfi_jax.search import (
    SEARCH_TARGETS,
    Move,
    Node,
    PlanStatus,
    SearchTrace,
    _frontier,
    _leaves,
    _score,
    advance,
    search,
    searching,
)

# ---- the reference: the rule as it was, expand called in place ----------------------------------------------


def _reference_grow(node: Node, depth: int, horizon: int, visited: set, expand, stopped, late, trace: SearchTrace):
    """vfi_jax.search._grow before the machine (expand called in place of a yield)."""
    for _ in range(depth):
        status = stopped()
        if status is not None:
            return status
        if depth == horizon:
            todo = [n for n, _ in _frontier(node, depth)]
        else:
            todo = [n for c in node.children or [] if c.key not in visited for n, _ in _frontier(c, depth - 1)]
        if not todo:
            return None
        expand(todo)
        trace.layers += 1
        trace.expansions += len(todo)
        if late():  # the expander may have stopped the layer at the deadline
            return PlanStatus.TIMEOUT
    return None



def _reference_search(
    root: Node,
    expand: Callable[[list], None],
    is_goal: Callable[[Node], bool],
    horizon: int,
    progress_tol: float,
    max_backups: int,
    max_steps: int,
    timeout_s: float = float("inf"),
    on_move: Callable[[Node, Node, Move], None] | None = None,
    out_of_budget: Callable[[], bool] | None = None,
    deepening: int = 0,
    clock: Callable[[], float] = time.perf_counter,
    target: str = "horizon",
) -> SearchTrace:
    """vfi_jax.search.search before the machine: the rule calling ``expand`` itself."""
    if target not in SEARCH_TARGETS:
        raise ValueError(f"target: expected one of {SEARCH_TARGETS}, got {target!r}")
    t0 = clock()

    def late():
        return clock() - t0 > timeout_s

    def stopped():  # before a layer: the clock first, then the call budget
        if late():
            return PlanStatus.TIMEOUT
        if out_of_budget is not None and out_of_budget():
            return PlanStatus.CALL_LIMIT
        return None

    trace = SearchTrace(PlanStatus.STEP_LIMIT)
    visited = {root.key}
    path = [root]  # executed nodes; backing up pops
    non_progress = 0
    while True:
        node = path[-1]
        if is_goal(node):
            trace.status = PlanStatus.REACHED_GOAL
            return trace
        if len(trace.moves) >= max_steps:
            trace.status = PlanStatus.STEP_LIMIT
            return trace
        # grow down to the horizon; where it finds no progress, look up to ``deepening`` layers further
        for depth in range(horizon, horizon + deepening + 1):
            status = _reference_grow(node, depth, horizon, visited, expand, stopped, late, trace)
            if status is not None:
                trace.status = status
                return trace
            branches = [b for b in _leaves(node, depth, anywhere=target == "tree") if b[0].key not in visited]
            if not branches:
                break  # nothing admissible: looking deeper cannot help
            first, best, _ = min(branches, key=lambda b: _score(b, target, is_goal))
            progress = best.potential <= node.potential - progress_tol or (target == "tree" and is_goal(best))
            kind = Move.PROGRESS if progress else Move.SIDESTEP
            if kind == Move.PROGRESS:
                break
        if branches:
            nxt = first
        elif len(path) > 1:
            kind, nxt = Move.BACKUP, path[-2]
        else:
            trace.status = PlanStatus.DEAD_END
            return trace
        non_progress = 0 if kind == Move.PROGRESS else non_progress + 1
        if non_progress > max_backups:
            trace.status = PlanStatus.NO_PROGRESS
            return trace
        trace.moves.append((node, nxt, kind))
        if on_move is not None:
            on_move(node, nxt, kind)
        if kind == Move.BACKUP:
            path.pop()
        else:
            visited.add(nxt.key)
            path.append(nxt)


# ---- random cases and the log of a search's calls ------------------------------------------------------------


@dataclass
class _Case:
    """One abstract search problem and its limits (keys are ints, the root is 0)."""

    graph: dict
    phi: dict
    goal: int  # -1: none
    horizon: int
    deepening: int
    progress_tol: float
    max_backups: int
    max_steps: int
    target: str
    timeout_s: float
    max_expansions: int | None
    cut: bool  # the expander leaves the rest of a layer unexpanded once past the timeout


def _case(rng) -> _Case:
    n = int(rng.integers(1, 41))
    sizes = np.where(rng.random(n) < 0.2, 0, rng.integers(1, min(n, 4) + 1, n))  # a fifth of the nodes dead ends
    sizes[0] = sizes[0] or (rng.random() < 0.9)  # the root one in ten times
    graph = {k: rng.choice(n, size=int(sizes[k]), replace=False).tolist() for k in range(n)}
    horizon = int(rng.integers(1, 4))
    return _Case(
        graph=graph,
        phi={k: 0.5 * float(v) for k, v in enumerate(rng.integers(0, 8, n))},
        goal=int(rng.integers(1, n)) if n > 1 and rng.random() < 0.8 else -1,
        horizon=horizon,
        deepening=int(rng.integers(0, 5 - horizon)),
        progress_tol=float(rng.choice([0.1, 0.5, 1.0])),
        max_backups=int(rng.integers(0, 5)),
        max_steps=int(rng.integers(0, 31)),
        target=str(rng.choice(SEARCH_TARGETS)),
        timeout_s=float("inf") if rng.random() < 0.5 else float(rng.uniform(0, 25)),
        max_expansions=None if rng.random() < 0.5 else int(rng.integers(0, 60)),
        cut=bool(rng.random() < 0.5),
    )


def _id(node: Node) -> tuple:
    """A node's identity across runs: the keys from the root down to it (siblings' keys differ)."""
    keys = []
    while node is not None:
        keys.append(node.key)
        node = node.parent
    return tuple(reversed(keys))


@dataclass(eq=False)
class _World:
    """A case and the log of every call its search makes. Time is the search's own work: one
    unit per node expanded, a quarter per goal test and a little per read of the clock, so a
    timeout lands at the same point in every run, before a layer or after it, and pooled
    searches each count only their own work."""

    case: _Case
    log: list = field(default_factory=list)
    expanded: int = 0
    reads: int = 0
    goal_tests: int = 0
    cuts: int = 0

    def now(self) -> float:
        return self.expanded + 0.25 * self.goal_tests + 0.001 * self.reads

    def clock(self) -> float:
        self.reads += 1
        self.log.append(("clock", self.now()))
        return self.now()

    def out_of_budget(self) -> bool:
        spent = self.expanded >= self.case.max_expansions
        self.log.append(("budget", spent))
        return spent

    def is_goal(self, node: Node) -> bool:
        self.goal_tests += 1
        self.log.append(("goal", _id(node)))
        return node.key == self.case.goal

    def on_move(self, a: Node, b: Node, kind: Move) -> None:
        self.log.append(("move", _id(a), _id(b), kind))

    def root(self) -> Node:
        return Node(0, self.case.phi[0], data=self)

    def children(self, node: Node) -> list | None:
        """The children of ``node``, or None (left unexpanded) past the timeout when the case cuts."""
        if self.case.cut and self.now() > self.case.timeout_s:
            self.cuts += 1
            return None
        self.expanded += 1
        return [Node(c, self.case.phi[c], data=self, parent=node, depth=node.depth + 1)
                for c in self.case.graph[node.key]]

    def expand(self, nodes: list) -> None:
        """The expander of a search driven alone: sets the children itself."""
        self.log.append(("expand", [_id(n) for n in nodes]))
        for n in nodes:
            n.children = self.children(n)

    def args(self) -> tuple:
        c = self.case
        budget = None if c.max_expansions is None else self.out_of_budget
        return (self.is_goal, c.horizon, c.progress_tol, c.max_backups, c.max_steps, c.timeout_s, self.on_move, budget,
                c.deepening, self.clock, c.target)


def _summary(trace: SearchTrace, world: _World) -> tuple:
    return (trace.status, [(_id(a), _id(b), k) for a, b, k in trace.moves], trace.layers, trace.expansions,
            world.log)


def _alone_reference(case: _Case) -> tuple:
    w = _World(case)
    root = w.root()
    is_goal, *rest = w.args()
    return _summary(_reference_search(root, w.expand, is_goal, *rest), w), w


def _alone(case: _Case) -> tuple:
    w = _World(case)
    root = w.root()
    is_goal, *rest = w.args()
    return _summary(search(root, w.expand, is_goal, *rest), w), w


def _pooled(cases: list) -> list:
    """Drive one machine per case in one loop: each round, every active machine's request is
    concatenated, expanded in one call (children returned, not set) and split back."""
    worlds = [_World(c) for c in cases]
    machines = [searching(w.root(), *w.args()) for w in worlds]
    out = [advance(m) for m in machines]
    rounds = 0
    while True:
        active = [i for i, o in enumerate(out) if not isinstance(o, SearchTrace)]
        if not active:
            break
        rounds += 1
        nodes = [n for i in active for n in out[i]]
        for i in active:  # each search's own request, as its expander would have seen it
            worlds[i].log.append(("expand", [_id(n) for n in out[i]]))
        children = [n.data.children(n) for n in nodes]  # one call for the round; each node's world counts its own
        at = 0
        for i in active:
            k = len(out[i])
            out[i] = advance(machines[i], children[at:at + k])
            at += k
    return [_summary(t, w) for t, w in zip(out, worlds)], rounds


# ---- the tests --------------------------------------------------------------------------------------------------


def test_the_machine_makes_the_calls_and_the_trace_of_the_reference():
    """1,500 random cases: ``search`` (the machine driven alone) equals the reference call for
    call; and the cases between them meet every status, every move, deepening that changes
    the outcome, timeouts before and after a layer, cut layers and spent budgets."""
    rng = np.random.default_rng(35)
    seen_status, seen_moves = set(), set()
    deepened = early = late = cut = 0
    for i in range(1500):
        case = _case(rng)
        ref, w = _alone_reference(case)
        got, _ = _alone(case)
        assert got == ref, f"case {i}: {case}"
        status, moves, *_ = ref
        seen_status.add(status)
        seen_moves.update(k for *_, k in moves)
        cut += w.cuts > 0
        if status == PlanStatus.TIMEOUT:  # the clock read last, after a layer or before one
            late += w.log[-2][0] == "expand"
            early += w.log[-2][0] != "expand"
        if case.deepening:
            case0 = _Case(**{**case.__dict__, "deepening": 0})
            deepened += _alone_reference(case0)[0][:2] != ref[:2]
    assert seen_status == set(PlanStatus) and seen_moves == set(Move)
    assert deepened > 10 and early > 10 and late > 10 and cut > 10, (deepened, early, late, cut)


def test_interleaved_searches_each_get_their_trace_alone():
    """Groups of 1 to 8 searches on different graphs driven in one loop, one expansion call
    per round, each with its own clock and budget: each search's calls and trace are those
    it makes alone."""
    rng = np.random.default_rng(350)
    multi = 0
    for g in range(80):
        cases = [_case(rng) for _ in range(int(rng.integers(1, 9)))]
        pooled, rounds = _pooled(cases)
        alone = [_alone_reference(c)[0] for c in cases]
        assert pooled == alone, f"group {g}"
        layers = sorted((p[2] for p in pooled), reverse=True)
        assert rounds == layers[0]  # a round per layer of the longest search
        multi += len(layers) > 1 and layers[1] > 0  # at least two searches shared a round
    assert multi > 40


def test_a_reply_of_children_is_checked_against_the_request():
    w = _World(_Case({0: [1], 1: []}, {0: 1.0, 1: 0.0}, 1, 1, 0, 0.1, 0, 5, "horizon", float("inf"), None, False))
    machine = searching(w.root(), *w.args())
    request = advance(machine)
    assert [n.key for n in request] == [0]
    with pytest.raises(ValueError, match="2 lists of children sent for 1 nodes"):
        advance(machine, [[], []])


def test_the_machine_refuses_an_unknown_target_when_made():
    w = _World(_Case({0: []}, {0: 1.0}, -1, 1, 0, 0.1, 0, 5, "horizon", float("inf"), None, False))
    with pytest.raises(ValueError, match="target: expected one of"):
        searching(w.root(), *w.args()[:-1], "leaf")
    assert w.log == []  # nothing asked of the caller: not even the clock


def test_a_search_that_ends_at_once_requests_nothing():
    # the root is the goal: the first resumption returns the trace
    w = _World(_Case({0: [0]}, {0: 1.0}, 0, 1, 0, 0.1, 0, 5, "horizon", float("inf"), None, False))
    out = advance(searching(w.root(), *w.args()))
    assert isinstance(out, SearchTrace) and out.status == PlanStatus.REACHED_GOAL and out.layers == 0
    assert w.log == [("clock", 0.001), ("goal", (0,))] and out.moves == []
