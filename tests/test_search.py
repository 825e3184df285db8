"""The RHCP search core and its backing-up rule on abstract graphs (no posture generator):
each graph is a dict node → [(child, potential)], expanded lazily like the planner's
layers, so every rule of ``search.search`` is exercised in milliseconds."""

from __future__ import annotations

import numpy as np
import pytest

from vfi_jax.planner import remaining_length
from vfi_jax.search import Move, Node, PlanStatus, search


def _run(graph, potentials, goal, horizon=1, max_backups=3, max_steps=50, timeout_s=float("inf"), root="r",
         max_expansions=None, deepening=0, target="horizon"):
    """graph: dict or callable key → child keys; potentials: dict or callable key → Φ."""
    calls = []
    children = graph if callable(graph) else (lambda k: graph.get(k, []))
    phi = potentials if callable(potentials) else potentials.__getitem__

    def expand(nodes):
        calls.append([n.key for n in nodes])
        for n in nodes:
            n.children = [Node(c, phi(c), parent=n, depth=n.depth + 1) for c in children(n.key)]

    budget = None if max_expansions is None else (lambda: sum(map(len, calls)) >= max_expansions)
    trace = search(Node(root, phi(root)), expand, lambda n: n.key == goal, horizon, 0.1, max_backups,
                   max_steps, timeout_s, out_of_budget=budget, deepening=deepening, target=target)
    path = [(a.key, b.key, kind) for a, b, kind in trace.moves]
    return trace, path, calls


def test_progress_chain_reaches_goal():
    graph = {"r": ["a"], "a": ["b"], "b": ["g"]}
    pot = {"r": 3, "a": 2, "b": 1, "g": 0}
    trace, path, _ = _run(graph, pot, "g")
    assert trace.status == PlanStatus.REACHED_GOAL
    assert path == [("r", "a", Move.PROGRESS), ("a", "b", Move.PROGRESS), ("b", "g", Move.PROGRESS)]


def test_dead_end_is_backed_out_of():
    # the greedy child "trap" has no children at all; the way on is through "detour"
    graph = {"r": ["trap", "detour"], "detour": ["near"], "near": ["g"]}
    pot = {"r": 5, "trap": 1, "detour": 4, "near": 2, "g": 0}
    trace, path, _ = _run(graph, pot, "g")
    assert trace.status == PlanStatus.REACHED_GOAL
    assert path[:2] == [("r", "trap", Move.PROGRESS), ("trap", "r", Move.BACKUP)]
    assert path[2:] == [("r", "detour", Move.PROGRESS), ("detour", "near", Move.PROGRESS), ("near", "g", Move.PROGRESS)]


def test_dead_end_that_only_returns_is_backed_out_of():
    # "trap"'s only child is the start stance itself: not admissible (visited)
    graph = {"r": ["trap", "detour"], "trap": ["r"], "detour": ["g"]}
    pot = {"r": 5, "trap": 1, "detour": 4, "g": 0}
    trace, path, _ = _run(graph, pot, "g")
    assert trace.status == PlanStatus.REACHED_GOAL
    assert ("trap", "r", Move.BACKUP) in path


def test_sidestep_when_nothing_improves():
    graph = {"r": ["up"], "up": ["g"]}
    pot = {"r": 1, "up": 2, "g": 0}
    trace, path, _ = _run(graph, pot, "g")
    assert path[0] == ("r", "up", Move.SIDESTEP) and trace.status == PlanStatus.REACHED_GOAL


def test_dead_end_at_the_start():
    trace, path, _ = _run({"r": []}, {"r": 1}, "g")
    assert trace.status == PlanStatus.DEAD_END and path == []


def test_no_progress_limit():
    # an endless corridor of ever-worse stances: sidesteps until the limit
    trace, path, _ = _run(lambda k: [k + "+"], lambda k: float(len(k)), "never", max_backups=3)
    assert trace.status == PlanStatus.NO_PROGRESS
    assert len(path) == 3 and all(kind == Move.SIDESTEP for _, _, kind in path)


