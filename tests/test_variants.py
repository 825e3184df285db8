"""Variants of the built-in scenarios that nothing was tuned on (tests/data/variants/: a
yawed start, moved and raised stepping stones, a wider gap, the gap crossing mirrored; issue
37): they load in CI, and their plans reach the goal as the built-ins' do (slow tier)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_helpers import KNOWN_FAILURES, failed
from vfi_jax.config.scenario import load_scenario

VARIANTS = sorted((Path(__file__).parent / "data" / "variants").glob("*.yaml"))


def test_the_variants_load_with_their_own_names():
    assert len(VARIANTS) >= 5
    for path in VARIANTS:
        assert load_scenario(path).name == path.stem


# what a variant's plans fail beyond KNOWN_FAILURES, and why (benchmarks/RESULTS.md, "Variants nothing was
# tuned on"): nothing since the exact collision models are the default (the point model of (8) let the
# raised stones' plans put a foot sphere 2.9 mm into a box's edge)
KNOWN_HERE: dict[str, set[str]] = {}


# every variant's plans reach their goals (the raised stones' seed 1 ended NO_PROGRESS until the stepping
# stones weighed Φ's balance term: benchmarks/RESULTS.md, "Φ's balance term on stepping stones")
CASES = [pytest.param(path, seed, id=f"{path.stem}-s{seed}") for path in VARIANTS for seed in (0, 1)]


@pytest.mark.slow  # ~20-60 s a plan on 2 cores, with the compiles
@pytest.mark.timeout(3600)
@pytest.mark.parametrize(("path", "seed"), CASES)
def test_variant_plans_reach_their_goals_and_pass_every_kinematic_check(path, seed):
    """Seed 0 or 1 at the variant's horizon: REACHED_GOAL, and MuJoCo's kinematic checks
    fail only where every plan fails today (``KNOWN_FAILURES``) and where this variant's do
    (``KNOWN_HERE``)."""
    import vfi_jax
    from vfi_jax.sim.report import validate_plan

    p = vfi_jax.plan(path, seed=seed)
    assert p.meta["status"] == "REACHED_GOAL", (path.stem, seed, p.meta["status"])
    assert failed(validate_plan(p, physics=False)) <= KNOWN_FAILURES | KNOWN_HERE.get(path.stem, set()), (
        path.stem, seed)
