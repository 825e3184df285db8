"""The RHCP search rule (paper §5.2) on an abstract tree: nodes, statuses, the backing-up rule.

Nothing here knows about postures: a :class:`Node` has a hashable ``key`` (its identity;
for the planner the stance), a ``potential`` Φ (lower is better) and opaque ``data``, and
the caller's ``expand(nodes)`` sets the children of a whole layer at once. So the rule is
tested on abstract graphs (tests/test_search.py) as well as on scenarios
(:mod:`vfi_jax.planner` is the glue that expands nodes with posture calls).

From the current node the search expands layer by layer down to the horizon k (subtrees
already expanded are reused); the horizon node with the lowest Φ wins and the first step
of its branch is executed; the search repeats from there.

Backing-up rule (docs/planner.md). Every executed node is remembered; a branch whose first
step returns to a remembered node is not admissible. At each node:

1. *progress* — the best admissible horizon node lowers Φ by at least ``progress_tol``:
   execute its first step;
2. *deepening* — otherwise, up to ``deepening`` times, search one layer deeper from the
   same node and test for progress again;
3. *sidestep* — otherwise, if an admissible branch exists, execute the first step of the
   best one anyway (Φ may rise);
4. *back up* — otherwise (every branch fails or revisits), retrace the last executed
   step in reverse to the previous node, whose other branches are then considered.

Sidesteps and back-ups are "non-progress moves"; more than ``max_backups`` in a row end
the search with ``NO_PROGRESS``; a dead end at the start node ends it with ``DEAD_END``.
Other endings: the goal (``is_goal`` of the current node), ``STEP_LIMIT`` (``max_steps``
moves), ``CALL_LIMIT`` (the caller's ``out_of_budget()``, asked before each layer: a budget
of work, so unlike the wall clock it ends a plan at the same point on a busy or idle
machine) and ``TIMEOUT`` (``timeout_s`` on the caller's clock, read before and after each
layer).

The rule as a resumable machine. :func:`searching` is the rule itself, a generator that
*yields* each layer it needs expanded (a list of nodes) and is resumed once the layer is
expanded; :func:`search` is the thin driver that answers every request with one
``expand(nodes)`` call. A driver holding many searches (one per plan) can instead gather
every search's request of a round, expand them all in one posture call, and resume each
search with its share (:func:`advance`). The rule is written as a generator rather than
an explicit state object with a ``step`` method because it is a loop of moves around a
loop of deepening around a loop of layers, with the request innermost: as a generator the
code keeps that shape, its state (the path, the visited keys, the non-progress count, the
depth being tried) stays in local variables, and the order of the checks reads top to
bottom; a state object would have to flatten the three loops into a program counter and
fields, a second rendering of the rule that could drift from the first.

Time and budget stay the caller's: the machine calls ``clock()`` and ``out_of_budget()``
itself, at the points given above (``clock()`` once when it starts, then before and after
each layer), and since it runs only while a driver resumes it, the driver decides what
those calls see — for pooled plans each search can get its own clock that counts only the
rounds it took part in.

This module imports nothing from vfi_jax: it sits in the lowest layers of the import graph.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field

# the node an RHCP branch is scored by: its horizon leaf (the paper's rule) or its best node
# at any depth, goal nodes first (``search(target=...)``; ``search.target`` of a scenario)
SEARCH_TARGETS = ("horizon", "tree")
# the deepest search: horizon k ∈ 1 … MAX_HORIZON, horizon + deepening ≤ MAX_HORIZON layers (the one place
# the bound is written: the planner, the scenario loader and the CLI read it)
MAX_HORIZON = 4


class PlanStatus(enum.IntEnum):
    """How a search (and so a plan, ``Plan.status``) ended."""

    REACHED_GOAL = 0
    STEP_LIMIT = 1
    TIMEOUT = 2
    NO_PROGRESS = 3  # more than max_backups non-progress moves in a row
    DEAD_END = 4  # no admissible branch and nothing to back up to
    CALL_LIMIT = 5  # the posture-call budget (max_posture_calls) is spent


class Move(enum.IntEnum):
    """Kind of an executed step (``Plan.move``)."""

    PROGRESS = 0
    SIDESTEP = 1
    BACKUP = 2


@dataclass(eq=False)
class Node:
    """A node of the search tree. ``data`` is whatever the expansion attached (for the
    posture planner: the PostureResult row that reached it); ``children`` is None until
    the node is expanded."""

    key: object
    potential: float
    data: object = None
    parent: Node | None = None
    depth: int = 0
    children: list | None = None


@dataclass
class SearchTrace:
    """What :func:`search` did: the executed moves (from-node, to-node, kind), the status,
    and counters (layers expanded, nodes expanded)."""

    status: PlanStatus
    moves: list = field(default_factory=list)
    layers: int = 0
    expansions: int = 0


def _frontier(node: Node, depth: int):
    """Unexpanded nodes within ``depth`` layers below ``node`` (and ``node`` itself)."""
    out, stack = [], [(node, 0)]
    while stack:
        n, d = stack.pop()
        if d >= depth:
            continue
        if n.children is None:
            out.append((n, d))
        else:
            stack.extend((c, d + 1) for c in n.children)
    return out


def _leaves(node: Node, depth: int, anywhere: bool = False):
    """(first-step child, node, its depth) triples of the branches below ``node``: each
    branch's leaf — where it reaches the horizon ``depth`` or where expansion found no
    children — or, with ``anywhere``, every node of the branch within ``depth``."""
    out = []
    for c in node.children or []:
        stack = [(c, 1)]
        while stack:
            n, d = stack.pop()
            leaf = d >= depth or not n.children
            if leaf or anywhere:
                out.append((c, n, d))
            if not leaf:
                stack.extend((k, d + 1) for k in n.children)
    return out


# what the machine yields (the nodes of one layer, to be expanded) and what it may be sent back
# (their children, one list per node in order; None where the driver set ``children`` itself)
Request = list[Node]
Reply = list[list[Node] | None] | None


def _grow(node: Node, depth: int, horizon: int, visited: set, stopped, late,
          trace: SearchTrace) -> Generator[Request, Reply, PlanStatus | None]:
    """Expand the tree below ``node`` layer by layer down to ``depth`` (cached subtrees
    are reused), yielding each layer's nodes to be expanded. Layers beyond ``horizon``
    (deepening) grow only below admissible first steps (keys not in ``visited``): the
    others cannot be chosen. ``stopped()`` (asked before each layer) and ``late()`` (after
    it) return the status that ends the search, or None; so does this generator."""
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
        children = yield todo
        if children is not None:
            if len(children) != len(todo):
                raise ValueError(f"search: {len(children)} lists of children sent for {len(todo)} nodes")
            for n, c in zip(todo, children):
                n.children = c
        trace.layers += 1
        trace.expansions += len(todo)
        if late():  # the expander may have stopped the layer at the deadline
            return PlanStatus.TIMEOUT
    return None


def _score(branch, target: str, is_goal) -> tuple:
    """The sort key (lowest first) of a branch (first-step child, scored node, its depth):
    with ``target`` ``"horizon"`` the scored node's Φ, ties broken by the first step's; with
    ``"tree"`` goal nodes before all others, the shallowest first, then Φ."""
    first, n, d = branch
    if target == "horizon":
        return (n.potential, first.potential)
    if is_goal(n):
        return (0, d, 0.0, first.potential)
    return (1, 0, n.potential, first.potential)


def searching(
    root: Node,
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
) -> Generator[Request, Reply, SearchTrace]:
    """RHCP with the backing-up rule of the module docstring, as a machine to be driven.

    Returns a generator that yields each layer to expand — a :data:`Request`, the list of
    nodes of one layer, all to be expanded together — and returns (``StopIteration.value``;
    :func:`advance` unwraps it) the :class:`SearchTrace` once the search ends. Resume it
    after each request with either None, once the driver has set ``children`` (a list,
    possibly empty) on every node of the request, or the children themselves, one list per
    node in the request's order (None for a node left unexpanded, as an expander stopped
    at a deadline leaves it). The arguments are :func:`search`'s but ``expand``;
    ``clock()`` is first read when the generator is first resumed, not when it is made.
    Raises ``ValueError`` on an unknown ``target`` at once.
    """
    if target not in SEARCH_TARGETS:
        raise ValueError(f"target: expected one of {SEARCH_TARGETS}, got {target!r}")
    return _rule(root, is_goal, horizon, progress_tol, max_backups, max_steps, timeout_s, on_move, out_of_budget,
                 deepening, clock, target)


def _rule(root, is_goal, horizon, progress_tol, max_backups, max_steps, timeout_s, on_move, out_of_budget,
          deepening, clock, target) -> Generator[Request, Reply, SearchTrace]:
    """The body of :func:`searching` (a generator of its own, so that :func:`searching`
    checks its arguments when called, not when first resumed)."""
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
            status = yield from _grow(node, depth, horizon, visited, stopped, late, trace)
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


def advance(machine: Generator[Request, Reply, SearchTrace], reply: Reply = None) -> Request | SearchTrace:
    """Resume a :func:`searching` machine with ``reply`` (None to start it, or after a
    request whose nodes the driver expanded itself; else the children of the last
    request's nodes): its next request, or its :class:`SearchTrace` once it has ended."""
    try:
        return machine.send(reply)
    except StopIteration as done:
        return done.value


def search(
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
    """RHCP with the backing-up rule of the module docstring: :func:`searching` driven
    alone, each request answered by one ``expand`` call.

    ``expand(nodes)`` sets ``children`` (a list, possibly empty) on every node given —
    all of one layer in one call. ``out_of_budget()``, asked before each layer like the
    timeout, ends the search with ``CALL_LIMIT`` once it returns True. Where no branch to
    the horizon makes progress, the search looks one layer deeper, up to ``deepening``
    layers beyond ``horizon``, before it sidesteps or backs up. ``timeout_s`` is measured
    on ``clock`` (s; the planner's excludes compile time). ``target`` (:data:`SEARCH_TARGETS`) picks
    the node a branch is scored by: ``"horizon"``, its leaf (the paper's rule), or
    ``"tree"``, its best node at any depth, a goal node first (the shallowest). Returns the
    executed moves and the final status.
    """
    machine = searching(root, is_goal, horizon, progress_tol, max_backups, max_steps, timeout_s, on_move,
                        out_of_budget, deepening, clock, target)
    out = advance(machine)
    while not isinstance(out, SearchTrace):
        expand(out)
        out = advance(machine)
    return out