def test_horizon_two_looks_past_a_worse_first_step():
    # greedy (k = 1) takes "a" into a dead end; k = 2 sees that "b" leads to the goal
    graph = {"r": ["a", "b"], "a": [], "b": ["g"]}
    pot = {"r": 5, "a": 3, "b": 6, "g": 0}
    _, path1, _ = _run(graph, pot, "g", horizon=1)
    trace2, path2, calls = _run(graph, pot, "g", horizon=2)
    assert path1[0][1] == "a"
    assert path2 == [("r", "b", Move.PROGRESS), ("b", "g", Move.PROGRESS)]
    assert trace2.status == PlanStatus.REACHED_GOAL
    # one expand call per layer, all parents of the layer together; subtrees are reused
    assert calls[0] == ["r"] and sorted(calls[1]) == ["a", "b"]
    assert all("b" not in c for c in calls[2:])


def test_deepening_looks_further_only_where_the_horizon_finds_no_progress():
    # from "r" greedy search sidesteps down a corridor of ever-worse stances ("c", "c+", …)
    # to NO_PROGRESS; the way on, "w" then "g", shows only two layers deep. One layer of
    # deepening finds it at "r" and goes on at horizon 1 from "w", whose child is progress.
    def children(k):
        return {"r": ["c", "w"], "w": ["g"]}.get(k, [k + "+"] if k.startswith("c") else [])

    def phi(k):
        return {"r": 5.0, "w": 6.0, "g": 0.0}.get(k, 5.0 + 0.01 * len(k))

    trace1, path1, _ = _run(children, phi, "g")
    assert trace1.status == PlanStatus.NO_PROGRESS and path1[0] == ("r", "c", Move.SIDESTEP)
    trace, path, calls = _run(children, phi, "g", deepening=1)
    assert trace.status == PlanStatus.REACHED_GOAL
    assert path == [("r", "w", Move.PROGRESS), ("w", "g", Move.PROGRESS)]
    # r at depth 1, then its children as the extra layer; "w"'s subtree is reused from there
    assert calls == [["r"], ["c", "w"]] or calls == [["r"], ["w", "c"]]
    # where the horizon already makes progress nothing deeper is expanded
    graph = {"r": ["a"], "a": ["g"]}
    _, _, calls = _run(graph, {"r": 2, "a": 1, "g": 0}, "g", deepening=2)
    assert calls == [["r"], ["a"]]
    # nor below first steps that are not admissible: "trap"'s only child is the start
    graph = {"r": ["trap", "detour"], "trap": ["r"], "detour": ["g"]}
    pot = {"r": 5, "trap": 1, "detour": 4, "g": 0}
    trace, path, calls = _run(graph, pot, "g", deepening=1)
    assert trace.status == PlanStatus.REACHED_GOAL and ("trap", "r", Move.BACKUP) in path
    assert calls == [["r"], ["trap"], ["detour"]]


def _lure(k):
    """An endless graph in which the horizon-2 leaf rule never reaches what it aims at:
    from a stance X (Φ 5) the best leaf is X.a.p (Φ 4), two steps away, but from X.a the
    horizon sees only X.a.p's child (Φ 6) and the fresh stance X.a.b's child (Φ 5), so it
    turns to X.a.b, a stance like X. X.a.p leads on to the goal through X.a.p.w."""
    if k.endswith(".p"):
        return [k + ".w"]
    if k.endswith(".w"):
        return ["g"]
    if k.endswith(".a"):
        return [k + ".p", k + ".b"]
    return [k + ".a"]  # "r" and every ".b": a stance like the start


def _lure_phi(k):
    return 0.0 if k == "g" else {"p": 4.0, "w": 6.0}.get(k.rsplit(".", 1)[-1], 5.0)


