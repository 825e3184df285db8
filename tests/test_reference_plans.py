"""Plans made today equal the stored reference plans (tests/data/golden/).

The references are flat_ground and stepping_stones, seed 0, horizon 1, planned by commit 00ace1c
before the layout redesign of issue 34 (``tests/data/golden/make_golden.py``). A change that is
meant to preserve behaviour must leave them alone: the same executed steps, moves, feet and
surfaces of interest, stances and statuses, and every position within 1e-9 (m; quaternion
components, rad). A change that is meant to alter plans regenerates them and says so.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import vfi_jax

GOLDEN = Path(__file__).parent / "data" / "golden"
EXACT = ("step", "stage", "foot_of_interest", "surface_of_interest", "move", "stance_in_contact", "stance_surface")
COUNTS = ("status", "n_steps", "n_stance_changes", "n_backups", "n_sidesteps", "n_posture_calls", "n_qp_solves",
          "n_layers")


def _check(plan, scenario):
    ref_meta = json.loads((GOLDEN / f"{scenario}_s0_h1.json").read_text())
    with np.load(GOLDEN / f"{scenario}_s0_h1.npz") as z:
        ref = {k: z[k] for k in z.files}
    assert (plan.meta["seed"], plan.meta["horizon"]) == (ref_meta["seed"], ref_meta["horizon"])

    assert {k: plan.meta[k] for k in COUNTS} == {k: ref_meta[k] for k in COUNTS}
    assert set(ref) == set(vfi_jax.Plan.ARRAYS)
    for name in vfi_jax.Plan.ARRAYS:
        got = getattr(plan, name)
        assert got.shape == ref[name].shape, name
        if name in EXACT:
            np.testing.assert_array_equal(got, ref[name], err_msg=name)
        else:
            np.testing.assert_allclose(got, ref[name], rtol=0, atol=1e-9, err_msg=name)


def test_flat_ground_equals_reference(flat):
    """flat_ground seed 0 at its default horizon 1: the plan the shared ``flat`` fixture makes."""
    _check(flat[1], "flat_ground")


@pytest.mark.integration
def test_stepping_stones_equals_reference():
    _check(vfi_jax.plan("stepping_stones", seed=0, horizon=1), "stepping_stones")
