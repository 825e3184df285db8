"""The structure of the posture QP (6) and what it would save: rows per group, their nonzero
columns, and a count of an IPM iteration's multiply-adds (issue 38, item 3).

The lanes are the first attempts of the wall scene's calls (``scenes.WALL_SCENE_PAIRS``, the
default posture parameters: exact collision models), at LIFT and at PLACE, with the QP's own
rows (``collision_rows`` and ``self_collision_rows`` nearest). For each group of
``posture.rows.ROW_GROUPS``: its rows (padded and real), the mean number of nonzero columns of a
real row, and the mean of its support: the torso's 7 columns and the 3 of every leg whose joints
it involves (what a structured formation can know before it sees the values: k = 7 + 3 · legs).

Multiply-adds of one IPM iteration of ``kkt.Posture``, with m rows, n velocities and S Newton
solves an iteration (``--solves``: the predictor, the corrector and one refinement, 3):

- forming K = H + Wᵀ Ω W densely: m n²; by rows, each row r with a support of k_r columns: k_r²,
  the balance rows (10) — all of the form a_iᵀ J_C, the CoM Jacobian's horizontal rows — as one
  rank-2 product: 2 n² + 4 r;
- the Cholesky factorisation of K: n³/6 dense; as a block-arrow matrix (the torso's 7
  columns, then six legs of 3, no leg coupled to another): Σ_legs (3³/6 + 7·3² + 3·7²/2) + 7³/6;
- each solve: n² (two triangular solves) and 2 m n (W and Wᵀ; by rows 2 Σ k_r).

H itself (the task's Jᵀ J and λ I) is left out of both: a few rank-one terms.

It prints the table and the totals, and writes JSON with machine, versions and dtype:

    python scripts/posture_kkt_structure.py --out benchmarks/posture_kkt_structure_cpu.json
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax import machine as vm
from vfi_jax import scenes
from vfi_jax.config.robot import load_robot
from vfi_jax.posture import generator as gen
from vfi_jax.posture.call import prepare
from vfi_jax.posture.rows import ROW_GROUPS, _row_blocks
from vfi_jax.posture.types import LIFT, PLACE

PAIRS = scenes.WALL_SCENE_PAIRS
LEG, TORSO = 3, 7


def groups_at(problem, q0, stance, stage):
    """Per row group (``ROW_GROUPS``): W (lanes, rows, n) and its mask (lanes, rows), for the
    QP's rows of every wall-scene call at ``stage``."""
    feet = jnp.array([f for f, _ in PAIRS])
    surfaces = jnp.array([s for _, s in PAIRS])

    def one(foot, surface):
        call = prepare(problem, stance, foot, surface)
        s = gen.initial_state(problem, call, q0)
        blocks, _ = _row_blocks(problem, call, s.q, s.kin, s.jac, stage, nearest=True)
        return [(b.W, b.mask) for b in blocks]

    return jax.jit(jax.vmap(one))(feet, surfaces)


def multiply_adds(counts, n, solves):
    """The iteration counts of the module docstring from ``counts`` (group → (padded rows, real
    rows, mean nonzero columns of a real row, mean support of a real row))."""
    m = sum(c[0] for c in counts.values())
    sparse_rows = {g: c for g, c in counts.items() if g != "balance"}
    by_rows = sum(c[1] * c[3] ** 2 for c in sparse_rows.values()) + 2 * n * n + 4 * counts["balance"][1]
    nnz = sum(c[1] * c[3] for c in counts.values())
    legs = (n - TORSO) // LEG
    arrow = legs * (LEG**3 / 6 + TORSO * LEG**2 + LEG * TORSO**2 / 2) + TORSO**3 / 6
    dense = {"form K": m * n * n, "Cholesky": n**3 / 6, "solves": solves * (n * n + 2 * m * n)}
    structured = {"form K": by_rows, "Cholesky": arrow, "solves": solves * (n * n + 2 * nnz)}
    return m, dense, structured


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--solves", type=int, default=3, help="Newton solves an IPM iteration")
    ap.add_argument("--out", default="benchmarks/posture_kkt_structure_cpu.json")
    a = ap.parse_args()
    problem, q0, stance = scenes.wall_scene(load_robot())
    n = q0.shape[0]
    out = []
    for stage, name in ((LIFT, "lift"), (PLACE, "place")):
        blocks = groups_at(problem, q0, stance, stage)
        counts = {}
        print(f"\n{name}: {len(PAIRS)} calls of the wall scene, n = {n}")
        print(f"{'group':>15} {'rows':>5} {'real':>6} {'nonzero columns':>16} {'support':>8}")
        for g, (W, mask) in zip(ROW_GROUPS, blocks):
            W, mask = np.asarray(W), np.asarray(mask)
            nz = (np.abs(W) > 0).sum(-1)[mask]
            legs = (np.abs(W[..., TORSO:]).reshape(W.shape[:2] + (-1, LEG)).max(-1) > 0).sum(-1)[mask]
            counts[g] = (W.shape[1], float(mask.sum(-1).mean()), float(nz.mean()) if nz.size else 0.0,
                         float(TORSO + LEG * legs.mean()) if legs.size else 0.0)
            print(f"{g:>15} {counts[g][0]:5d} {counts[g][1]:6.1f} {counts[g][2]:16.1f} {counts[g][3]:8.1f}")
        m, dense, structured = multiply_adds(counts, n, a.solves)
        total_d, total_s = sum(dense.values()), sum(structured.values())
        print(f"multiply-adds an iteration (m = {m}):")
        for part in dense:
            print(f"  {part:9s} dense {dense[part]:9.0f} ({dense[part] / total_d:5.1%})   by structure "
                  f"{structured[part]:9.0f}")
        print(f"  {'total':9s} dense {total_d:9.0f}           by structure {total_s:9.0f}  "
              f"({total_d / total_s:.2f}x fewer)")
        out.append({"stage": name, "n": n, "m": m, "groups": {g: dict(zip(("rows", "real", "nonzero_columns",
                                                                          "support"), c))
                                                              for g, c in counts.items()},
                    "dense": dense, "structured": structured, "ratio": total_d / total_s})
    result = {"machine": vm.device(), "versions": vm.versions(), "dtype": str(q0.dtype), "solves": a.solves,
              "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "stages": out}
    with open(a.out, "w") as f:
        json.dump(result, f, indent=2)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
