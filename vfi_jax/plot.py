"""Figures of a plan (``plan.png``): top and side views of the environment with the stance
sequence, foot and torso trajectories and support polygons, and foot heights over time.
matplotlib is imported lazily with the non-interactive Agg backend."""

from __future__ import annotations

import numpy as np

from vfi_jax.plan import Plan


def _support_vertices(plan: Plan, k: int, friction, params):
    """Vertices (V, 2) of the support polygon of stance k (our support.py)."""
    import jax.numpy as jnp

    from vfi_jax import support

    st = plan.stance_surface[k]
    mu = jnp.asarray(np.where(st >= 0, np.asarray(friction)[np.clip(st, 0, None)], 1.0))
    poly = support.support_polygon(jnp.asarray(plan.stance_points[k]), jnp.asarray(plan.stance_normals[k]),
                                   jnp.asarray(plan.stance_in_contact[k]), mu, params)
    v = np.asarray(poly.vertices)
    return v if bool(poly.feasible) else None


def plot_plan(plan: Plan, scenario, path, support_every: int = 1):
    """Write the figure of ``plan`` for ``scenario`` (a :class:`Scenario`) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), gridspec_kw={"width_ratios": [1.3, 1.3, 1]})
    top, side, heights = axes
    colors = plt.cm.tab10(np.arange(6))
    for ax, (i, j), name in ((top, (0, 1), "top view (x, y)"), (side, (0, 2), "side view (x, z)")):
        for s, surf in zip(scenario.surface_names, scenario.surfaces):
            v = np.asarray(surf.vertices)[:, [i, j]]
            ax.add_patch(Polygon(v, closed=True, fc="0.85", ec="0.4", lw=0.8, alpha=0.6))
            c = v.mean(0)
            ax.annotate(s, c, fontsize=7, color="0.3", ha="center")
        for f in range(6):
            ax.plot(plan.foot_positions[:, f, i], plan.foot_positions[:, f, j], color=colors[f], lw=0.8,
                    label=plan.meta["leg_names"][f] if ax is top else None)
            ax.scatter(plan.stance_points[:, f, i], plan.stance_points[:, f, j], color=colors[f], s=12, zorder=3)
        ax.plot(plan.q[:, 4 + i], plan.q[:, 4 + j], "k-", lw=2, label="torso" if ax is top else None)
        ax.plot(plan.com[:, i], plan.com[:, j], "k:", lw=1, label="CoM" if ax is top else None)
        g = np.asarray(scenario.goal)
        ax.plot(g[i], g[j], "r*", ms=12, label="goal" if ax is top else None)
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    friction = [s.friction for s in scenario.surfaces]
    for k in range(0, len(plan.stance_points), max(1, support_every)):
        v = _support_vertices(plan, k, friction, scenario.params.support)
        if v is not None:
            top.add_patch(Polygon(v, closed=True, fill=False, ec="tab:green", lw=0.6, alpha=0.5))
    top.plot([], [], color="tab:green", lw=0.6, label="support polygons")
    top.legend(fontsize=7, loc="best", ncol=2)
    t = np.arange(len(plan.q))
    for f in range(6):
        heights.plot(t, plan.foot_positions[:, f, 2], color=colors[f], lw=0.8)
    heights.set_title("foot centre heights z (m) per sample")
    heights.set_xlabel("trajectory sample")
    heights.grid(alpha=0.3)
    m = plan.meta
    fig.suptitle(f"{m['scenario']} · seed {m['seed']} · horizon {m['horizon']} · {m['status']} · "
                 f"{m['n_stance_changes']} stance changes · {m['planning_time_s']:.1f} s", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