def test_tree_target_reaches_the_node_the_horizon_rule_keeps_aiming_at():
    """A receding aim: the horizon rule executes the first step towards its best leaf,
    then re-plans and turns away from it, step after step, Φ never below the start's
    (supposed, wrongly, to be gap_crossing's stall at horizon 3: benchmarks/RESULTS.md and CHANGELOG.md,
    "The search target"); scored by the best node
    anywhere in the tree (``target="tree"``), that node stays the aim until it is reached."""
    trace, path, _ = _run(_lure, _lure_phi, "g", horizon=2, max_steps=12)
    assert trace.status == PlanStatus.STEP_LIMIT
    assert min(_lure_phi(b) for _, b, _ in path) == 5.0
    assert path[:2] == [("r", "r.a", Move.PROGRESS), ("r.a", "r.a.b", Move.SIDESTEP)]
    trace, path, _ = _run(_lure, _lure_phi, "g", horizon=2, max_steps=12, target="tree")
    assert trace.status == PlanStatus.REACHED_GOAL
    assert [b for _, b, _ in path] == ["r.a", "r.a.p", "r.a.p.w", "g"]
    assert all(kind == Move.PROGRESS for _, _, kind in path)  # the goal in the tree counts as progress


def test_tree_target_takes_the_shallowest_goal():
    # the goal one step away; a non-goal node two steps away has the lower Φ
    graph = {"r": ["g", "x"], "g": ["z"], "x": ["y"]}
    pot = {"r": 3, "g": 1, "z": 2, "x": 2, "y": 0.5}
    trace, path, _ = _run(graph, pot, "g", horizon=2)
    assert path[0] == ("r", "x", Move.PROGRESS)  # the horizon rule aims at y
    trace, path, _ = _run(graph, pot, "g", horizon=2, target="tree")
    assert trace.status == PlanStatus.REACHED_GOAL and path == [("r", "g", Move.PROGRESS)]


def test_unknown_target_is_refused():
    with pytest.raises(ValueError, match="target: expected one of"):
        _run({"r": ["g"]}, {"r": 1, "g": 0}, "g", target="leaf")


def test_step_limit_and_timeout():
    graph = {"r": ["a"], "a": ["b"], "b": ["c"], "c": ["g"]}
    pot = {"r": 4, "a": 3, "b": 2, "c": 1, "g": 0}
    trace, path, _ = _run(graph, pot, "g", max_steps=2)
    assert trace.status == PlanStatus.STEP_LIMIT and len(path) == 2
    trace, path, _ = _run(graph, pot, "g", timeout_s=0.0)
    assert trace.status == PlanStatus.TIMEOUT and path == []


def test_a_layer_that_ends_past_the_timeout_ends_the_search():
    # the clock is read after each layer too: a layer that runs past the limit is not acted on
    import time

    def slow(k):
        time.sleep(0.05)
        return {"r": ["a"], "a": ["g"]}.get(k, [])

    trace, path, calls = _run(slow, {"r": 2, "a": 1, "g": 0}, "g", timeout_s=0.02)
    assert trace.status == PlanStatus.TIMEOUT and path == [] and calls == [["r"]]


def test_expansion_budget_is_checked_between_layers():
    # r, a, b, c are expanded one per layer; a budget of 2 expansions stops before the third
    graph = {"r": ["a"], "a": ["b"], "b": ["c"], "c": ["g"]}
    pot = {"r": 4, "a": 3, "b": 2, "c": 1, "g": 0}
    trace, path, calls = _run(graph, pot, "g", max_expansions=2)
    assert trace.status == PlanStatus.CALL_LIMIT
    assert calls == [["r"], ["a"]] and [b for _, b, _ in path] == ["a", "b"]
    # the goal test comes first: a budget spent on the way to the goal does not hide it
    trace, path, _ = _run(graph, pot, "g", max_expansions=4)
    assert trace.status == PlanStatus.REACHED_GOAL and len(path) == 4


def test_remaining_length():
    w = np.array([[0.0, 0, 0], [1, 0, 0], [1, 2, 0]])
    assert remaining_length(np.zeros(3), w) == pytest.approx(3.0)
    assert remaining_length(np.array([0.5, 0.1, 0]), w) == pytest.approx(0.1 + 0.5 + 2.0)
    assert remaining_length(np.array([1.0, 1.0, 0.3]), w) == pytest.approx(0.3 + 1.0)
    assert remaining_length(np.array([1.0, 3.0, 0]), w) == pytest.approx(1.0)
    assert remaining_length(np.array([0.0, 0, 4]), w[:1]) == pytest.approx(4.0)
