"""Plans made today equal the stored reference plans (tests/data/golden/).

The references are flat_ground and stepping_stones, seed 0, horizon 1 (``tests/data/golden/make_golden.py``),
planned by commit 00ace1c before the layout redesign of issue 34, and planned again after 7900cdc: the
support polygons' LPs go through ``qp.solve_qp``, which since then solves rows with lo = hi as
equalities, and that moved the plans by round-off (≤ 3.6e-7 in q) with the same steps, stances,
statuses and counts; and again at b2b9c74, whose balance margin is data of the compiled call
rather than a constant (round-off again: ≤ 4e-7 in q, the same steps, stances, statuses and
counts); and again when the exact collision models (``collision`` and ``self_collision``:
capsules) became the default (issue 37), which changes the plans by design: flat_ground now takes
7 steps (14 stance changes, 42 calls; 6 steps before), stepping_stones 11 (22, 167 calls; 10
before); and stepping_stones again when its scenario file set Φ's balance term (w_b = 5): 10 steps
(20 stance changes, 147 calls), by design too. A change that is
meant to preserve behaviour must leave them alone: the same executed steps, moves, feet and
surfaces of interest, stances and statuses, and every position within 1e-9 (m; quaternion
components, rad). A change that is meant to alter plans regenerates them and says so.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import vfi_jax

GOLDEN = Path(__file__).parent / "data" / "golden"
EXACT = ("step", "stage", "foot_of_interest", "surface_of_interest", "move", "stance_in_contact", "stance_surface")
COUNTS = ("status", "n_steps", "n_stance_changes", "n_backups", "n_sidesteps", "n_posture_calls", "n_qp_solves",
          "n_layers")


def _differences(plan, scenario) -> list[str]:
    """What differs between ``plan`` and the stored reference of ``scenario`` (empty: nothing)."""
    ref_meta = json.loads((GOLDEN / f"{scenario}_s0_h1.json").read_text())
    with np.load(GOLDEN / f"{scenario}_s0_h1.npz") as z:
        ref = {k: z[k] for k in z.files}
    out = [f"meta {k}: {plan.meta[k]!r} != {ref_meta[k]!r}" for k in ("seed", "horizon", *COUNTS)
           if plan.meta[k] != ref_meta[k]]
    if set(ref) != set(vfi_jax.Plan.ARRAYS):
        out.append(f"arrays: {sorted(set(ref) ^ set(vfi_jax.Plan.ARRAYS))}")
    for name in sorted(set(ref) & set(vfi_jax.Plan.ARRAYS)):
        got, want = np.asarray(getattr(plan, name)), ref[name]
        if got.shape != want.shape:
            out.append(f"{name}: shape {got.shape} != {want.shape}")
        elif name in EXACT and not np.array_equal(got, want):
            out.append(f"{name}: {int(np.sum(got != want))} entries differ")
        elif name not in EXACT and not np.allclose(got, want, rtol=0, atol=1e-9):
            out.append(f"{name}: max |Δ| {np.max(np.abs(got - want)):.3g} > 1e-9")
    return out


def test_the_comparison_sees_a_changed_plan(flat):
    """A foot moved by 1e-6 m and a different status are both reported (so the tests below can fail)."""
    plan = flat[1]
    moved = dataclasses.replace(plan, stance_points=plan.stance_points + 1e-6,
                                meta=dict(plan.meta, status="TIMEOUT"))
    found = _differences(moved, "flat_ground")
    assert any(d.startswith("stance_points") for d in found) and any(d.startswith("meta status") for d in found)


def test_flat_ground_equals_reference(flat):
    """flat_ground seed 0 at its default horizon 1: the plan the shared ``flat`` fixture makes."""
    assert _differences(flat[1], "flat_ground") == []


@pytest.mark.integration
def test_stepping_stones_equals_reference():
    assert _differences(vfi_jax.plan("stepping_stones", seed=0, horizon=1), "stepping_stones") == []
