"""Receding-horizon contact planning, RHCP (paper §5.2), around the batched posture generator.

From the current node (a stance and its witness posture) the planner expands every
(foot, surface) pair within reach, with one batched :func:`vfi_jax.posture.expand` call
per layer (all parents of the layer together), down to the horizon k. The horizon node
whose witness posture has the lowest potential Φ wins; the first step of its branch is
executed; the search repeats from there (subtrees already expanded are reused).

Potential of a node (m): Φ = Σ_feet L_f + w_t L_torso, where L is the remaining length of
a guide polyline from the point (the foot centre of the stance, the witness torso
position): the distance to its closest point plus the arc length from there to the end.
With ``balance_weight`` w_b > 0, Φ += w_b · how far (m) the witness CoM lies outside the
support polygon of the stance's feet other than its slowest one (:func:`add_balance_term`).

Backing-up rule (docs/planner.md). Every executed stance is remembered; a branch whose
first step returns to a remembered stance is not admissible. At each node:

1. *progress* — the best admissible horizon node lowers Φ by at least ``progress_tol``:
   execute its first step;
2. *deepening* — otherwise, up to ``deepening`` times, search one layer deeper from the
   same node and test for progress again;
3. *sidestep* — otherwise, if an admissible branch exists, execute the first step of the
   best one anyway (Φ may rise);
4. *back up* — otherwise (every branch fails or revisits), retrace the last executed
   step in reverse (it is a valid quasi-static motion backwards) to the previous node,
   whose other branches are then considered.

Sidesteps and back-ups are "non-progress moves"; more than ``max_backups`` in a row end
the plan with ``NO_PROGRESS``; a dead end at the start node ends it with ``DEAD_END``.
Other endings: the goal (the torso within ``tolerance`` of the goal position
horizontally, and within ``height_tolerance`` vertically where the scenario gives one;
every foot in contact), ``STEP_LIMIT`` (``max_steps`` moves), ``CALL_LIMIT`` (``max_posture_calls``
made: a budget of work, so unlike the wall clock it ends a plan at the same point on a
busy or idle machine) and ``TIMEOUT`` (``timeout_s`` of wall clock, not counting the
compiles of the expand call); the call budget is checked between layers, the clock also
between the batches of a layer. Lifting and placing a foot counts as two stance changes, as in the paper.

The search core :func:`search` works on any expansion function, so the rule is tested on
abstract graphs as well as on scenarios.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine
from vfi_jax import posture as pm
from vfi_jax import scenario as scm
from vfi_jax.config.scenario import load_scenario
from vfi_jax.support import com_margin, support_polygons


class PlanStatus(enum.IntEnum):
    """How a plan ended (``Plan.status``)."""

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


# ---------------------------------------------------------------------------------
# The search core (independent of the posture generator)
# ---------------------------------------------------------------------------------


@dataclass(eq=False)
class Node:
    """A node of the search tree. ``data`` is whatever the expansion attached (for the
    posture planner: the PostureResult row that reached it); ``children`` is None until
    the node is expanded."""

    key: object
    potential: float
    data: object = None
    parent: "Node | None" = None
    depth: int = 0
    children: list | None = None


@dataclass
class SearchTrace:
    """What :func:`search` did: the executed moves (from-node, to-node, kind), the status,
    and counters."""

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
    """RHCP with the backing-up rule of the module docstring.

    ``expand(nodes)`` sets ``children`` (a list, possibly empty) on every node given —
    all of one layer in one call. ``out_of_budget()``, asked before each layer like the
    timeout, ends the search with ``CALL_LIMIT`` once it returns True. Where no branch to
    the horizon makes progress, the search looks one layer deeper, up to ``deepening``
    layers beyond ``horizon``, before it sidesteps or backs up. ``timeout_s`` is measured
    on ``clock`` (s; the planner's excludes compile time). ``target`` (``scenario.SEARCH_TARGETS``) picks
    the node a branch is scored by: ``"horizon"``, its leaf (the paper's rule), or
    ``"tree"``, its best node at any depth, a goal node first (the shallowest). Returns the
    executed moves and the final status.
    """
    if target not in scm.SEARCH_TARGETS:
        raise ValueError(f"target: expected one of {scm.SEARCH_TARGETS}, got {target!r}")
    t0 = clock()

    def score(branch):  # (first-step child, scored node, its depth) → sort key, lowest first
        first, n, d = branch
        if target == "horizon":
            return (n.potential, first.potential)
        if is_goal(n):  # "tree": goal nodes before all others, the shallowest first
            return (0, d, 0.0, first.potential)
        return (1, 0, n.potential, first.potential)

    def late():
        return clock() - t0 > timeout_s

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
        # expand layer by layer down to the horizon (cached subtrees are reused); where the
        # horizon finds no progress, look up to ``deepening`` layers further
        for depth in range(horizon, horizon + deepening + 1):
            for _ in range(depth):
                if late():
                    trace.status = PlanStatus.TIMEOUT
                    return trace
                if out_of_budget is not None and out_of_budget():
                    trace.status = PlanStatus.CALL_LIMIT
                    return trace
                if depth == horizon:
                    todo = [n for n, _ in _frontier(node, depth)]
                else:  # deeper only below admissible first steps: the others cannot be chosen
                    todo = [n for c in node.children or [] if c.key not in visited for n, _ in _frontier(c, depth - 1)]
                if not todo:
                    break
                expand(todo)
                trace.layers += 1
                trace.expansions += len(todo)
                if late():  # the expander may have stopped the layer at the deadline
                    trace.status = PlanStatus.TIMEOUT
                    return trace
            branches = [b for b in _leaves(node, depth, anywhere=target == "tree") if b[0].key not in visited]
            if not branches:
                break  # nothing admissible: looking deeper cannot help
            first, best, _ = min(branches, key=score)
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


# ---------------------------------------------------------------------------------
# The posture-generator planner
# ---------------------------------------------------------------------------------


def remaining_length(p, waypoints):
    """Remaining length (m) of the polyline ``waypoints`` (W, 3) from p (3,): distance to
    the closest point plus the arc length from it to the last waypoint."""
    w = np.asarray(waypoints, float)
    if len(w) == 1:
        return float(np.linalg.norm(p - w[0]))
    a, b = w[:-1], w[1:]
    ab = b - a
    L = np.linalg.norm(ab, axis=-1)
    t = np.clip(np.einsum("kj,kj->k", p - a, ab) / np.maximum(L**2, 1e-300), 0.0, 1.0)
    c = a + t[:, None] * ab
    d = np.linalg.norm(c - p, axis=-1)
    k = len(d) - 1 - int(np.argmin(d[::-1]))  # ties → the later segment
    return float(d[k] + (1 - t[k]) * L[k] + L[k + 1:].sum())


def feet_left(sc: scm.Scenario, feet) -> list[float]:
    """Remaining length (m) of each foot's guide from the stance foot centres ``feet`` (6, 3)."""
    g = sc.guide
    gf, nf = np.asarray(g.feet), np.asarray(g.n_feet_waypoints)  # one transfer, then NumPy
    return [remaining_length(feet[i], gf[i, : nf[i]]) for i in range(len(feet))]


def node_potential(sc: scm.Scenario, q, feet) -> float:
    """Φ (m) of a witness posture q (25,) with stance foot centres ``feet`` (6, 3),
    without the balance term (:func:`add_balance_term`)."""
    g = sc.guide
    nt = int(g.n_torso_waypoints)
    return sum(feet_left(sc, feet)) + sc.search.torso_weight * remaining_length(np.asarray(q)[4:7], np.asarray(g.torso)[:nt])


def slowest_foot(sc: scm.Scenario, stance_np: dict) -> int:
    """The contact foot of a stance with the most of its guide left (remaining length)."""
    left = feet_left(sc, np.asarray(stance_np["feet"]))
    return int(np.argmax(np.where(np.asarray(stance_np["in_contact"]), left, -np.inf)))


@jax.jit
def _coms(robot, q):
    """Whole-body CoM (B, 3) of configurations q (B, 25)."""
    from vfi_jax.robot import forward_kinematics

    return jax.vmap(lambda x: forward_kinematics(robot, x).com)(q)


_INFEASIBLE = 0.1  # m: the balance term's distance where the other feet cannot hold the robot at all


def add_balance_term(sc: scm.Scenario, nodes: list) -> None:
    """Add Φ's balance term (``search.balance_weight`` w_b) to the nodes' potentials: w_b ·
    max(0, d), d the signed distance (m, positive outside) of the witness posture's CoM to
    the support polygon of the stance's contact feet other than its slowest one — how far
    the robot has left the foot it must lift next behind. One batched call, padded to a
    multiple of 32 nodes so that layers of any size share few compiled shapes."""
    w = sc.search.balance_weight
    if w == 0 or not nodes:
        return
    n = len(nodes)
    idx = list(range(n)) + [0] * (-n % 32)
    st = [nodes[i].data.stance for i in idx]
    feet = np.stack([s["feet"] for s in st])
    normals = np.stack([s["normals"] for s in st])
    contact = np.stack([s["in_contact"] for s in st])
    contact[np.arange(len(idx)), [slowest_foot(sc, s) for s in st]] = False
    env, p = sc.problem.env, sc.params
    mu = p.friction_margin * np.asarray(env.friction)[np.clip(np.stack([s["surface"] for s in st]), 0, None)]
    points = feet - np.asarray(sc.robot.foot_radius)[None, :, None] * normals
    com = _coms(sc.robot, jnp.asarray(np.stack([nodes[i].data.q for i in idx])))
    poly = support_polygons(jnp.asarray(points), jnp.asarray(normals), jnp.asarray(contact), jnp.asarray(mu), p.support)
    d = np.where(np.asarray(poly.feasible), np.asarray(com_margin(poly, com)), _INFEASIBLE)
    for node, di in zip(nodes, d[:n]):
        node.potential += w * max(0.0, float(di))


def stance_key(stance_np: dict, resolution: float = 0.005):
    """A hashable stance identity: surfaces and foot centres on a ``resolution`` grid (m)."""
    return (tuple(np.asarray(stance_np["surface"]).tolist()),
            tuple(np.round(np.asarray(stance_np["feet"]) / resolution).astype(int).ravel().tolist()))


def candidate_pairs(sc: scm.Scenario, feet) -> list[tuple[int, int]]:
    """(foot, surface) pairs worth a posture call from stance foot centres ``feet``
    (6, 3): the patch's closest point lies within ``search.reach`` of the foot."""
    pairs = []
    for f, p in enumerate(np.asarray(feet)):
        for s, surf in enumerate(sc.surfaces):
            if np.linalg.norm(scm._closest_on_patch(p, surf) - p) <= sc.search.reach:
                pairs.append((f, s))
    return pairs


def _stance_np(st: pm.Stance) -> dict:
    return {k: np.asarray(getattr(st, k)) for k in ("feet", "normals", "in_contact", "surface")}


def _stack_stances(stances: list) -> pm.Stance:
    return pm.Stance(**{k: jnp.asarray(np.stack([s[k] for s in stances])) for k in stances[0]})


_COMPILED: dict = {}


def _compiled_expand(problem, batch, example):
    """AOT-compiled ``posture.expand`` for this problem's shapes and a batch size (cached
    across plans in the process); returns (function, compile seconds)."""
    leaves = jax.tree.leaves(problem)
    key = (jax.tree.structure(problem), tuple((l.shape, l.dtype) for l in leaves), batch)
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t = time.perf_counter()
    fn = pm.expand_jit.lower(problem, *example).compile()
    _COMPILED[key] = fn
    return fn, time.perf_counter() - t


@dataclass
class _Counters:
    posture_calls: int = 0
    qp_solves: int = 0
    compile_s: float = 0.0


def expand_layer(sc: scm.Scenario, q, stances: list, pairs: list, counters: _Counters | None = None,
                 deadline: float = float("inf"), clock: Callable[[], float] = time.perf_counter):
    """Solve posture calls (parent, foot, surface) of one layer in fixed-size batches.

    Args: q (P, 25) parent witness postures; ``stances`` P dicts of stance arrays;
    ``pairs`` list of (parent index, foot, surface); ``deadline`` a ``clock()`` value
    after which no further batch is started. Returns the ``PostureResult`` of
    every pair as NumPy arrays with leading axis len(pairs), or None if the deadline
    stopped the layer (the calls made are still counted). Batches are padded to
    ``search.batch_size`` with copies of the first call, so one compiled function serves
    every layer.
    """
    B = sc.search.batch_size
    n = len(pairs)
    n_pad = -n % B
    idx = [p[0] for p in pairs] + [pairs[0][0]] * n_pad
    feet = np.array([p[1] for p in pairs] + [pairs[0][1]] * n_pad, np.int32)
    surf = np.array([p[2] for p in pairs] + [pairs[0][2]] * n_pad, np.int32)
    qs = np.asarray(q)[idx]
    st = [stances[i] for i in idx]
    outs = []
    for k in range(0, n + n_pad, B):
        if k > 0 and clock() > deadline:
            return None
        args = (jnp.asarray(qs[k:k + B]), _stack_stances(st[k:k + B]), jnp.asarray(feet[k:k + B]), jnp.asarray(surf[k:k + B]))
        fn, c = _compiled_expand(sc.problem, B, args)
        out = jax.tree.map(np.asarray, fn(sc.problem, *args))
        outs.append(out)
        if counters is not None:
            counters.compile_s += c
            real = min(B, n - k)  # padding copies are not calls
            counters.posture_calls += real
            counters.qp_solves += int(out.qp_solves[:real].sum())
    return jax.tree.map(lambda *a: np.concatenate(a)[:n], *outs)


@dataclass
class _Step:
    """Data of a posture-planner node: the stance, the witness posture and the motion
    from the parent (None at the root)."""

    q: np.ndarray
    stance: dict
    foot: int = -1
    surface: int = -1
    trajectory: np.ndarray | None = None
    stage: np.ndarray | None = None


def _node(sc, q, stance, parent=None, step=None):
    return Node(
        key=stance_key(stance), potential=node_potential(sc, q, stance["feet"]),
        data=step or _Step(q=np.asarray(q), stance=stance), parent=parent,
        depth=0 if parent is None else parent.depth + 1,
    )


def _posture_expander(sc: scm.Scenario, counters: _Counters, deadline: float = float("inf"),
                      clock: Callable[[], float] = time.perf_counter):
    """The search's ``expand`` for posture calls. Past ``deadline`` (a ``clock()`` value)
    a layer stops between batches and its nodes stay unexpanded; the search then ends
    with ``TIMEOUT``."""

    def expand(nodes):
        pairs = [(i, f, s) for i, n in enumerate(nodes) for f, s in candidate_pairs(sc, n.data.stance["feet"])]
        for n in nodes:
            n.children = []
        if not pairs:
            return
        res = expand_layer(sc, np.stack([n.data.q for n in nodes]), [n.data.stance for n in nodes], pairs, counters,
                           deadline, clock)
        if res is None:
            for n in nodes:
                n.children = None
            return
        for j, (i, f, s) in enumerate(pairs):
            if not res.success[j]:
                continue
            L = int(res.length[j])
            stance = {k: getattr(res.stance, k)[j] for k in ("feet", "normals", "in_contact", "surface")}
            step = _Step(q=res.q[j], stance=stance, foot=f, surface=s,
                         trajectory=res.trajectory[j, :L], stage=res.trajectory_stage[j, :L])
            nodes[i].children.append(_node(sc, res.q[j], stance, nodes[i], step))
        add_balance_term(sc, [c for n in nodes for c in n.children])
    return expand


def goal_error(sc: scm.Scenario, q) -> tuple[float, float]:
    """(horizontal, vertical) distance (m) of the torso of q (25,) from the goal position."""
    d = np.asarray(q)[4:7] - sc.goal
    return float(np.linalg.norm(d[:2])), float(abs(d[2]))


def _is_goal(sc: scm.Scenario):
    def goal(node):
        horizontal, vertical = goal_error(sc, node.data.q)
        high = sc.goal_height_tolerance
        return bool(horizontal <= sc.goal_tolerance and (high is None or vertical <= high)
                    and np.all(node.data.stance["in_contact"]))
    return goal


@dataclass(frozen=True)
class Plan:
    """A motion plan (NumPy arrays; the schema of plan.npz / plan.json, docs/plan_format.md).

    Per trajectory sample (T): ``q`` (T, 25), ``step`` (T,) index of the executed step the
    sample belongs to (the start sample: 0), ``stage`` (T,) posture stage (0 lift,
    1 shift, 2 transition, 3 place), ``foot_positions`` (T, 6, 3) foot centres (m), ``com`` (T, 3).
    Per executed step (K): ``witness_q`` (K, 25), ``foot_of_interest`` (K,),
    ``surface_of_interest`` (K,), ``move`` (K,) a :class:`Move`. Per stance (K + 1, the
    start first): ``stance_points`` (K+1, 6, 3) contact points on the surfaces (m),
    ``stance_in_contact``, ``stance_surface`` (index into ``surface_names``, -1 none),
    ``stance_normals`` (K+1, 6, 3) outward unit normals of the contact surfaces.
    ``meta`` holds the plan.json fields.
    """

    q: np.ndarray
    step: np.ndarray
    stage: np.ndarray
    foot_positions: np.ndarray
    com: np.ndarray
    witness_q: np.ndarray
    foot_of_interest: np.ndarray
    surface_of_interest: np.ndarray
    move: np.ndarray
    stance_points: np.ndarray
    stance_in_contact: np.ndarray
    stance_surface: np.ndarray
    stance_normals: np.ndarray
    meta: dict

    ARRAYS = ("q", "step", "stage", "foot_positions", "com", "witness_q", "foot_of_interest",
              "surface_of_interest", "move", "stance_points", "stance_in_contact", "stance_surface",
              "stance_normals")

    @property
    def status(self) -> PlanStatus:
        return PlanStatus[self.meta["status"]]

    @property
    def reached_goal(self) -> bool:
        return bool(self.meta["reached_goal"])

    def first_steps(self, k: int) -> "Plan":
        """The plan cut after its first ``k`` executed steps (1 ≤ k ≤ K): their samples, k
        witnesses and moves, k + 1 stances — itself a valid plan, e.g. to replay the start
        of a long one in physics. ``meta`` is copied with ``first_steps: k`` added; its
        counts and status still describe the whole plan."""
        K = len(self.witness_q)
        if not 1 <= k <= K:
            raise ValueError(f"first_steps: expected 1 ≤ k ≤ {K} (the plan's steps), got {k}")
        rows = self.step < k
        per_sample = ("q", "step", "stage", "foot_positions", "com")
        per_step = ("witness_q", "foot_of_interest", "surface_of_interest", "move")
        cut = {n: getattr(self, n)[rows] for n in per_sample}
        cut.update({n: getattr(self, n)[:k] for n in per_step})
        cut.update({n: getattr(self, n)[:k + 1] for n in self.ARRAYS if n not in cut})
        return Plan(**cut, meta=dict(self.meta, first_steps=k))


def plan(scenario="flat_ground", seed: int = 0, horizon: int | None = None, progress=None, **overrides) -> Plan:
    """Plan a scenario (a :class:`Scenario`, a built-in name or a YAML path) from the start
    drawn with ``seed``. ``horizon`` and other ``SearchSettings`` fields given as keywords override the scenario's.
    ``progress(info: dict)`` is called after every executed step. Returns a :class:`Plan`
    (its ``status`` says how it ended; planning never raises on failure to plan)."""
    sc = scenario if isinstance(scenario, scm.Scenario) else load_scenario(scenario)
    if horizon is not None:
        overrides["horizon"] = horizon
    if overrides:
        sc = scm.with_search(sc, **overrides)
    if not 1 <= sc.search.horizon <= scm.MAX_HORIZON:
        raise ValueError(f"horizon: expected 1–{scm.MAX_HORIZON}, got {sc.search.horizon}")
    if sc.search.horizon + sc.search.deepening > scm.MAX_HORIZON:  # never deeper than MAX_HORIZON layers in all
        sc = scm.with_search(sc, deepening=scm.MAX_HORIZON - sc.search.horizon)
    q0 = scm.start_configuration(sc, seed)
    root = _node(sc, q0, _stance_np(scm.start_stance(sc, q0)))
    add_balance_term(sc, [root])
    counters = _Counters()
    t0 = time.perf_counter()
    moves_done = []

    def on_move(a, b, kind):
        moves_done.append((a, b, kind))
        if progress is not None:
            progress({"step": len(moves_done), "move": kind.name, "potential": b.potential,
                      "root_potential": root.potential, "posture_calls": counters.posture_calls,
                      "elapsed_s": time.perf_counter() - t0})

    s = sc.search
    budget = None if s.max_posture_calls is None else (lambda: counters.posture_calls >= s.max_posture_calls)

    def clock():  # planning time: the timeout does not count compiling the expand call
        return time.perf_counter() - counters.compile_s

    deadline = clock() + s.timeout_s
    trace = search(root, _posture_expander(sc, counters, deadline, clock), _is_goal(sc), s.horizon, s.progress_tol,
                   s.max_backups, s.max_steps, s.timeout_s, on_move, budget, s.deepening, clock, s.target)
    wall = time.perf_counter() - t0
    return _assemble(sc, seed, root, trace, counters, wall)


def _assemble(sc, seed, root, trace, counters, wall) -> Plan:
    from vfi_jax.robot import forward_kinematics

    robot = sc.robot
    radius = np.asarray(robot.foot_radius)
    qs, steps, stages = [root.data.q[None]], [np.zeros(1, int)], [np.zeros(1, int)]
    witness, foi, soi, kinds = [], [], [], []
    stances = [root.data.stance]
    for k, (a, b, kind) in enumerate(trace.moves):
        if kind == Move.BACKUP:  # retrace a's own step backwards
            traj, stage, foot, surf = a.data.trajectory[::-1], a.data.stage[::-1], a.data.foot, a.data.surface
        else:
            traj, stage, foot, surf = b.data.trajectory, b.data.stage, b.data.foot, b.data.surface
        qs.append(traj[1:])
        steps.append(np.full(len(traj) - 1, k))
        stages.append(stage[1:])
        witness.append(b.data.q)
        foi.append(foot)
        soi.append(surf)
        kinds.append(int(kind))
        stances.append(b.data.stance)
    q = np.concatenate(qs)
    kin = jax.vmap(lambda x: forward_kinematics(robot, x))(jnp.asarray(q))
    st = {k: np.stack([s[k] for s in stances]) for k in stances[0]}
    final = trace.moves[-1][1] if trace.moves else root
    nq = q.shape[1]
    meta = {
        "scenario": sc.name, "scenario_source": sc.source, "seed": seed, "horizon": sc.search.horizon,
        "deepening": sc.search.deepening, "target": sc.search.target,
        "balance_weight": sc.search.balance_weight,
        "status": trace.status.name, "reached_goal": trace.status == PlanStatus.REACHED_GOAL,
        "n_steps": len(trace.moves), "n_stance_changes": 2 * len(trace.moves),
        "n_backups": sum(1 for m in trace.moves if m[2] == Move.BACKUP),
        "n_sidesteps": sum(1 for m in trace.moves if m[2] == Move.SIDESTEP),
        "planning_time_s": wall, "compile_time_s": counters.compile_s,
        "n_posture_calls": counters.posture_calls, "n_qp_solves": counters.qp_solves,
        "n_layers": trace.layers, "friction": [float(s.friction) for s in sc.surfaces],
        "sliding_radius": sc.params.r_sphere, "mass": float(np.sum(robot.body_mass)),
        "surface_names": list(sc.surface_names), "leg_names": list(robot.leg_names),
        "goal": np.asarray(sc.goal).tolist(), "goal_tolerance": sc.goal_tolerance,
        "goal_height_tolerance": sc.goal_height_tolerance,
        "final_goal_error": goal_error(sc, final.data.q)[0], "final_height_error": goal_error(sc, final.data.q)[1],
        "start_potential": root.potential, "final_potential": final.potential,
        "search": dict(sc.search.__dict__), "versions": machine.versions(), "device": machine.device(), "dtype": str(q.dtype),
    }
    return Plan(
        q=q, step=np.concatenate(steps), stage=np.concatenate(stages), foot_positions=np.asarray(kin.feet),
        com=np.asarray(kin.com), witness_q=np.asarray(witness).reshape(-1, nq), foot_of_interest=np.asarray(foi, int),
        surface_of_interest=np.asarray(soi, int), move=np.asarray(kinds, int),
        stance_points=st["feet"] - radius[None, :, None] * st["normals"], stance_in_contact=st["in_contact"],
        stance_surface=st["surface"], stance_normals=st["normals"], meta=meta,
    )
